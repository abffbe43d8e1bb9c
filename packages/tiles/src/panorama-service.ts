/**
 * What the panorama routes share: a request's view resolved against the datasets it draws (rights, default
 * style, attributes, position), its content key, renders (one flight per key, in the context's render slots,
 * left when every client waiting for it has gone), the renders kept in memory and the disk cache; in cluster
 * mode (the store has a storage backend) behind the disk cache the shared tier in object storage
 * (@vantage/panorama/shared-cache), so a key rendered by one replica is answered by every other one.
 */
import { createHash } from 'node:crypto';
import type { IncomingMessage, ServerResponse } from 'node:http';
import path from 'node:path';
import { HttpError } from '@vantage/access/http';
import { DEFAULT_BUDGET, PanoramaInputError, type PanoramaDataset, type PanoramaStyle, type Rendered, type RenderRequest } from '@vantage/panorama';
import { PanoramaDiskCache, type PanoramaSidecar } from '@vantage/panorama/disk-cache';
import { PanoramaSharedCache } from '@vantage/panorama/shared-cache';
import { decodeGBufferAsync, encodeColor, encodeGBufferAsync } from '@vantage/panorama/encode';
import { PANORAMA_EXTS, canonicalJson, grownBox, insideBox, type PanoramaParams } from '@vantage/panorama/params';
import type { PanoramaView } from '@vantage/panorama/projection';
import type { CachedBlobStore } from '@vantage/storage';
import type { StyleName } from '@vantage/styles';
import type { VersionEntry } from './catalog-cache.ts';
import { IMMUTABLE, type TileContext } from './context.ts';
import { ByteLru } from './http.ts';

/**
 * Bumped whenever the engine would draw the same parameters differently (a new LOD rule, a colour fix): part
 * of every key, so a picture cached by an older server is never served as the new one's.
 */
export const RENDER_REVISION = 1;

/** A view, its datasets (the caller may view each) and what follows from them. */
export interface Resolved {
  p: PanoramaParams & { style: StyleName };
  entries: VersionEntry[];
  datasets: PanoramaDataset[];
  key: string;
  /** The same without the encoding's quality: what renders (in memory, in flight) are shared by, so a pick finds the picture whatever quality it was encoded at. */
  renderKey: string;
  /** Cache-Control of the content: private when a dataset drawn is not public. */
  immutable: string;
  /** Cache-Control of answers that change with the catalog (the redirect). */
  revalidate: string;
}

const bad = (param: string, message: string) => new HttpError(400, 'bad_request', `invalid query: ${param}: ${message}`);

/** rgb when every dataset drawn has RGB, else elevation (the thick viewer's choice for one dataset). */
export function defaultStyle(entries: readonly VersionEntry[]): StyleName {
  return entries.every((e) => ['red', 'green', 'blue'].every((c) => e.meta.dimensions.some((d) => d.name === c))) ? 'rgb' : 'elevation';
}

/** The attribute names a dataset offers to a style: its dimensions and its layers' attributes as <layer>.<attr>. */
function attributeNames(e: VersionEntry): string[] {
  return [...e.meta.dimensions.map((d) => d.name), ...e.layers().flatMap((l) => l.attributes.map((a) => `${l.name}.${a.name}`))];
}

function checkAttribute(entries: readonly VersionEntry[], param: 'attr' | 'cls', name: string): void {
  if (entries.some((e) => attributeNames(e).includes(name))) return;
  const all = [...new Set(entries.flatMap(attributeNames))].filter((n) => !['x', 'y', 'z', 'X', 'Y', 'Z'].includes(n));
  throw bad(param, `no dataset drawn has the attribute "${name.slice(0, 100)}" (attributes: ${all.slice(0, 40).join(', ')})`);
}

export class PanoramaService {
  private disk: PanoramaDiskCache | undefined;
  private sharedTier: PanoramaSharedCache | null | undefined;
  /** Renders whose id buffer went to the shared tier (or is on its way). */
  private readonly idsShared = new WeakSet<Rendered>();
  /** Recent renders (all three buffers), by key: a second layer or a pick of the same view needs no render. */
  private readonly recent: ByteLru<{ length: number; r: Rendered }>;
  private readonly flights = new Map<string, { waiters: number; ac: AbortController; done: Promise<Rendered> }>();

