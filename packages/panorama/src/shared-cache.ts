/**
 * The shared tier of rendered panoramas (cluster mode: the store has a storage backend). Every server keeps its
 * own disk cache (disk-cache.ts) as the first tier; behind it, the files of each render are objects in the
 * cluster's object storage (`StoreKeys.panorama(key, ext)`: `panoramas/<key>.json`, `panoramas/<key>.jpg`, …),
 * so a content URL answered by one replica can be fetched from any other without a render: a local miss looks
 * here and copies what it finds into the local disk cache.
 *
 * - Order: each layer object is written after its sidecar object (the sidecar is put again before every
 *   layer), as the disk cache renames the sidecar in first: a layer object never exists without the record of
 *   whose data it shows, except for a moment when a sweep removes the key (layers first, sidecar last), and a
 *   reader asks for the sidecar before any layer.
 * - Write behind: `write` queues the upload and returns at once; uploads run one at a time in this process, in
 *   order. A failure is logged once (again only after a later upload succeeded) and never reaches a request;
 *   queued bytes are bounded (`maxQueuedBytes`): past it a write is dropped (the key is only missing from the
 *   shared tier, and the next replica to miss it renders it).
 * - Reads: a missing object is a miss; an unreadable one (storage down, a sidecar that does not parse) is a
 *   miss too, logged once: the shared tier is a cache, the request renders or answers "ask again" as it would
 *   without it. Because uploads come after the answer, a client following a redirect to another replica can ask
 *   for a key whose upload is still under way: a content URL's sidecar is looked for again for a moment
 *   (`SIDECAR_WAITS_MS`) before the 404, and a layer whose sidecar is there (uploaded just before it) too
 *   (`LAYER_WAITS_MS`) before it is rendered on demand.
 * - Bounded: a sweep lists the prefix and deletes whole keys, oldest written first, until the total fits
 *   `maxBytes`. S3 keeps no access time (and a COPY per hit to refresh one would cost a write per read), so
 *   "oldest" is the last write of any of the key's objects (LastModified, whole seconds on SeaweedFS): a key
 *   still popular on the replicas stays in their disk caches, and is written again if it is rendered again.
 *   The sweep runs after an upload, at most once per `sweepEveryMs` per process (a LIST of the whole prefix
 *   per request would cost more than the renders it saves); every replica sweeps, and two sweeping at once
 *   delete the same oldest keys.
 */
import { StoreKeys } from '@vantage/store';
import type { BlobStore } from '@vantage/storage';
import type { PanoramaDiskCache, PanoramaSidecar } from './disk-cache.ts';
import { PANORAMA_EXTS, PANORAMA_KEY_RE } from './params.ts';

export interface SharedCacheOptions {
  /** Bytes of all panorama objects (sidecars included) the sweep keeps. Default 2 GiB (the disk cache's default). */
  maxBytes?: number;
  /** Least time between two sweeps started by this process's uploads. Default 60 s. */
  sweepEveryMs?: number;
  /** Bytes of uploads waiting at most; a write past it is dropped. Default 256 MiB. */
  maxQueuedBytes?: number;
  /** Where failures are told (once per run of failures). Default console.error. */
  log?: (message: string) => void;
}

export interface SharedCacheStats {
  /** Layer files found in the shared tier (copied into the local disk cache). */
  hits: number;
  misses: number;
  /** Layer files uploaded (each with its sidecar). */
  writes: number;
  writeErrors: number;
  /** Writes dropped because too many bytes were waiting. */
  dropped: number;
  readErrors: number;
  sweeps: number;
  /** Keys the sweeps deleted (whole: sidecar and layers). */
  sweptKeys: number;
}

/** An object of the prefix: `<key>.json` or `<key>.<layer ext>`. */
const OBJECT_RE = /^([0-9a-f]{32})\.(json|jpg|webp|png|depth\.gz|id\.gz)$/;
const SIDECARS_KEPT = 512;
/**
 * The looks again for a sidecar not there yet (1.55 s in all), and for a layer whose sidecar is (0.35 s): the
 * upload behind the answer of a 1024×512 render (66 KB jpg) was visible 11 and 87 ms after the 303 on SeaweedFS
 * here in two runs on the shared 2 cores (tests/cluster-panoramas.test.ts prints it), so these cover a queue of
 * uploads on a busy replica 18 to 140 times longer; a key that never comes pays its 404 that late, which only a
 * URL no fresh redirect gave meets.
 */
export const SIDECAR_WAITS_MS = [50, 100, 200, 400, 800];
export const LAYER_WAITS_MS = [50, 100, 200];

const sleep = (ms: number) => new Promise((r) => setTimeout(r, ms));
const isNotFound = (e: unknown): boolean => (e as Error)?.name === 'BlobNotFoundError';
const oneLine = (e: unknown): string => String((e as Error)?.message ?? e).split('\n')[0].slice(0, 300);

