/**
 * An S3-compatible bucket as a BlobStore (@aws-sdk/client-s3): path-style requests to any endpoint (SeaweedFS in
 * the local cluster and the tests), credentials from the standard AWS environment variables. The bucket is made
 * on first use when missing. Failures become one-line errors naming the operation, the key, the bucket and the
 * endpoint (never an SDK stack); a missing key is a BlobNotFoundError like a missing file.
 */
import type { S3Client, S3ClientConfig } from '@aws-sdk/client-s3';
import { randomBytes } from 'node:crypto';
import fs from 'node:fs';
import path from 'node:path';
import { Readable } from 'node:stream';
import { pipeline } from 'node:stream/promises';
import { checkKey, checkPrefix } from './keys.ts';
import { checkRange } from './local.ts';
import { BlobNotFoundError, type BlobListing, type BlobStore } from './types.ts';
import { clientConfig, credentialsFromEnv, describe, isNotFound, loadSdk, nameOf, statusOf, type S3Credentials, type S3Sdk } from './s3-client.ts';

export { listBuckets, type S3Credentials } from './s3-client.ts';

export interface S3BlobStoreOptions {
  bucket: string;
  /** Key prefix inside the bucket (no leading or trailing '/'); '' or undefined: the bucket's root. */
  prefix?: string;
  /** `http://127.0.0.1:8333`; undefined: AWS's own endpoint for the region. */
  endpoint?: string;
  region?: string;
  /** Default: AWS_ACCESS_KEY_ID / AWS_SECRET_ACCESS_KEY (/ AWS_SESSION_TOKEN), or AWS_PROFILE's chain. */
  credentials?: S3Credentials;
  /** Keys per ListObjectsV2 page (S3's maximum and default: 1000); smaller values exist for tests of paging. */
  pageSize?: number;
  /** putFile uses a multipart upload above this size (default 16 MiB). */
  multipartThreshold?: number;
  /** Part size of multipart uploads (default 8 MiB; S3's minimum is 5 MiB except for the last part). */
  partSize?: number;
}

const MiB = 1024 * 1024;
/** Parts in flight at once: 4 × 8 MiB bounds the memory of an upload at 32 MiB whatever the file's size. */
const PART_CONCURRENCY = 4;

export class S3BlobStore implements BlobStore {
  readonly kind = 's3' as const;
  readonly url: string;
  readonly bucket: string;
  readonly prefix: string;
  readonly endpoint: string | undefined;
  readonly region: string;
  private readonly config: S3ClientConfig;
  /** Set by ensureBucket, which every operation awaits first (the SDK is loaded then, not at import). */
  private client: S3Client | undefined;
  private m!: S3Sdk;
  private readonly pageSize: number;
  private readonly threshold: number;
  private readonly partSize: number;
  private ready: Promise<void> | null = null;

  constructor(o: S3BlobStoreOptions) {
    this.bucket = o.bucket;
    this.prefix = (o.prefix ?? '').replace(/^\/+|\/+$/g, '');
    this.endpoint = o.endpoint?.replace(/\/+$/, '');
    this.region = o.region ?? 'us-east-1';
    // No credentials in the URL ever; the endpoint and region are there so that openBlobStore(url) reopens it
    // (written unencoded, as users write them: URLSearchParams reads both).
    const q = [this.endpoint && `endpoint=${this.endpoint}`, o.region && `region=${o.region}`].filter(Boolean);
    this.url = `s3://${this.bucket}${this.prefix ? `/${this.prefix}` : ''}${q.length ? `?${q.join('&')}` : ''}`;
    this.pageSize = Math.max(1, Math.min(1000, o.pageSize ?? 1000));
    this.threshold = o.multipartThreshold ?? 16 * MiB;
    this.partSize = Math.max(5 * MiB, o.partSize ?? 8 * MiB);
    const where = `s3://${this.bucket}`;
    this.config = clientConfig({ endpoint: this.endpoint, region: this.region, credentials: o.credentials ?? credentialsFromEnv(where) });
  }

  /** Where, in errors: the bucket (and prefix) and the endpoint. */
  private get where(): string {
    return `bucket "${this.bucket}"${this.prefix ? ` (prefix "${this.prefix}/")` : ''} at ${this.endpoint ?? `AWS ${this.region}`}`;
  }

  private fail(op: string, key: string, e: unknown): Error {
    if (e instanceof BlobNotFoundError) return e;
    return new Error(`S3 ${op}${key ? ` of "${key}"` : ''} in ${this.where} failed: ${describe(e)}`);
  }

  private full(key: string): string {
    checkKey(key);
    return this.prefix ? `${this.prefix}/${key}` : key;
  }