  constructor(private readonly t: TileContext, memoryBytes = 256 * 2 ** 20) {
    this.recent = new ByteLru(memoryBytes, memoryBytes);
  }

  get cache(): PanoramaDiskCache {
    return (this.disk ??= new PanoramaDiskCache(path.join(this.t.store.root, 'cache', 'panoramas'), this.t.panoramaOptions.diskBytes));
  }

  /** The shared tier: null on the embedded store (nothing changes there). */
  get shared(): PanoramaSharedCache | null {
    if (this.sharedTier === undefined) {
      const storage = this.t.store.storage;
      const o = this.t.panoramaOptions;
      // Past the store's in-memory cache of immutable payloads: panorama files are read once per replica (then
      // from its disk) and would only push hot nodes out of it.
      const blobs = storage && 'inner' in storage ? (storage as CachedBlobStore).inner : storage;
      this.sharedTier = blobs ? new PanoramaSharedCache(blobs, { maxBytes: o.sharedBytes ?? o.diskBytes, sweepEveryMs: o.sharedSweepMs }) : null;
    }
    return this.sharedTier;
  }

  /**
   * A render's layer file into the disk cache, and (write behind) into the shared tier; there also, once per
   * render, its id buffer: a client's picks after its image may go to any replica, and one that finds no id
   * buffer renders the view again (the gzip runs in the upload's turn, on the worker thread: no answer waits).
   */
  private async keep(r: Resolved, out: Rendered, ext: string, bytes: Uint8Array): Promise<void> {
    const side = this.sidecarOf(r, out);
    await this.cache.put(r.key, ext, bytes, side);
    const shared = this.shared;
    if (!shared) return;
    const idsQueued = this.idsShared.has(out);
    this.idsShared.add(out);
    if (ext === 'id.gz' && idsQueued) return;
    shared.write(r.key, ext, bytes, side);
    if (ext !== 'id.gz' && !idsQueued) shared.write(r.key, 'id.gz', { size: out.id.byteLength, make: () => encodeGBufferAsync(out.id) }, side);
  }

  /** Rights (404 as every tile route), then the checks that need the datasets, then the key. */
  async resolve(req: IncomingMessage, q: PanoramaParams): Promise<Resolved> {
    const t = this.t;
    const entries: Awaited<ReturnType<TileContext['dataset']>>[] = [];
    for (const id of q.datasets) entries.push(await t.dataset(id, req));
    const style = q.style ?? defaultStyle(entries);
    if (style === 'attribute') checkAttribute(entries, 'attr', q.attr);
    if (style === 'classification' && q.cls !== 'classification') checkAttribute(entries, 'cls', q.cls);
    const boxes = entries.map((e) => grownBox(e.meta.min, e.meta.max));
    if (!boxes.some((b) => insideBox(q.position, b))) {
      const fmt = (v: number[]) => v.map((x) => Math.round(x * 100) / 100).join(',');
      throw bad('position', `${q.position.join(',')} is outside every dataset drawn (each box grown by max(10 m, 10 % of its largest side): ${boxes.slice(0, 4).map((b, i) => `${entries[i].meta.id} ${fmt(b.min)} to ${fmt(b.max)}`).join('; ')})`);
    }
    // A pick's pixel (u, v) is not part of the view: the pick reads the id buffer of the image's own key (left in
    // the key, every pick at another pixel rendered the view again under a key of its own).
    const { u: _u, v: _v, ...viewQuery } = q as PanoramaParams & { u?: number; v?: number };
    const p = { ...viewQuery, style };
    const drawn = entries.map((e) => ({ id: e.meta.id, version: e.version, layers: e.layers().map((l) => `${l.name}@${l.version}`) }));
    // The key: every parameter that changes the picture or its encoding, and the versions of what is drawn.
    // The layer and format are not in it: they are the content URL's extension, so one render serves all.
    const { layer: _l, format: _f, datasets: _d, quality, ...view } = p;
    const hash = (v: unknown) => createHash('sha256').update(canonicalJson(v)).digest('hex').slice(0, 32);
    const renderKey = hash({ rev: RENDER_REVISION, datasets: drawn, view });
    const key = hash({ rev: RENDER_REVISION, datasets: drawn, view, quality });
    const anyPrivate = entries.some((e) => t.scoped(e.meta.id, IMMUTABLE, req) !== IMMUTABLE);
    return {
      p, entries, key, renderKey,
      datasets: entries.map((e) => ({ meta: e.meta, layers: e.layers() })),
      immutable: anyPrivate ? IMMUTABLE.replace(/^public/, 'private') : IMMUTABLE,
      revalidate: anyPrivate ? 'private, no-cache' : 'no-cache',
    };
  }

