/**
 * Cluster mode (`cluster.storage` an s3:// URL): the tus uploads' bytes in the shared object storage, through
 * @tus/s3-store, so that any replica takes any request of any upload (creation on one, PATCH on another, HEAD on a
 * third) and any replica verifies and ingests a finished one. Each upload is one S3 multipart upload into
 * `StoreKeys.upload(id)` under the storage URL's bucket and prefix, with @tus/s3-store's `<key>.info` (size,
 * metadata, the multipart upload's id) and `<key>.part` (bytes short of S3's 5 MiB part minimum) beside it: the
 * offset is what S3 holds (its parts plus the .part object), never a replica's memory.
 *
 * The tus id stays the 32 hexadecimal digits of the API (`/api/uploads/<id>`, the uploads table); the datastore's
 * id is the object key (S3Store keys its objects by the tus id and has no prefix option), mapped both ways here.
 *
 * The ingest reads a local file (LAS/LAZ readers, the ingest's distribution): the finished object is streamed to
 * `<store>/tmp/<pid>-upload-<id>` (BlobStore.getFile: streamed to a temporary name, renamed; never in memory),
 * removed when the upload ends; a process that dies leaves it under its pid, which the store's cleanup removes.
 */
import fs from 'node:fs';
import path from 'node:path';
import type { S3Store } from '@tus/s3-store';
import type { ServerOptions } from '@tus/server';
import { BlobNotFoundError, openBlobStore, parseStorageUrl, s3ClientConfig, credentialsFromEnv, type BlobStore, type StorageTarget } from '@vantage/storage';
import { StoreKeys } from '@vantage/store';

/** The storage URL names an S3 bucket: the uploads' bytes go there (a folder stays the store folder's files/.uploads). */
export function sharedStorageTarget(url: string | undefined): Extract<StorageTarget, { kind: 's3' }> | null {
  if (!url) return null;
  const t = parseStorageUrl(url);
  return t.kind === 's3' ? t : null;
}

const HEX_ID = /^[0-9a-f]{32}$/;

export class SharedUploadBytes {
  /** The datastore, made with the tus server (its modules are loaded then). */
  private store: Promise<SharedS3Store> | undefined;
  private blobsP: BlobStore | undefined;

  constructor(readonly url: string, private readonly target: Extract<StorageTarget, { kind: 's3' }>, private readonly storeDir: string) {}

  /** The object key (bucket-relative: the URL's prefix, then StoreKeys.upload) of an upload id. */
  keyOf(id: string): string {
    return this.target.prefix ? `${this.target.prefix}/${StoreKeys.upload(id)}` : StoreKeys.upload(id);
  }

  /** The upload id of an object key, or undefined when the key is none of ours. */
  idOf(key: string): string | undefined {
    const head = this.keyOf('');
    const id = key.startsWith(head) ? key.slice(head.length) : '';
    return HEX_ID.test(id) ? id : undefined;
  }

  /** The @tus/server options that keep API ids in URLs and object keys in the datastore. */
  tusOptions(): Pick<ServerOptions, 'namingFunction' | 'generateUrl' | 'getFileIdFromRequest'> {
    return {
      // @tus/server's own default naming: 16 random bytes as hex.
      namingFunction: async () => this.keyOf((await import('node:crypto')).randomBytes(16).toString('hex')),
      generateUrl: (_req, o) => `${o.path}/${this.idOf(o.id) ?? o.id}`,
      getFileIdFromRequest: (_req, last) => (last && HEX_ID.test(last) ? this.keyOf(last) : undefined),
    };
  }

  datastore(): Promise<SharedS3Store> {
    this.store ??= (async () => {
      // Loaded here, not at import: the AWS SDK costs a process ~0.3 s (s3-client.ts), which a server without S3 never pays.
      const { S3Store } = await import('@tus/s3-store');
      const t = this.target;
      // The store's own S3 client settings (path-style, checksums S3-compatible servers accept, retries, timeouts).
      const config = s3ClientConfig({ endpoint: t.endpoint, region: t.region, credentials: credentialsFromEnv(`s3://${t.bucket}`) });
      class Store extends S3Store implements SharedS3Store {
        /** Aborts the multipart upload (its parts) when one is open; the objects are deleted by the caller. */
        async abort(key: string): Promise<void> {
          let uploadId: string | undefined;
          try {
            uploadId = (await this.getMetadata(key))['upload-id'];
          } catch (e) {
            if (!isMissing(e)) throw e;
          }
          // Also any other multipart upload open on the key (a .info lost before its upload was aborted).
          const open = await this.client.listMultipartUploads({ Bucket: this.bucket, Prefix: key });
          const ids = new Set([...(uploadId ? [uploadId] : []), ...(open.Uploads ?? []).filter((u) => u.Key === key).map((u) => u.UploadId!)]);
          for (const UploadId of ids) {
            try {
              await this.client.abortMultipartUpload({ Bucket: this.bucket, Key: key, UploadId });
            } catch (e) {
              if (!isMissing(e)) throw e; // completed or aborted already
            }
          }
          await this.clearCache(key);
        }
        /**
         * Whether every byte of the upload is in the storage as its object: a multipart upload whose parts are
         * all there is completed (a server died between its last part and the completion). False while bytes
         * are missing, or some wait in the .part object.
         */
        async complete(key: string): Promise<boolean> {
          let u;
          try {
            u = await this.getUpload(key);
          } catch (e) {
            if ((e as { status_code?: number }).status_code === 404) return false;
            throw e;
          }
          if (u.size === undefined || u.offset !== u.size || await this.getIncompletePartSize(key)) return false;
          try {
            await this.finishMultipartUpload(await this.getMetadata(key), await this.retrieveParts(key));
          } catch (e) {
            if (!isMissing(e)) throw e; // completed already
          }
          await this.clearCache(key);
          return true;
        }
        shutdown(): void {
          this.client.destroy();
        }
        /** Multipart uploads open under a key prefix (the tests' check that nothing is left). */
        async openUploads(prefix: string): Promise<string[]> {
          const r = await this.client.listMultipartUploads({ Bucket: this.bucket, Prefix: prefix });
          return (r.Uploads ?? []).map((u) => u.Key!);
        }
      }
      return new Store({
        // 8 MiB parts, as the store's own multipart uploads (S3BlobStore): 4 in flight bound memory and temp space.
        partSize: 8 * 2 ** 20,
        maxConcurrentPartUploads: 4,
        cache: boundedCache(INFO_CACHE_ENTRIES),
        s3ClientConfig: { ...config, bucket: t.bucket },
      });
    })();
    return this.store;
  }

