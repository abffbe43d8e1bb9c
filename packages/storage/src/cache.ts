/**
 * An in-memory LRU over a BlobStore, by bytes, of whole objects and of ranges: what servers wrap S3 in. The issue
 * measured SeaweedFS at ~1 k GET/s of 16 KiB objects on loopback, far below what the tile server answers from
 * memory, and published objects are immutable (a new version has a new key), so a hit never has to ask the
 * backend. Concurrent requests for the same object or range share one fetch. Writes and deletes through the
 * cache drop what it holds of those keys; writes made elsewhere to a cached key are not seen (immutable keys only).
 *
 * Buffers handed out are shared with the cache: callers must not modify them.
 */
import { checkPrefix } from './keys.ts';
import type { BlobStore } from './types.ts';

export interface BlobCacheStats {
  hits: number;
  misses: number;
  /** Requests that joined a fetch already in flight. */
  shared: number;
  evictions: number;
  bytes: number;
  entries: number;
  maxBytes: number;
}

export type CachedBlobStore = BlobStore & {
  readonly inner: BlobStore;
  stats(): BlobCacheStats;
  /** Forgets everything held. */
  clear(): void;
};

interface Entry {
  blobKey: string;
  data: Buffer;
}

const wholeId = (key: string): string => `o\u0000${key}`;
const rangeId = (key: string, offset: number, length: number): string => `r\u0000${key}\u0000${offset}\u0000${length}`;

export function cachedBlobStore(inner: BlobStore, o: { maxBytes: number }): CachedBlobStore {
  if (!Number.isFinite(o.maxBytes) || o.maxBytes < 0) throw new Error(`cachedBlobStore: maxBytes ${o.maxBytes} is not a non-negative number`);
  const maxBytes = o.maxBytes;
  /** Insertion order is recency order: a hit moves its entry to the end, eviction takes from the front. */
  const lru = new Map<string, Entry>();
  /** The cache ids held per blob key (to drop every range of a key on a write). */
  const byKey = new Map<string, Set<string>>();
  const inflight = new Map<string, { blobKey: string; p: Promise<Buffer> }>();
  /** Bumped when a key is written or deleted: a fetch begun before must not store what it read. */
  const generation = new Map<string, number>();
  let epoch = 0; // bumped by deletePrefix/clear: every fetch in flight then is stale
  const st = { hits: 0, misses: 0, shared: 0, evictions: 0, bytes: 0 };

  const drop = (id: string): void => {
    const e = lru.get(id);
    if (!e) return;
    lru.delete(id);
    st.bytes -= e.data.length;
    const ids = byKey.get(e.blobKey);
    ids?.delete(id);
    if (ids && ids.size === 0) byKey.delete(e.blobKey);
  };

  const store = (id: string, blobKey: string, data: Buffer): void => {
    if (data.length > maxBytes) return; // larger than the whole cache: served, not kept
    drop(id);
    lru.set(id, { blobKey, data });
    st.bytes += data.length;
    let ids = byKey.get(blobKey);
    if (!ids) byKey.set(blobKey, (ids = new Set()));
    ids.add(id);
    while (st.bytes > maxBytes) {
      const oldest = lru.keys().next().value as string;
      drop(oldest);
      st.evictions++;
    }
  };

  const hit = (id: string): Buffer | undefined => {
    const e = lru.get(id);
    if (!e) return undefined;
    lru.delete(id);
    lru.set(id, e);
    return e.data;
  };

  const invalidate = (key: string): void => {
    generation.set(key, (generation.get(key) ?? 0) + 1);
    for (const id of [...(byKey.get(key) ?? [])]) drop(id);
    // A request after the write must not join a fetch begun before it.
    for (const [id, f] of inflight) if (f.blobKey === key) inflight.delete(id);
  };

  const fetchShared = (id: string, blobKey: string, fetch: () => Promise<Buffer>): Promise<Buffer> => {
    const cached = hit(id);
    if (cached) {
      st.hits++;
      return Promise.resolve(cached);
    }
    const pending = inflight.get(id);
    if (pending) {
      st.shared++;
      return pending.p;
    }
    st.misses++;
    const gen = generation.get(blobKey) ?? 0;
    const ep = epoch;
    const p = fetch()
      .then((data) => {
        if ((generation.get(blobKey) ?? 0) === gen && epoch === ep) store(id, blobKey, data);
        return data;
      })
      .finally(() => {
        if (inflight.get(id)?.p === p) inflight.delete(id);
      });
    inflight.set(id, { blobKey, p });
    return p;
  };

  return {
    inner,
    url: inner.url,
    kind: inner.kind,
    get: (key) => fetchShared(wholeId(key), key, () => inner.get(key)),
    getRange(key, offset, length) {
      // A range of an object held whole is a slice of it (no fetch); a fresh range is fetched and kept on its own.
      const whole = lru.get(wholeId(key));
      if (whole && offset + length <= whole.data.length && Number.isSafeInteger(offset) && offset >= 0 && Number.isSafeInteger(length) && length >= 0) {
        hit(wholeId(key));
        st.hits++;
        return Promise.resolve(whole.data.subarray(offset, offset + length));
      }
      return fetchShared(rangeId(key, offset, length), key, () => inner.getRange(key, offset, length));
    },
    async put(key, body) {
      invalidate(key);
      try {
        await inner.put(key, body);
      } finally {
        invalidate(key);
      }
    },
    async putFile(key, file) {
      invalidate(key);
      try {
        await inner.putFile(key, file);
      } finally {
        invalidate(key);
      }
    },
    getFile: (key, file) => inner.getFile(key, file),
    async head(key) {
      const whole = lru.get(wholeId(key));
      if (whole) {
        st.hits++;
        return { size: whole.data.length };
      }
      return inner.head(key);
    },
    list: (prefix) => inner.list(prefix),
    async delete(key) {
      invalidate(key);
      try {
        await inner.delete(key);
      } finally {
        invalidate(key);
      }
    },
    async deletePrefix(prefix) {
      checkPrefix(prefix);
      const forget = () => {
        epoch++;
        for (const key of [...byKey.keys()]) if (key.startsWith(prefix)) invalidate(key);
        for (const [id, f] of inflight) if (f.blobKey.startsWith(prefix)) inflight.delete(id);
      };
      forget();
      try {
        return await inner.deletePrefix(prefix);
      } finally {
        forget();
      }
    },
    close: () => inner.close(),
    stats: () => ({ ...st, entries: lru.size, maxBytes }),
    clear() {
      epoch++;
      inflight.clear();
      for (const id of [...lru.keys()]) drop(id);
    },
  };
}
