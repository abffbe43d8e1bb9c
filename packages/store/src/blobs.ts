/**
 * The store's files in a storage backend (`BlobStore`, `Store.connect(root, { storage })`): a built folder
 * uploaded under its version's key prefix (files.ts `StoreKeys`), and a version downloaded into the store
 * folder's usual layout (materialised) so that the synchronous readers and path users work unchanged.
 */
import fs from 'node:fs';
import path from 'node:path';
import type { BlobStore } from '@vantage/storage';

/** Concurrent uploads/downloads of one folder: a dataset has a few files, a layer one or a few. */
const CONCURRENCY = 4;

/** Every file under `dir` (recursively), as '/'-separated paths relative to it. */
export function filesUnder(dir: string, rel = ''): string[] {
  const out: string[] = [];
  for (const e of fs.readdirSync(path.join(dir, rel), { withFileTypes: true })) {
    const r = rel ? `${rel}/${e.name}` : e.name;
    if (e.isDirectory()) out.push(...filesUnder(dir, r));
    else if (e.isFile()) out.push(r);
  }
  return out;
}

async function pooled<T>(items: T[], fn: (item: T) => Promise<void>): Promise<void> {
  let next = 0;
  let failed: unknown;
  const lane = async (): Promise<void> => {
    while (next < items.length && failed === undefined) {
      const item = items[next++];
      try { await fn(item); } catch (e) { failed ??= e; }
    }
  };
  await Promise.all(Array.from({ length: Math.min(CONCURRENCY, items.length) }, lane));
  if (failed !== undefined) throw failed;
}

/**
 * Uploads the files of a built folder under `prefix` (ending in '/'). On a failure the objects written so far
 * are removed (best effort) and the error is rethrown: nothing names them yet, so nothing is published.
 */
export async function uploadFolder(storage: BlobStore, dir: string, prefix: string): Promise<void> {
  try {
    await pooled(filesUnder(dir), (rel) => storage.putFile(prefix + rel, path.join(dir, rel)));
  } catch (e) {
    await storage.deletePrefix(prefix).catch(() => {});
    throw e;
  }
}

/**
 * Downloads the objects under `prefix` (except those under the `skip` prefixes) into a fresh folder `work`, then
 * renames it to `dest`: a version's local copy appears whole or not at all. Another process that put `dest` in
 * place first wins (its copy is of the same immutable objects).
 */
export async function downloadFolder(storage: BlobStore, prefix: string, work: string, dest: string, skip: string | readonly string[] = []): Promise<void> {
  const skips = typeof skip === 'string' ? [skip] : skip;
  const keys: string[] = [];
  for await (const o of storage.list(prefix)) if (!skips.some((s) => o.key.startsWith(s))) keys.push(o.key);
  if (!keys.length) throw new Error(`no objects under "${prefix}" in ${storage.url}: the version was removed, or its upload never completed`);
  fs.mkdirSync(work, { recursive: true });
  try {
    await pooled(keys, async (key) => {
      const file = path.join(work, ...key.slice(prefix.length).split('/'));
      fs.mkdirSync(path.dirname(file), { recursive: true });
      await storage.getFile(key, file);
    });
    moveInto(work, dest);
  } finally {
    fs.rmSync(work, { recursive: true, force: true });
  }
}

/** Renames `from` to `dest` unless `dest` exists (then `from` is removed): true when it moved. */
export function moveInto(from: string, dest: string): boolean {
  fs.mkdirSync(path.dirname(dest), { recursive: true });
  try {
    fs.renameSync(from, dest);
    return true;
  } catch (e) {
    const code = (e as NodeJS.ErrnoException).code;
    if (code !== 'ENOTEMPTY' && code !== 'EEXIST') throw e;
    fs.rmSync(from, { recursive: true, force: true });
    return false;
  }
}