  /** Makes the bucket when it is missing (once per instance; a failure is retried by the next call). */
  private ensureBucket(): Promise<void> {
    this.ready ??= (async () => {
      if (!this.client) {
        this.m = await loadSdk();
        this.client = new this.m.S3Client(this.config);
      }
      try {
        await this.client!.send(new this.m.HeadBucketCommand({ Bucket: this.bucket }));
        return;
      } catch (e) {
        if (statusOf(e) !== 404 && nameOf(e) !== 'NotFound' && nameOf(e) !== 'NoSuchBucket') throw this.fail('HeadBucket', '', e);
      }
      try {
        await this.client!.send(new this.m.CreateBucketCommand({ Bucket: this.bucket }));
      } catch (e) {
        const n = nameOf(e);
        if (n !== 'BucketAlreadyOwnedByYou' && n !== 'BucketAlreadyExists') throw this.fail('CreateBucket', '', e);
      }
    })().catch((e) => {
      this.ready = null;
      throw e;
    });
    return this.ready;
  }

  async get(key: string): Promise<Buffer> {
    const Key = this.full(key);
    await this.ensureBucket();
    try {
      const r = await this.client!.send(new this.m.GetObjectCommand({ Bucket: this.bucket, Key }));
      const bytes = await r.Body!.transformToByteArray();
      return Buffer.from(bytes.buffer, bytes.byteOffset, bytes.byteLength);
    } catch (e) {
      if (isNotFound(e)) throw new BlobNotFoundError(key, this.where);
      throw this.fail('GET', key, e);
    }
  }

  async getRange(key: string, offset: number, length: number): Promise<Buffer> {
    checkRange(key, offset, length);
    const Key = this.full(key);
    await this.ensureBucket();
    if (length === 0) {
      // An HTTP range cannot be empty: the object must still exist and be long enough.
      const h = await this.head(key);
      if (!h) throw new BlobNotFoundError(key, this.where);
      if (h.size < offset) throw new Error(`storage: "${key}" in ${this.where} has ${h.size} bytes; asked for 0 bytes at offset ${offset}`);
      return Buffer.alloc(0);
    }
    let out: Buffer;
    try {
      const r = await this.client!.send(new this.m.GetObjectCommand({ Bucket: this.bucket, Key, Range: `bytes=${offset}-${offset + length - 1}` }));
      const bytes = await r.Body!.transformToByteArray();
      out = Buffer.from(bytes.buffer, bytes.byteOffset, bytes.byteLength);
    } catch (e) {
      if (isNotFound(e)) throw new BlobNotFoundError(key, this.where);
      if (statusOf(e) === 416 || nameOf(e) === 'InvalidRange') {
        throw new Error(`storage: "${key}" in ${this.where} is shorter than ${offset} bytes; asked for ${length} bytes at offset ${offset}`);
      }
      throw this.fail('GET (range)', key, e);
    }
    if (out.length < length) throw new Error(`storage: "${key}" in ${this.where} has ${offset + out.length} bytes; asked for ${length} bytes at offset ${offset}`);
    // A server that ignores Range answers 200 with the whole object: keep only what was asked.
    return out.length > length ? out.subarray(0, length) : out;
  }

  async put(key: string, body: Uint8Array): Promise<void> {
    const Key = this.full(key);
    await this.ensureBucket();
    try {
      await this.client!.send(new this.m.PutObjectCommand({ Bucket: this.bucket, Key, Body: body, ContentLength: body.byteLength }));
    } catch (e) {
      throw this.fail('PUT', key, e);
    }
  }

  async putFile(key: string, file: string): Promise<void> {
    const Key = this.full(key);
    const size = (await fs.promises.stat(file)).size;
    await this.ensureBucket();
    if (size <= this.threshold) {
      try {
        await this.client!.send(new this.m.PutObjectCommand({ Bucket: this.bucket, Key, Body: await fs.promises.readFile(file), ContentLength: size }));
      } catch (e) {
        throw this.fail('PUT', key, e);
      }
      return;
    }
    await this.multipart(key, Key, file, size);
  }

  /**
   * A multipart upload read from the file part by part (PART_CONCURRENCY parts in flight), completed in part
   * order; on any failure the upload is aborted, so no half object and no orphaned parts stay in the bucket.
   */
  private async multipart(key: string, Key: string, file: string, size: number): Promise<void> {
    let uploadId: string;
    try {
      const r = await this.client!.send(new this.m.CreateMultipartUploadCommand({ Bucket: this.bucket, Key }));
      uploadId = r.UploadId!;
    } catch (e) {
      throw this.fail('CreateMultipartUpload', key, e);
    }
    const count = Math.ceil(size / this.partSize);
    const etags: string[] = new Array(count);
    const fh = await fs.promises.open(file, 'r');
    try {
      let next = 0;
      const lane = async (): Promise<void> => {
        while (next < count) {
          const i = next++;
          const start = i * this.partSize;
          const len = Math.min(this.partSize, size - start);
          const buf = Buffer.allocUnsafe(len);
          let got = 0;
          while (got < len) {
            const { bytesRead } = await fh.read(buf, got, len - got, start + got);
            if (bytesRead === 0) throw new Error(`storage: ${file} shrank while it was uploaded as "${key}"`);
            got += bytesRead;
          }
          try {
            const r = await this.client!.send(new this.m.UploadPartCommand({ Bucket: this.bucket, Key, UploadId: uploadId, PartNumber: i + 1, Body: buf, ContentLength: len }));
            etags[i] = r.ETag!;
          } catch (e) {
            throw this.fail(`UploadPart ${i + 1}/${count}`, key, e);
          }
        }
      };
      await Promise.all(Array.from({ length: Math.min(PART_CONCURRENCY, count) }, lane));
      try {
        await this.client!.send(
          new this.m.CompleteMultipartUploadCommand({ Bucket: this.bucket, Key, UploadId: uploadId, MultipartUpload: { Parts: etags.map((ETag, i) => ({ ETag, PartNumber: i + 1 })) } }),
        );
      } catch (e) {
        throw this.fail('CompleteMultipartUpload', key, e);
      }
    } catch (e) {
      await this.client!.send(new this.m.AbortMultipartUploadCommand({ Bucket: this.bucket, Key, UploadId: uploadId })).catch(() => undefined);
      throw e;
    } finally {
      await fh.close();
    }
  }