  /** A content URL's sidecar, its datasets' rights checked again (and their versions still current). */
  async recorded(req: IncomingMessage, key: string): Promise<{ side: PanoramaSidecar; r: Resolved }> {
    // The shared tier waits a moment for a key it lacks: the replica that rendered it may be uploading it.
    const side = (await this.cache.sidecar(key)) ?? (await this.shared?.sidecar(key, { wait: true })) ?? null;
    if (!side) throw new HttpError(404, 'not_found', `no panorama ${key} on this server${this.shared ? ' or in the shared cache' : ''} (not rendered, or dropped from its cache); ask GET /api/panoramas again`);
    for (const d of side.datasets) {
      const e = await this.t.dataset(d.id, req);
      const layers = e.layers().map((l) => `${l.name}@${l.version}`);
      if (e.version !== d.version || layers.join() !== d.layers.join()) {
        throw new HttpError(404, 'stale_version', `panorama ${key} shows an older version of dataset "${d.id}"; ask GET /api/panoramas again`, { current: e.version });
      }
    }
    return { side, r: await this.resolve(req, side.params as unknown as PanoramaParams) };
  }

  view(p: PanoramaParams): PanoramaView {
    return { projection: p.projection, width: p.width, height: p.height, position: p.position, heading: p.heading, ipd: p.ipd };
  }

  private request(r: Resolved): RenderRequest {
    const p = r.p;
    const style: PanoramaStyle = {
      style: p.style, ramp: p.ramp, hidden: p.hide, clip: p.clip,
      ...(p.style === 'attribute' ? { attribute: p.attr } : {}),
      ...(p.style === 'classification' ? { classAttr: p.cls } : {}),
      ...(p.vrange ? { valueRange: p.vrange } : {}), ...(p.irange ? { intensityRange: p.irange } : {}), ...(p.zrange ? { elevRange: p.zrange } : {}),
    };
    return {
      ...this.view(p), datasets: r.datasets, style, shape: p.shape, size: p.size, edl: p.edl, background: p.background,
      budget: p.budget ?? DEFAULT_BUDGET,
    };
  }

  /** The render of a key: from memory, from the flight already under way, or a new one in a render slot. */
  async rendered(r: Resolved, signal: AbortSignal): Promise<Rendered> {
    const hit = this.recent.get(r.renderKey);
    if (hit) return hit.r;
    // Cluster mode: the render workers read the versions' files on this host. Here, not in resolve: a bad request
    // downloads nothing, nor does a key answered from a cache tier (a replica serving another one's render need
    // not download the dataset); nothing to wait for on the embedded store.
    for (const e of r.entries) await this.t.local(e);
    let f = this.flights.get(r.renderKey);
    if (!f) {
      const ac = new AbortController();
      const done = (async () => {
        const release = await this.t.renderSlots.take(ac.signal);
        if (!release) {
          const b = this.t.renderSlots.busy;
          throw new HttpError(503, 'busy', `${b.running} panorama render${b.running === 1 ? ' is' : 's are'} running and ${b.waiting} waiting on this server; try again in a few seconds`);
        }
        try {
          return await this.t.panoramas.render(this.request(r), ac.signal);
        } catch (e) {
          if (e instanceof PanoramaInputError) throw bad(e.param, e.message);
          throw e;
        } finally {
          release();
        }
      })();
      f = { waiters: 0, ac, done };
      this.flights.set(r.renderKey, f);
      const key = r.renderKey;
      const flight = f;
      done.then((out) => this.recent.set(key, { length: out.color.length + out.depth.byteLength + out.id.byteLength, r: out }), () => {})
        .finally(() => { if (this.flights.get(key) === flight) this.flights.delete(key); });
    }
    const flight = f;
    flight.waiters++;
    try {
      return await untilAborted(flight.done, signal);
    } finally {
      if (--flight.waiters === 0) {
        // The last client waiting gave up (or has its answer): a later request starts afresh rather than
        // join a flight being dropped; the render (or its place in the queue) is aborted.
        if (this.flights.get(r.renderKey) === flight) this.flights.delete(r.renderKey);
        flight.ac.abort(new Error('every client waiting for this panorama left'));
      }
    }
  }

