import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { afterAll, beforeEach, describe, expect, it } from 'vitest';
import { BlobNotFoundError, LocalBlobStore, cachedBlobStore, type BlobStore } from '@vantage/storage';

const dir = fs.mkdtempSync(path.join(os.tmpdir(), 'blob-cache-'));
afterAll(() => fs.rmSync(dir, { recursive: true, force: true }));

/** The backend's calls, counted (and slowed, so that concurrent requests overlap for real). */
function counting(inner: BlobStore, delayMs = 0) {
  const calls = { get: 0, getRange: 0, head: 0 };
  const wait = () => new Promise((r) => setTimeout(r, delayMs));
  const b: BlobStore = {
    ...inner,
    url: inner.url,
    kind: inner.kind,
    get: async (k) => (calls.get++, await wait(), inner.get(k)),
    getRange: async (k, o, l) => (calls.getRange++, await wait(), inner.getRange(k, o, l)),
    head: async (k) => (calls.head++, inner.head(k)),
    put: (k, v) => inner.put(k, v),
    putFile: (k, f) => inner.putFile(k, f),
    getFile: (k, f) => inner.getFile(k, f),
    list: (p) => inner.list(p),
    delete: (k) => inner.delete(k),
    deletePrefix: (p) => inner.deletePrefix(p),
    close: () => inner.close(),
  };
  return { b, calls };
}

let local: LocalBlobStore;
beforeEach(async () => {
  local = new LocalBlobStore(fs.mkdtempSync(path.join(dir, 's-')));
  for (let i = 0; i < 5; i++) await local.put(`o/${i}`, Buffer.alloc(1000, i));
});

describe('cachedBlobStore', () => {
  it('answers repeated gets and ranges from memory: hits never reach the backend', async () => {
    const { b, calls } = counting(local);
    const c = cachedBlobStore(b, { maxBytes: 10_000 });
    for (let i = 0; i < 3; i++) expect((await c.get('o/1')).equals(Buffer.alloc(1000, 1))).toBe(true);
    expect(calls.get).toBe(1);
    for (let i = 0; i < 3; i++) expect((await c.getRange('o/2', 100, 50)).equals(Buffer.alloc(50, 2))).toBe(true);
    expect(calls.getRange).toBe(1);
    // A range of an object held whole is a slice of it; its size comes from memory too.
    expect((await c.getRange('o/1', 10, 20)).equals(Buffer.alloc(20, 1))).toBe(true);
    expect(await c.head('o/1')).toEqual({ size: 1000 });
    expect(calls).toEqual({ get: 1, getRange: 1, head: 0 });
    expect(c.stats()).toMatchObject({ hits: 6, misses: 2, bytes: 1050, entries: 2 });
  });

  it('evicts the least recently used objects by bytes', async () => {
    const { b, calls } = counting(local);
    const c = cachedBlobStore(b, { maxBytes: 3000 });
    await c.get('o/0');
    await c.get('o/1');
    await c.get('o/2'); // 3000 bytes: full
    await c.get('o/0'); // o/0 becomes the most recent
    await c.get('o/3'); // evicts o/1, the least recent
    expect(c.stats()).toMatchObject({ bytes: 3000, entries: 3, evictions: 1 });
    const before = calls.get;
    await c.get('o/0');
    await c.get('o/2');
    await c.get('o/3');
    expect(calls.get).toBe(before);
    await c.get('o/1');
    expect(calls.get).toBe(before + 1);
    // Larger than the whole cache: served, not kept (and nothing else evicted for it).
    await local.put('huge', Buffer.alloc(5000));
    expect((await c.get('huge')).length).toBe(5000);
    expect(c.stats().bytes).toBeLessThanOrEqual(3000);
    expect(c.stats().entries).toBe(3);
  });

  it('shares one fetch between concurrent requests for the same key or range', async () => {
    const { b, calls } = counting(local, 30);
    const c = cachedBlobStore(b, { maxBytes: 10_000 });
    const all = await Promise.all([...Array.from({ length: 10 }, () => c.get('o/4')), ...Array.from({ length: 10 }, () => c.getRange('o/3', 0, 10))]);
    expect(all.every((x, i) => x.equals(i < 10 ? Buffer.alloc(1000, 4) : Buffer.alloc(10, 3)))).toBe(true);
    expect(calls).toMatchObject({ get: 1, getRange: 1 });
    expect(c.stats().shared).toBe(18);
    // A failure is shared too, and not kept: the next request asks again.
    const misses = await Promise.all([c.get('nope'), c.get('nope')].map((p) => p.then(() => null, (e) => e)));
    expect(misses.every((e) => e instanceof BlobNotFoundError)).toBe(true);
    expect(calls.get).toBe(2);
    await expect(c.get('nope')).rejects.toBeInstanceOf(BlobNotFoundError);
    expect(calls.get).toBe(3);
  });

  it('drops what it holds of a key written or deleted through it', async () => {
    const { b, calls } = counting(local);
    const c = cachedBlobStore(b, { maxBytes: 10_000 });
    await c.get('o/0');
    await c.getRange('o/0', 0, 10);
    await c.put('o/0', Buffer.from('new'));
    expect((await c.get('o/0')).toString()).toBe('new');
    expect(calls.get).toBe(2);
    await c.delete('o/0');
    await expect(c.get('o/0')).rejects.toBeInstanceOf(BlobNotFoundError);
    await c.get('o/1');
    await c.get('o/2');
    expect(await c.deletePrefix('o/')).toBe(4);
    await expect(c.get('o/1')).rejects.toBeInstanceOf(BlobNotFoundError);
    expect(c.stats().bytes).toBe(0);
  });

  it('does not keep what a fetch begun before a write read', async () => {
    const { b } = counting(local, 40);
    const c = cachedBlobStore(b, { maxBytes: 10_000 });
    const stale = c.get('o/1');
    await new Promise((r) => setTimeout(r, 5));
    await c.put('o/1', Buffer.from('fresh'));
    await stale;
    expect((await c.get('o/1')).toString()).toBe('fresh');
  });

  it('refuses a bad size', () => {
    expect(() => cachedBlobStore(local, { maxBytes: -1 })).toThrow(/maxBytes/);
  });
});
