/**
 * Per-dataset-version state of the tile service: metadata, node records and one open file descriptor
 * of `nodes.bin` (payloads are read with one positioned read each, never open/close per request).
 *
 * The catalog can change under a running server (an ingest in another process publishes a new version):
 * sqlite's `PRAGMA data_version` changes whenever another connection commits, so every request costs one
 * cheap pragma call and metadata is re-read only after a commit. A replaced version is retired: its fd is
 * closed once no read is in flight (the file may already be unlinked; the open fd keeps it readable).
 *
 * With payloads in object storage (cluster mode: `store.storage` an S3 bucket, wrapped by the store in its
 * in-memory cache of immutable objects) a payload is a range read of the version's `nodes.bin` object by its
 * own key (the entry's version, never whatever is current by the time the read starts); a folder given as
 * storage keeps the fd path on that folder's file.
 */
import fs from 'node:fs';
import { HttpError } from '@vantage/access/http';
import { BlobNotFoundError, LocalBlobStore, type BlobStore } from '@vantage/storage';
import { StoreKeys, type DatasetMeta, type LayerMeta, type NodeRecord, type Store } from '@vantage/store';

const MAX_CACHED_NODES = 500_000;

/**
 * Reusable read buffers in power-of-two size classes. Fresh large buffers are fresh mmap'ed pages: every
 * request would fault them in (in the thread-pool thread doing the read) and unmap them after the write,
 * both serialised on the kernel's mm lock; reusing them keeps the serving path free of page faults.
 * Bounded: at most `maxBytes` are kept; a buffer is returned only once its response has been written.
 */
export class BufferPool {
  private free = new Map<number, Buffer[]>();
  private kept = 0;

  constructor(private readonly maxBytes = 64 * 2 ** 20, private readonly maxBuffer = 8 * 2 ** 20) {}

  private static classOf(n: number): number {
    return Math.max(4096, 2 ** Math.ceil(Math.log2(Math.max(1, n))));
  }

  /** A buffer of at least n bytes (use `.subarray(0, n)`). */
  take(n: number): Buffer {
    const size = BufferPool.classOf(n);
    const list = this.free.get(size);
    const b = list?.pop();
    if (b) {
      this.kept -= size;
      return b;
    }
    return Buffer.allocUnsafeSlow(size);
  }

  give(b: Buffer): void {
    const size = b.length;
    if (size > this.maxBuffer || this.kept + size > this.maxBytes || size !== BufferPool.classOf(size)) return;
    let list = this.free.get(size);
    if (!list) this.free.set(size, (list = []));
    list.push(b);
    this.kept += size;
  }
}

export class VersionEntry {
  readonly version: string;
  checkedAt: number;
  private fd: number | undefined;
  private refs = 0;
  private retired = false;
  private nodes = new Map<string, NodeRecord>();
  /** The version's layers, re-read after every catalog commit (layers change without a new dataset version). */
  private layerList: LayerMeta[] | undefined;

  /** The object store payloads are read from, or null: one fd on the local `nodes.bin` (the embedded default). */
  private readonly remote: BlobStore | null;

  constructor(private readonly store: Store, public meta: DatasetMeta, dataVersion: number, private readonly pool: BufferPool) {
    this.version = meta.dir.slice(meta.dir.indexOf('@') + 1);
    this.checkedAt = dataVersion;
    this.remote = store.storage && !(store.storage instanceof LocalBlobStore) ? store.storage : null;
  }

  /** The node record, cached (a version's nodes never change). */
  node(key: string): NodeRecord | undefined {
    let n = this.nodes.get(key);
    if (n) return n;
    n = this.store.node(this.meta.id, key);
    if (n) {
      if (this.nodes.size >= MAX_CACHED_NODES) this.nodes.clear();
      this.nodes.set(key, n);
    }
    return n;
  }

  layers(): LayerMeta[] {
    this.layerList ??= this.store.listLayers(this.meta.id).filter((l) => l.datasetDir === this.meta.dir);
    return this.layerList;
  }

  layer(name: string): LayerMeta | undefined {
    return this.layers().find((l) => l.name === name);
  }

  /** Forget cached layers (the catalog changed). */
  invalidateLayers(): void {
    this.layerList = undefined;
  }