  async getFile(key: string, file: string): Promise<void> {
    const Key = this.full(key);
    await this.ensureBucket();
    const target = path.resolve(file);
    await fs.promises.mkdir(path.dirname(target), { recursive: true });
    const tmp = path.join(path.dirname(target), `.${path.basename(target)}.tmp-${randomBytes(6).toString('hex')}`);
    try {
      const r = await this.client!.send(new this.m.GetObjectCommand({ Bucket: this.bucket, Key }));
      await pipeline(r.Body as Readable, fs.createWriteStream(tmp));
      await fs.promises.rename(tmp, target);
    } catch (e) {
      await fs.promises.rm(tmp, { force: true });
      if (isNotFound(e)) throw new BlobNotFoundError(key, this.where);
      throw this.fail('GET (to file)', key, e);
    }
  }

  async head(key: string): Promise<{ size: number } | null> {
    const Key = this.full(key);
    await this.ensureBucket();
    try {
      const r = await this.client!.send(new this.m.HeadObjectCommand({ Bucket: this.bucket, Key }));
      return { size: r.ContentLength ?? 0 };
    } catch (e) {
      if (isNotFound(e)) return null;
      throw this.fail('HEAD', key, e);
    }
  }

  async *list(prefix: string): AsyncIterable<BlobListing> {
    checkPrefix(prefix);
    await this.ensureBucket();
    const strip = this.prefix ? this.prefix.length + 1 : 0;
    const Prefix = this.prefix ? `${this.prefix}/${prefix}` : prefix;
    let token: string | undefined;
    do {
      let page;
      try {
        page = await this.client!.send(new this.m.ListObjectsV2Command({ Bucket: this.bucket, Prefix: Prefix || undefined, MaxKeys: this.pageSize, ContinuationToken: token }));
      } catch (e) {
        throw this.fail('LIST', prefix || '(all keys)', e);
      }
      for (const o of page.Contents ?? []) {
        if (o.Key === undefined || o.Key.endsWith('/')) continue; // folder markers some servers keep
        yield { key: o.Key.slice(strip), size: o.Size ?? 0, ...(o.LastModified ? { modified: o.LastModified.getTime() } : {}) };
      }
      token = page.IsTruncated ? page.NextContinuationToken : undefined;
    } while (token);
  }

  async delete(key: string): Promise<void> {
    const Key = this.full(key);
    await this.ensureBucket();
    try {
      await this.client!.send(new this.m.DeleteObjectCommand({ Bucket: this.bucket, Key }));
    } catch (e) {
      if (isNotFound(e)) return; // deleting what is not there is done, as with a file
      throw this.fail('DELETE', key, e);
    }
  }

  async deletePrefix(prefix: string): Promise<number> {
    // Listed first, deleted after: deleting while paging could shift the pages under the continuation token.
    const keys: string[] = [];
    for await (const o of this.list(prefix)) keys.push(o.key);
    for (let i = 0; i < keys.length; i += 1000) {
      const batch = keys.slice(i, i + 1000);
      let r;
      try {
        r = await this.client!.send(new this.m.DeleteObjectsCommand({ Bucket: this.bucket, Delete: { Objects: batch.map((k) => ({ Key: this.full(k) })), Quiet: true } }));
      } catch (e) {
        throw this.fail('DeleteObjects', `${prefix}*`, e);
      }
      const failed = (r.Errors ?? []).filter((x) => x.Code !== 'NoSuchKey');
      if (failed.length) throw new Error(`S3 DeleteObjects of "${prefix}*" in ${this.where} failed for ${failed.length} keys, e.g. "${failed[0].Key}": ${failed[0].Code} ${failed[0].Message ?? ''}`.trim());
    }
    return keys.length;
  }

  async close(): Promise<void> {
    this.client?.destroy();
  }
}