  private blobs(): BlobStore {
    this.blobsP ??= openBlobStore(this.url);
    return this.blobsP;
  }

  /** Bytes received so far: S3's parts and .part object (what HEAD answers); 0 when the upload has no objects. */
  async offset(id: string): Promise<number> {
    try {
      return (await (await this.datastore()).getUpload(this.keyOf(id))).offset;
    } catch (e) {
      if ((e as { status_code?: number }).status_code === 404) return 0;
      throw e;
    }
  }

  /** Whether the upload's bytes are all in the storage as its object (completing it when its parts are all there). */
  async finished(id: string): Promise<boolean> {
    return (await this.datastore()).complete(this.keyOf(id));
  }

  /**
   * The ids of uploads with objects or an open multipart upload in the storage, each with its last write (ms):
   * what the sweep of leftovers (Uploads.expire) compares with the uploads table.
   */
  async stored(): Promise<Map<string, number>> {
    const out = new Map<string, number>();
    const head = StoreKeys.upload('');
    for await (const o of this.blobs().list(head)) {
      const id = o.key.slice(head.length).split('.')[0];
      if (HEX_ID.test(id)) out.set(id, Math.max(out.get(id) ?? 0, o.modified ?? Date.now()));
    }
    for (const key of await (await this.datastore()).openUploads(this.keyOf(''))) {
      const id = this.idOf(key);
      if (id && !out.has(id)) out.set(id, 0);
    }
    return out;
  }

  /** Where an upload's local copy lives while it is verified and ingested (this process's, under the store's tmp/). */
  localFile(id: string): string {
    return path.join(this.storeDir, 'tmp', `${process.pid}-upload-${id}`);
  }

  /** Streams the finished upload's object to its local copy; a missing object is null. */
  async download(id: string): Promise<string | null> {
    const file = this.localFile(id);
    try {
      await this.blobs().getFile(StoreKeys.upload(id), file);
    } catch (e) {
      if (e instanceof BlobNotFoundError) return null;
      throw e;
    }
    return file;
  }

  /** Removes this host's copy only. */
  removeCopy(id: string): void {
    if (HEX_ID.test(id)) fs.rmSync(this.localFile(id), { force: true });
  }

  /** Whether a dataset source is a local copy of upload `id` (made by any replica: `<store>/tmp/<pid>-upload-<id>`). */
  isCopyOf(file: string, id: string): boolean {
    return HEX_ID.test(id) && new RegExp(`^\\d+-upload-${id}$`).test(path.basename(file));
  }

  /** Removes everything of an upload: its multipart upload's parts, its objects (the file, .info, .part) and the local copy. */
  async remove(id: string): Promise<void> {
    if (!HEX_ID.test(id)) return;
    fs.rmSync(this.localFile(id), { force: true });
    await (await this.datastore()).abort(this.keyOf(id));
    // The key and the two beside it: the only keys that start with it (ids have one length).
    await this.blobs().deletePrefix(StoreKeys.upload(id));
  }

  async close(): Promise<void> {
    if (this.store) (await this.store.catch(() => null))?.shutdown();
    await this.blobsP?.close().catch(() => undefined);
  }
}

export interface SharedS3Store extends S3Store {
  complete(key: string): Promise<boolean>;
  abort(key: string): Promise<void>;
  openUploads(prefix: string): Promise<string[]>;
  shutdown(): void;
}

/**
 * Uploads whose tus info (.info: size, metadata, the multipart upload's id; unchanging once made) a replica keeps
 * in memory. @tus/s3-store's default cache is unbounded and cleared only by the replica that finishes an upload:
 * every other replica that served a request of it would keep its entry for good.
 */
const INFO_CACHE_ENTRIES = 10_000;

/** A KvStore that forgets its oldest entries past `max` (a Map keeps insertion order). */
function boundedCache<T>(max: number): { get(k: string): Promise<T | undefined>; set(k: string, v: T): Promise<void>; delete(k: string): Promise<void> } {
  const m = new Map<string, T>();
  return {
    get: async (k) => m.get(k),
    set: async (k, v) => {
      m.delete(k);
      m.set(k, v);
      while (m.size > max) m.delete(m.keys().next().value!);
    },
    delete: async (k) => void m.delete(k),
  };
}

/** An S3 answer that there is no such key or multipart upload. */
function isMissing(e: unknown): boolean {
  const n = (e as { name?: string; Code?: string })?.name ?? (e as { Code?: string })?.Code;
  return n === 'NoSuchKey' || n === 'NoSuchUpload' || n === 'NotFound' || (e as { $metadata?: { httpStatusCode?: number } })?.$metadata?.httpStatusCode === 404;
}