  /**
   * One positioned read of a node's stored (brotli-compressed) payload into a pooled buffer; `done` hands
   * the buffer back once the caller no longer needs it (after the response is written).
   */
  read(node: NodeRecord, cb: (err: Error | null, buf?: Buffer, done?: () => void) => void): void {
    if (this.remote) {
      this.readRemote(this.remote, node, cb);
      return;
    }
    let fd: number;
    try {
      if (this.fd === undefined) {
        // meta.dir matches /^[a-z0-9-]+@[a-z0-9-]+$/ (catalog schema): the path stays inside the store.
        const storage = this.store.storage;
        this.fd = fs.openSync(storage instanceof LocalBlobStore ? storage.file(StoreKeys.nodes(this.meta.dir)) : this.store.layout.nodesFile(this.meta.dir), 'r');
      }
      fd = this.fd;
    } catch (e) {
      cb(e as Error);
      return;
    }
    this.refs++;
    const whole = this.pool.take(node.byteSize);
    fs.read(fd, whole, 0, node.byteSize, node.byteOffset, (err, n) => {
      this.release();
      if (err || n !== node.byteSize) {
        this.pool.give(whole);
        cb(err ?? new Error(`node ${node.key} of ${this.meta.dir} is truncated on disk`));
      } else {
        cb(null, whole.subarray(0, n), () => this.pool.give(whole));
      }
    });
  }

  /**
   * A range read of the version's object (a cache hit when the store wraps it in cachedBlobStore). The buffer
   * may be the cache's: no `done`, it never goes to the pool. The callback runs outside the promise chain, as
   * an fs callback would (an exception in it is not swallowed as a rejection). A version whose objects were
   * removed (replaced, deleted) since the lookup is the client's stale version: 404 as the route documents.
   */
  private readRemote(storage: BlobStore, node: NodeRecord, cb: (err: Error | null, buf?: Buffer) => void): void {
    storage.getRange(StoreKeys.nodes(this.meta.dir), node.byteOffset, node.byteSize).then(
      (buf) => process.nextTick(cb, null, buf),
      (err) => process.nextTick(cb, staleOr(this.store, this.meta.id, this.meta.dir, err as Error)),
    );
  }

  retire(): void {
    this.retired = true;
    this.nodes.clear();
    this.maybeClose();
  }

  private release(): void {
    this.refs--;
    this.maybeClose();
  }

  private maybeClose(): void {
    if (this.retired && this.refs === 0 && this.fd !== undefined) {
      const fd = this.fd;
      this.fd = undefined;
      fs.close(fd, () => {});
    }
  }
}

/**
 * A read of a dataset version's payload failed with `err`: when the version is no longer the current one
 * (replaced or deleted since the lookup, its objects removed), the client's version is stale (404, as the routes
 * document); otherwise (the current version's object missing) it stays a server error.
 */
export function staleOr(store: Store, id: string, dir: string, err: Error): Error {
  if (!(err instanceof BlobNotFoundError) && (err as NodeJS.ErrnoException).code !== 'ENOENT') return err;
  const now = store.getDataset(id);
  if (now?.dir === dir) return err;
  const version = dir.slice(dir.indexOf('@') + 1);
  return now
    ? new HttpError(404, 'stale_version', `version ${version} of dataset "${id}" was replaced; reload its metadata`, { current: now.dir.slice(now.dir.indexOf('@') + 1) })
    : new HttpError(404, 'dataset_not_found', `no dataset "${id}"`);
}

export class CatalogCache {
  private dataVersion = -1;
  private entries = new Map<string, VersionEntry>();
  private listCache: { at: number; body: Buffer } | undefined;
  private readonly pool = new BufferPool();
  private readonly dataVersionStmt;
  /** Called with a version when it is retired (to drop derived caches). */
  onRetire: (version: string) => void = () => {};

  constructor(private readonly store: Store) {
    this.dataVersionStmt = store.db.prepare('PRAGMA data_version').pluck();
  }

  /** Catalog revision: sqlite's data_version (other connections' commits) plus this connection's writes. */
  private refresh(): number {
    const v = (this.dataVersionStmt.get() as number) * 2 ** 24 + (this.store.localWrites % 2 ** 24);
    if (v !== this.dataVersion) {
      this.dataVersion = v;
      this.listCache = undefined;
    }
    return v;
  }

  /** The current version of a dataset, or undefined when there is no such dataset. */
  get(id: string): VersionEntry | undefined {
    const dv = this.refresh();
    const e = this.entries.get(id);
    if (e && e.checkedAt === dv) return e;
    const meta = this.store.getDataset(id);
    if (e && meta && e.meta.dir === meta.dir) {
      e.meta = meta;
      e.checkedAt = dv;
      e.invalidateLayers();
      return e;
    }
    if (e) {
      e.retire();
      this.entries.delete(id);
      this.onRetire(e.version);
    }
    if (!meta) return undefined;
    const fresh = new VersionEntry(this.store, meta, dv, this.pool);
    this.entries.set(id, fresh);
    return fresh;
  }

  /** A body built from the dataset list, rebuilt only after the catalog changed. */
  list(build: (metas: DatasetMeta[]) => Buffer): Buffer {
    const dv = this.refresh();
    if (this.listCache?.at !== dv) this.listCache = { at: dv, body: build(this.store.listDatasets()) };
    return this.listCache.body;
  }

  close(): void {
    for (const e of this.entries.values()) e.retire();
    this.entries.clear();
  }
}
