/**
 * The one parser of storage URLs (`--storage` / VANTAGE_STORAGE): `s3://<bucket>[/<prefix>]?endpoint=…[&region=…]`,
 * `file:///abs/folder`, or a plain folder path. A bad URL is an error naming what is wrong with it.
 */
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { checkKey } from './keys.ts';
import { LocalBlobStore } from './local.ts';
import { S3BlobStore, type S3BlobStoreOptions } from './s3.ts';
import type { BlobStore } from './types.ts';

export type StorageTarget =
  | { kind: 'file'; folder: string }
  | { kind: 's3'; bucket: string; prefix: string; endpoint?: string; region: string };

const BUCKET = /^[a-z0-9][a-z0-9.-]{1,61}[a-z0-9]$/;
const REGION = /^[a-z0-9][a-z0-9-]*$/;
const S3_PARAMS = new Set(['endpoint', 'region']);

const bad = (url: string, problem: string): Error => new Error(`storage URL "${url}": ${problem}`);

export function parseStorageUrl(url: string): StorageTarget {
  if (typeof url !== 'string' || url.trim() === '') throw new Error('storage URL is empty: give s3://bucket[/prefix]?endpoint=…, file:///folder or a folder path');
  if (url.startsWith('s3://')) return parseS3(url);
  if (url.startsWith('file:')) {
    let u: URL;
    try {
      u = new URL(url);
    } catch {
      throw bad(url, 'not a valid file: URL (file:///absolute/folder)');
    }
    if (u.host !== '' && u.host !== 'localhost') throw bad(url, `file: URLs name a local folder; "${u.host}" is a host (use file:///absolute/folder)`);
    if (u.search || u.hash) throw bad(url, 'a file: URL takes no query or fragment');
    return { kind: 'file', folder: path.resolve(fileURLToPath(u)) };
  }
  const scheme = /^([a-zA-Z][a-zA-Z0-9+.-]*):\/\//.exec(url);
  if (scheme) throw bad(url, `unsupported scheme "${scheme[1]}:" (use s3://bucket[/prefix]?endpoint=…, file:///folder or a folder path)`);
  // eslint-disable-next-line no-control-regex
  if (/[\u0000-\u001f]/.test(url)) throw bad(url.replace(/[\u0000-\u001f]/g, '?'), 'a folder path with a control character');
  return { kind: 'file', folder: path.resolve(url) };
}

function parseS3(url: string): StorageTarget {
  const rest = url.slice('s3://'.length);
  const q = rest.indexOf('?');
  const hashAt = rest.indexOf('#');
  if (hashAt >= 0) throw bad(url, 'an s3: URL takes no fragment ("#…")');
  const where = q >= 0 ? rest.slice(0, q) : rest;
  const query = new URLSearchParams(q >= 0 ? rest.slice(q + 1) : '');
  const slash = where.indexOf('/');
  const bucket = slash >= 0 ? where.slice(0, slash) : where;
  const prefix = (slash >= 0 ? where.slice(slash + 1) : '').replace(/\/+$/, '');
  if (bucket.includes('@')) throw bad(url, 'credentials do not go in the URL: set AWS_ACCESS_KEY_ID and AWS_SECRET_ACCESS_KEY');
  if (bucket === '') throw bad(url, 'no bucket name (s3://<bucket>[/<prefix>])');
  if (!BUCKET.test(bucket) || bucket.includes('..')) throw bad(url, `bucket name "${bucket}" is not valid (3 to 63 lowercase letters, digits, dots or hyphens, starting and ending with a letter or digit)`);
  if (prefix) {
    try {
      checkKey(prefix, 'prefix');
    } catch (e) {
      throw bad(url, (e as Error).message.replace(/^storage /, ''));
    }
  }
  for (const k of query.keys()) if (!S3_PARAMS.has(k)) throw bad(url, `unknown parameter "${k}" (known: endpoint, region)`);
  const endpoint = query.get('endpoint') ?? undefined;
  if (endpoint !== undefined) {
    let e: URL;
    try {
      e = new URL(endpoint);
    } catch {
      throw bad(url, `endpoint "${endpoint}" is not a URL (e.g. http://127.0.0.1:8333)`);
    }
    if (e.protocol !== 'http:' && e.protocol !== 'https:') throw bad(url, `endpoint "${endpoint}" is not http:// or https://`);
    if (e.username || e.password) throw bad(url, 'credentials do not go in the endpoint: set AWS_ACCESS_KEY_ID and AWS_SECRET_ACCESS_KEY');
    if ((e.pathname !== '/' && e.pathname !== '') || e.search || e.hash) throw bad(url, `endpoint "${endpoint}" has a path or query; give only scheme, host and port (requests are path-style)`);
  }
  const region = query.get('region') ?? 'us-east-1';
  if (!REGION.test(region)) throw bad(url, `region "${region}" is not valid (e.g. us-east-1)`);
  return { kind: 's3', bucket, prefix, endpoint: endpoint?.replace(/\/+$/, ''), region };
}

/** Opens the backend a storage URL names (S3: credentials from the AWS environment variables). */
export function openBlobStore(url: string, opts: Pick<S3BlobStoreOptions, 'credentials' | 'pageSize' | 'multipartThreshold' | 'partSize'> = {}): BlobStore {
  const t = parseStorageUrl(url);
  if (t.kind === 'file') return new LocalBlobStore(t.folder);
  return new S3BlobStore({ bucket: t.bucket, prefix: t.prefix, endpoint: t.endpoint, region: t.region, ...opts });
}