export class PanoramaSharedCache {
  readonly maxBytes: number;
  readonly sweepEveryMs: number;
  readonly maxQueuedBytes: number;
  private readonly log: (message: string) => void;
  private readonly st: SharedCacheStats = { hits: 0, misses: 0, writes: 0, writeErrors: 0, dropped: 0, readErrors: 0, sweeps: 0, sweptKeys: 0 };
  /** Uploads (and the sweeps they start), one after the other. */
  private tail: Promise<void> = Promise.resolve();
  private queuedBytes = 0;
  private lastSweep = -Infinity;
  /** Whether the last upload failed (its error was logged; the next failures are not, until one succeeds). */
  private writeFailing = false;
  private readFailing = false;
  /** Sidecars read lately (a content URL reads one for its rights check, then again for its layer). */
  private readonly sidecars = new Map<string, PanoramaSidecar>();
  /** Copies into the disk cache under way, by `<key>.<ext>` (concurrent misses share one download). */
  private readonly fetching = new Map<string, Promise<boolean>>();

  constructor(readonly blobs: BlobStore, o: SharedCacheOptions = {}) {
    this.maxBytes = o.maxBytes ?? 2 * 2 ** 30;
    this.sweepEveryMs = o.sweepEveryMs ?? 60_000;
    this.maxQueuedBytes = o.maxQueuedBytes ?? 256 * 2 ** 20;
    for (const [name, v] of [['maxBytes', this.maxBytes], ['sweepEveryMs', this.sweepEveryMs], ['maxQueuedBytes', this.maxQueuedBytes]] as const) {
      if (!Number.isFinite(v) || v < 0) throw new Error(`panorama shared cache: ${name} ${v} is not a non-negative number`);
    }
    this.log = o.log ?? ((m) => console.error(m));
  }

  stats(): SharedCacheStats {
    return { ...this.st };
  }

  /**
   * The sidecar of a key in the shared tier, or null (not there, or unreadable: logged once). `wait`: looked for
   * again over SIDECAR_WAITS_MS when not there (an upload under way on the replica that rendered it).
   */
  async sidecar(key: string, o: { wait?: boolean } = {}): Promise<PanoramaSidecar | null> {
    let side = await this.sidecarNow(key);
    for (const ms of o.wait ? SIDECAR_WAITS_MS : []) {
      if (side) break;
      await sleep(ms);
      side = await this.sidecarNow(key);
    }
    return side;
  }

  private async sidecarNow(key: string): Promise<PanoramaSidecar | null> {
    if (!PANORAMA_KEY_RE.test(key)) return null;
    const kept = this.sidecars.get(key);
    if (kept) return kept;
    const objectKey = StoreKeys.panorama(key, 'json');
    let side: PanoramaSidecar;
    try {
      side = JSON.parse((await this.blobs.get(objectKey)).toString('utf8')) as PanoramaSidecar;
      if (side?.key !== key || !Array.isArray(side.datasets)) throw new Error(`"${objectKey}" is not the sidecar of panorama ${key}`);
    } catch (e) {
      if (!isNotFound(e)) this.readFailed(objectKey, e);
      return null;
    }
    this.readFailing = false;
    if (this.sidecars.size >= SIDECARS_KEPT) this.sidecars.delete(this.sidecars.keys().next().value as string);
    this.sidecars.set(key, side);
    return side;
  }

  /**
   * Copies a layer file of a key from the shared tier into the disk cache (with its sidecar). True when the
   * disk cache has it now; false when the shared tier has no such file (or could not be read).
   */
  fetchInto(disk: PanoramaDiskCache, key: string, ext: string): Promise<boolean> {
    if (!PANORAMA_KEY_RE.test(key) || !(ext in PANORAMA_EXTS)) return Promise.resolve(false);
    const name = `${key}.${ext}`;
    let p = this.fetching.get(name);
    if (!p) {
      p = this.copy(disk, key, ext).finally(() => this.fetching.delete(name));
      this.fetching.set(name, p);
    }
    return p;
  }

  private async copy(disk: PanoramaDiskCache, key: string, ext: string): Promise<boolean> {
    const side = await this.sidecar(key);
    if (!side) return this.st.misses++, false;
    const objectKey = StoreKeys.panorama(key, ext);
    let bytes: Buffer | null = null;
    for (const ms of [0, ...LAYER_WAITS_MS]) {
      if (ms) await sleep(ms);
      try {
        bytes = await this.blobs.get(objectKey);
        break;
      } catch (e) {
        if (!isNotFound(e)) {
          this.readFailed(objectKey, e);
          break;
        }
      }
    }
    if (!bytes) return this.st.misses++, false;
    await disk.put(key, ext, bytes, side);
    this.st.hits++;
    return true;
  }

