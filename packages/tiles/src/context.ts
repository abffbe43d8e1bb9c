/**
 * What every tile route shares: the store, the catalog cache, the byte caches, the rights hook, and the rules
 * built on them (a dataset the caller may not view is a 404; answers about non-public datasets are cacheable
 * by the browser only; brotli payloads re-encoded for clients without brotli).
 */
import type { IncomingMessage } from 'node:http';
import zlib from 'node:zlib';
import { HttpError } from '@vantage/access/http';
import { LazCompressPool } from '@vantage/export';
import { PanoramaRenderer } from '@vantage/panorama';
import type { Store } from '@vantage/store';
import { CatalogCache, type VersionEntry } from './catalog-cache.ts';
import { ByteLru } from './http.ts';

export const IMMUTABLE = 'public, max-age=31536000, immutable';
export const HIERARCHY_CACHE = 'public, max-age=60';
export const REVALIDATE = 'no-cache';

/** Dataset rights, as the server's access control answers them (see TileRouterOptions.access). */
export interface TileAccess {
  /**
   * Whether the request may view the dataset, and whether the dataset is public (what decides the answers'
   * Cache-Control), in one awaited check per request: nothing of it is kept past the request, so a revoke
   * counts from the next one.
   */
  view(req: IncomingMessage, datasetId: string): Promise<{ canView: boolean; public: boolean }>;
  /** The dataset's owner (the library's `owner`), or null when it has none. */
  owner?(datasetId: string): Promise<{ id: string; name: string } | null>;
  /**
   * Whether a share link token the request presents outside the X-Vantage-Share header (the `share` query
   * parameter of a download URL: a link in a page cannot send headers) gives view on the dataset.
   */
  canViewWithLink?(req: IncomingMessage, datasetId: string, token: string): Promise<boolean>;
  /**
   * The datasets of a workspace the request may view (the workspace's own view right); throws the access
   * package's 404 HttpError when the workspace does not exist for the caller. Without it, the workspace
   * routes of the tile API answer 404.
   */
  workspaceDatasets?(req: IncomingMessage, workspaceId: string): Promise<string[]>;
}

/** Per request: the public flag of each dataset its rights check found (what `scoped` reads). */
const PUBLIC = Symbol('vantage.tiles.public');
type WithPublic = { [PUBLIC]?: Map<string, boolean> };

export interface TileContextOptions {
  transcodeCacheBytes?: number;
  hierarchyCacheBytes?: number;
  gzipLevel?: number;
  access?: TileAccess;
  exports?: { concurrent?: number; queued?: number };
  /**
   * Server-rendered panoramas (routes/panoramas.ts): decoded nodes kept in memory (default 1 GiB), render
   * workers (default 2), the disk cache's bound (`<store>/cache/panoramas/`, default 2 GiB), renders at once
   * (default 1) and waiting (default 8; more: 503). With a storage backend (cluster mode) the renders are shared
   * through it too: `sharedBytes` bounds them there (default: the disk cache's bound), swept at most every
   * `sharedSweepMs` (default 60 s) per server (@vantage/panorama/shared-cache).
   */
  panoramas?: { cacheBytes?: number; workers?: number; diskBytes?: number; concurrent?: number; queued?: number; sharedBytes?: number; sharedSweepMs?: number };
}

export class TileContext {
  readonly catalog: CatalogCache;
  /** gzip/identity re-encodings of stored payloads, by `<version>/…` keys. */
  readonly transcoded: ByteLru<Buffer>;
  /** Hierarchy pages, by `<version>/h/…` keys. */
  readonly pages: ByteLru<Buffer>;
  readonly access?: TileAccess;
  /** Worker threads compressing the LAZ chunks of exports (started on the first LAZ export). */
  readonly lazPool = new LazCompressPool();
  /** Exports running at once, and waiting for a slot. */
  readonly exportSlots: Slots;
  /** Panorama renders running at once, and waiting for a slot. */
  readonly renderSlots: Slots;
  readonly panoramaOptions: NonNullable<TileContextOptions['panoramas']>;
  private panoramaRenderer: PanoramaRenderer | undefined;
  /** `local`'s downloads by version and layer set (cluster mode). */
  private readonly materialized = new Map<string, Promise<void>>();
  private readonly gzipLevel: number;

  constructor(readonly store: Store, opts: TileContextOptions = {}) {
    this.catalog = new CatalogCache(store);
    this.transcoded = new ByteLru<Buffer>(opts.transcodeCacheBytes ?? 64 * 2 ** 20);
    this.pages = new ByteLru<Buffer>(opts.hierarchyCacheBytes ?? 16 * 2 ** 20);
    this.gzipLevel = opts.gzipLevel ?? 4;
    this.access = opts.access;
    this.exportSlots = new Slots(opts.exports?.concurrent ?? 2, opts.exports?.queued ?? 8);
    this.panoramaOptions = opts.panoramas ?? {};
    this.renderSlots = new Slots(this.panoramaOptions.concurrent ?? 1, this.panoramaOptions.queued ?? 8);
    this.catalog.onRetire = (version) => {
      this.transcoded.dropPrefix(`${version}/`);
      this.pages.dropPrefix(`${version}/`);
    };
  }