  /** The layer file of a key on disk (from the shared tier when only it has it), rendered and encoded first when it is not there. */
  async ensure(r: Resolved, ext: string, signal: AbortSignal): Promise<{ stats: unknown; cached: boolean }> {
    const onDisk = async () => ({ stats: (await this.cache.sidecar(r.key))?.stats ?? null, cached: true });
    if (this.cache.path(r.key, ext)) return onDisk();
    // A render still in memory is encoded here rather than fetched (the shared copy may still be on its way).
    if (this.shared && !this.recent.get(r.renderKey) && (await this.shared.fetchInto(this.cache, r.key, ext))) return onDisk();
    const out = await this.rendered(r, signal);
    await this.keep(r, out, ext, await encodeLayer(out, ext, r.p));
    return { stats: out.stats, cached: false };
  }

  sidecarOf(r: Resolved, out: Rendered): PanoramaSidecar {
    return {
      key: r.key, width: r.p.width, height: r.p.height,
      datasets: r.entries.map((e) => ({ id: e.meta.id, version: e.version, layers: e.layers().map((l) => `${l.name}@${l.version}`) })),
      params: r.p as unknown as Record<string, unknown>, batches: out.batches, stats: out.stats,
    };
  }

  /** The id buffer and batches of a key: memory, then the disk cache (then the shared tier), else a render (whose id buffer is then cached). */
  async ids(r: Resolved, signal: AbortSignal): Promise<{ id: Uint32Array; batches: Rendered['batches'] }> {
    const hit = this.recent.get(r.renderKey);
    if (hit) return hit.r;
    let gz = await this.cache.read(r.key, 'id.gz');
    if (!gz && (await this.shared?.fetchInto(this.cache, r.key, 'id.gz'))) gz = await this.cache.read(r.key, 'id.gz');
    const side = gz && (await this.cache.sidecar(r.key));
    if (gz && side) return { id: (await decodeGBufferAsync(gz, 'id', r.p.width * r.p.height)) as Uint32Array, batches: side.batches };
    const out = await this.rendered(r, signal);
    await this.keep(r, out, 'id.gz', await encodeGBufferAsync(out.id));
    return out;
  }
}

/** One layer of a render as the bytes of its file. */
async function encodeLayer(out: Rendered, ext: string, p: PanoramaParams): Promise<Uint8Array> {
  const what = PANORAMA_EXTS[ext];
  if (!what) throw new Error(`no panorama layer .${ext}`);
  if (what.layer === 'depth') return encodeGBufferAsync(out.depth);
  if (what.layer === 'id') return encodeGBufferAsync(out.id);
  return encodeColor(out.color, p.width, p.height, what.format!, p.quality);
}

/** Rejects when `signal` aborts first (the promise itself goes on for the other clients). */
function untilAborted<T>(p: Promise<T>, signal: AbortSignal): Promise<T> {
  if (signal.aborted) return Promise.reject(signal.reason);
  return new Promise<T>((resolve, reject) => {
    const gone = () => reject(signal.reason);
    signal.addEventListener('abort', gone, { once: true });
    p.then((v) => { signal.removeEventListener('abort', gone); resolve(v); }, (e) => { signal.removeEventListener('abort', gone); reject(e); });
  });
}

/** An AbortSignal that fires when the client hangs up before the answer is written. */
export function clientGone(res: ServerResponse): { signal: AbortSignal; done(): void } {
  const ac = new AbortController();
  const onClose = () => { if (!res.writableFinished) ac.abort(new Error('the client closed the connection')); };
  res.on('close', onClose);
  return { signal: ac.signal, done: () => res.off('close', onClose) };
}