  private readFailed(objectKey: string, e: unknown): void {
    this.st.readErrors++;
    if (!this.readFailing) this.log(`vantage panoramas: shared cache: reading ${objectKey} in ${this.blobs.url} failed (served as a miss; further failures not logged until a read succeeds): ${oneLine(e)}`);
    this.readFailing = true;
  }

  /**
   * Queues the upload of a layer file of a key (its sidecar first) and returns at once: the answer of the
   * render that made it does not wait for the object storage. `body` is the file's bytes, or a function making
   * them when the upload's turn comes (an encoding nobody waits for) with the bytes it holds meanwhile (`size`,
   * what the queue's bound counts).
   */
  write(key: string, ext: string, body: Uint8Array | { size: number; make: () => Promise<Uint8Array> }, side: PanoramaSidecar): void {
    if (!PANORAMA_KEY_RE.test(key) || !(ext in PANORAMA_EXTS)) throw new Error(`panorama shared cache: bad name ${key}.${ext}`);
    const sideBytes = Buffer.from(JSON.stringify(side));
    const n = (body instanceof Uint8Array ? body.length : body.size) + sideBytes.length;
    if (this.queuedBytes + n > this.maxQueuedBytes) {
      this.st.dropped++;
      return;
    }
    this.queuedBytes += n;
    this.tail = this.tail.then(async () => {
      try {
        const bytes = body instanceof Uint8Array ? body : await body.make();
        await this.blobs.put(StoreKeys.panorama(key, 'json'), sideBytes);
        await this.blobs.put(StoreKeys.panorama(key, ext), bytes);
        this.st.writes++;
        this.writeFailing = false;
      } catch (e) {
        this.st.writeErrors++;
        if (!this.writeFailing) this.log(`vantage panoramas: shared cache: writing ${StoreKeys.panorama(key, ext)} to ${this.blobs.url} failed (the panorama is served from this server only; further failures not logged until a write succeeds): ${oneLine(e)}`);
        this.writeFailing = true;
        return;
      } finally {
        this.queuedBytes -= n;
      }
      if (performance.now() - this.lastSweep >= this.sweepEveryMs) {
        await this.sweep().catch((e) => this.log(`vantage panoramas: shared cache: sweep of ${StoreKeys.panoramas} in ${this.blobs.url} failed: ${oneLine(e)}`));
      }
    });
  }

  /** Resolves once every upload queued so far (and a sweep it started) is done. */
  idle(): Promise<void> {
    return this.tail;
  }

  /**
   * Deletes whole keys, oldest written first, until the prefix holds at most `maxBytes` (the newest key is kept
   * even when alone too big, as in the disk cache); layer objects without a sidecar (a key a sweep was deleting
   * while a layer was uploaded) go too. Returns the keys deleted and the bytes left.
   */
  async sweep(): Promise<{ deleted: number; bytes: number }> {
    this.lastSweep = performance.now();
    this.st.sweeps++;
    const keys = new Map<string, { names: string[]; bytes: number; written: number; sidecar: boolean }>();
    for await (const o of this.blobs.list(StoreKeys.panoramas)) {
      const m = OBJECT_RE.exec(o.key.slice(StoreKeys.panoramas.length));
      if (!m) continue; // not a name this tier writes: left alone, not counted
      let k = keys.get(m[1]);
      if (!k) keys.set(m[1], (k = { names: [], bytes: 0, written: 0, sidecar: false }));
      k.names.push(o.key);
      k.bytes += o.size;
      k.written = Math.max(k.written, o.modified ?? 0);
      if (m[2] === 'json') k.sidecar = true;
    }
    let total = 0;
    const drop: string[] = [];
    const kept: [string, { bytes: number; written: number }][] = [];
    for (const [key, k] of keys) {
      if (k.sidecar) {
        kept.push([key, k]);
        total += k.bytes;
      } else drop.push(key);
    }
    kept.sort((a, b) => a[1].written - b[1].written || (a[0] < b[0] ? -1 : 1));
    for (let i = 0; total > this.maxBytes && i < kept.length - 1; i++) {
      drop.push(kept[i][0]);
      total -= kept[i][1].bytes;
    }
    for (const key of drop) {
      this.sidecars.delete(key);
      // Layers first, sidecar last: never a layer object left without its sidecar.
      const names = keys.get(key)!.names.sort((a, b) => Number(a.endsWith('.json')) - Number(b.endsWith('.json')));
      for (const name of names) await this.blobs.delete(name);
    }
    const deleted = drop.filter((k) => keys.get(k)!.sidecar).length;
    this.st.sweptKeys += deleted;
    return { deleted, bytes: total };
  }
}