  /** The current version of a dataset the caller may view; otherwise the same 404 as for no dataset at all. */
  async dataset(id: string, req: IncomingMessage): Promise<VersionEntry> {
    const e = this.catalog.get(id);
    if (!e || (this.access && !(await this.checkView(req, id)))) throw new HttpError(404, 'dataset_not_found', `no dataset "${id}"`);
    return e;
  }

  /** The same, the caller's rights or a share link token (`TileAccess.canViewWithLink`) letting it view the dataset. */
  async datasetWithLink(id: string, req: IncomingMessage, token: string): Promise<VersionEntry> {
    const e = this.catalog.get(id);
    const a = this.access;
    if (!e || (a && !(await this.checkView(req, id)) && !(await a.canViewWithLink?.(req, id, token)))) throw new HttpError(404, 'dataset_not_found', `no dataset "${id}"`);
    return e;
  }

  /**
   * The version's files on this host before a route reads them through the store's synchronous paths
   * (exports, 3D Tiles, panoramas: `layout.nodesFile`, `layerFile`, worker threads opening them). With a
   * storage backend (cluster mode) that is `store.materialize` (one download per version and layer set, shared
   * by concurrent requests; remembered here so later requests skip even its file checks); on the embedded
   * store the files are there already: nothing to wait for.
   */
  local(e: VersionEntry): Promise<void> | undefined {
    if (!this.store.storage) return undefined;
    const key = `${e.meta.dir}/${e.layers().map((l) => `${l.name}@${l.version}`).join(',')}`;
    let p = this.materialized.get(key);
    if (!p) {
      if (this.materialized.size >= 10_000) this.materialized.clear();
      p = this.store.materialize(e.meta.id);
      p.catch(() => this.materialized.delete(key));
      this.materialized.set(key, p);
    }
    return p;
  }

  /** Whether the request may view the dataset (the access hook), noting the public flag on the request. */
  async checkView(req: IncomingMessage, id: string): Promise<boolean> {
    if (!this.access) return true;
    const v = await this.access.view(req, id);
    ((req as WithPublic)[PUBLIC] ??= new Map()).set(id, v.public);
    return v.canView;
  }

  /**
   * Cache-Control for an answer about one dataset: shared caches only for public ones. What is public is what
   * the request's rights check (`dataset`, `checkView`) found; a dataset it did not check counts as private.
   */
  scoped(id: string, policy: string, req: IncomingMessage): string {
    return !this.access || (req as WithPublic)[PUBLIC]?.get(id) === true ? policy : policy.replace(/^public\b/, 'private').replace(/^no-cache$/, 'private, no-cache');
  }

  /** A stored (brotli) payload for a client without brotli: decompressed, gzipped if it takes gzip, cached. */
  transcode(stored: Buffer, coding: string, cacheKey: string, send: (b: Buffer, enc?: string) => void, next: (e: unknown) => void, done?: () => void): void {
    zlib.brotliDecompress(stored, (err2, raw) => {
      done?.();
      if (err2) return next(err2);
      if (coding === 'identity') {
        this.transcoded.set(cacheKey, raw);
        return send(raw);
      }
      zlib.gzip(raw, { level: this.gzipLevel }, (err3, gz) => {
        if (err3) return next(err3);
        this.transcoded.set(cacheKey, gz);
        send(gz, 'gzip');
      });
    });
  }

  /** The panorama engine (its workers and node cache), started by the first panorama request. */
  get panoramas(): PanoramaRenderer {
    const o = this.panoramaOptions;
    return (this.panoramaRenderer ??= new PanoramaRenderer(this.store, { cacheBytes: o.cacheBytes, workers: o.workers }));
  }

  close(): void {
    this.catalog.close();
    void this.lazPool.close();
    void this.panoramaRenderer?.close();
  }
}

/**
 * A counting semaphore with a bounded FIFO queue: `take` resolves with a release function once a slot is
 * free, fails at once when the queue is full (`null`), and leaves the queue when its signal aborts (a client
 * that gave up waiting). A released slot passes straight to the first in the queue.
 */
export class Slots {
  private running = 0;
  private waiting: (() => void)[] = [];

  constructor(readonly max: number, readonly maxQueued: number) {}

  get busy(): { running: number; waiting: number } {
    return { running: this.running, waiting: this.waiting.length };
  }

  async take(signal: AbortSignal): Promise<(() => void) | null> {
    signal.throwIfAborted();
    if (this.running < this.max) {
      this.running++;
      return this.releaser();
    }
    if (this.waiting.length >= this.maxQueued) return null;
    await new Promise<void>((resolve, reject) => {
      const go = (): void => {
        signal.removeEventListener('abort', gaveUp);
        resolve();
      };
      const gaveUp = (): void => {
        this.waiting = this.waiting.filter((w) => w !== go);
        reject(signal.reason);
      };
      this.waiting.push(go);
      signal.addEventListener('abort', gaveUp, { once: true });
    });
    return this.releaser();
  }

  private releaser(): () => void {
    let done = false;
    return () => {
      if (done) return;
      done = true;
      const next = this.waiting.shift();
      if (next) next(); // the slot passes on: `running` stays
      else this.running--;
    };
  }
}
