/**
 * @vantage/panorama: panoramas rendered on the server from the LOD index. A render selects nodes over every
 * drawn dataset by angular error (select.ts), loads and decodes them into a shared in-memory cache
 * (cache.ts), colours them by the viewer's rules (colour.ts) and rasterizes them on worker threads with the
 * WASM point rasterizer (workers.ts), giving the colour image and its depth and id g-buffers.
 */
import type { Store } from '@vantage/store';
import { NodeCache, type DatasetHandle, type NodeData } from './cache.ts';
import { colourNode, resolveStyles } from './colour.ts';
import { DatasetHandles } from './datasets.ts';
import { boxToFrame, framePlacements, placePositions, type FrameAffine } from './frame.ts';
import { pixelAngle } from './projection.ts';
import { spacingTable } from './levels.ts';
import { selectNodes } from './select.ts';
import { PanoramaInputError, type PanoramaDataset, type RenderRequest, type Rendered, type Stage } from './types.ts';
import { RasterPool, type RasterBatch } from './workers.ts';
import { findViewpoints, type Viewpoint, type ViewpointOptions } from './viewpoints.ts';

export * from './types.ts';
export { selectNodes, REFINE_FACTOR, MIN_DISTANCE } from './select.ts';
export { framePlacements, type FrameAffine } from './frame.ts';
export type { Viewpoint, ViewpointOptions } from './viewpoints.ts';

/**
 * Default point budget: 4 M points. Measured on the 20 M-point demo scene (H6's bench store) at eye height over
 * its centre, ODS 2360 × 3200 (pixel angle 1.96 mrad): the angular criterion with points at most one pixel apart
 * (REFINE_FACTOR 1) wants 11.7 M points, at most two pixels apart 4.29 M (a splat sized from the spacing then
 * covers the gaps); mono equirect 4096 × 2048 wants 15.7 M / 6.1 M. 4 M is 93 % of the two-pixel figure for
 * the ODS pair: the selection spends the budget largest angular error first, so what it cuts is the far field's
 * finest level, drawn instead at its parent's spacing (levels.ts sizes the splats: no holes). One ODS eye's
 * raster (size 1, round, EDL, splats from levels.ts; CPU seconds, single thread, cached nodes, min of 3,
 * test/measure-draw.ts): draw 0.28 s at 3 M, 0.33 s at 4 M, 0.38 s at 6 M (+ 0.07 s EDL and output); the whole
 * warm ODS render with two raster threads is 0.40-0.52 s wall at 4 M on this machine while others load it to
 * 2-4. A larger budget is a request parameter (`budget`, at most 30 M).
 */
export const DEFAULT_BUDGET = 4_000_000;
/** Decoded nodes kept in memory. */
export const DEFAULT_CACHE_BYTES = 2 ** 30;
/** Node loads at once: enough to keep libuv's 4 threads reading and decompressing, few enough to bound memory. */
const LOAD_CONCURRENCY = 8;

export function idLookup(batches: Rendered['batches'], id: number): { dataset: string; node: string; index: number } | null {
  if (!(id > 0) || !Number.isInteger(id)) return null;
  let lo = 0, hi = batches.length - 1;
  while (lo <= hi) {
    const m = (lo + hi) >> 1, b = batches[m];
    if (id <= b.idBase) hi = m - 1;
    else if (id > b.idBase + b.count) lo = m + 1;
    else return { dataset: b.dataset, node: b.node, index: id - b.idBase - 1 };
  }
  return null;
}

const abortError = (signal: AbortSignal): Error => (signal.reason instanceof Error ? signal.reason : Object.assign(new Error('render aborted'), { name: 'AbortError' }));

/** Runs `fn` over `items` with at most `limit` at once, stopping at the first failure or abort. */
async function eachLimited<T>(items: readonly T[], limit: number, fn: (x: T) => Promise<void>, signal?: AbortSignal): Promise<void> {
  let next = 0;
  const run = async (): Promise<void> => {
    while (next < items.length) {
      if (signal?.aborted) throw abortError(signal);
      await fn(items[next++]);
    }
  };
  await Promise.all(Array.from({ length: Math.min(limit, items.length) }, run));
}

export class PanoramaRenderer {
  readonly cache: NodeCache;
  private readonly handles: DatasetHandles;
  private readonly pool: RasterPool;
  private closed = false;

  constructor(private readonly store: Store, opts: { cacheBytes?: number; workers?: number } = {}) {
    this.pool = new RasterPool(Math.max(1, Math.floor(opts.workers ?? 2)));
    this.cache = new NodeCache(opts.cacheBytes ?? DEFAULT_CACHE_BYTES, this.pool);
    this.handles = new DatasetHandles(store);
  }

  async render(req: RenderRequest, signal?: AbortSignal): Promise<Rendered> {
    if (this.closed) throw new Error('the panorama renderer is closed');
    const seconds: Record<Stage, number> = { select: 0, load: 0, colour: 0, raster: 0, edl: 0, total: 0 };
    const t0 = performance.now();
    let t = t0;
    const lap = (s: Stage): void => { const now = performance.now(); seconds[s] += (now - t) / 1000; t = now; if (signal?.aborted) throw abortError(signal); };
    const placements = framePlacements(req.datasets);
    const view = { projection: req.projection, width: req.width, height: req.height, position: req.position, heading: req.heading, ipd: req.ipd };
    const handles = await Promise.all(req.datasets.map((d) => this.handles.get(d)));
    const z: [number, number] = [Math.min(...handles.map((h) => h.meta.min[2])), Math.max(...handles.map((h) => h.meta.max[2]))];
    const styles = resolveStyles(req.style, handles, (h, name) => layerAttribute(req.datasets[handles.indexOf(h)], name), z);
    const trees = handles.map((h, i) => {
      const a = placements[i];
      return { nodes: h.nodes, boxToFrame: a ? (min: readonly number[], max: readonly number[]) => boxToFrame(a, min, max) : undefined };
    });
    const sel = selectNodes(trees, { position: req.position, pixelAngle: pixelAngle(view), budget: req.budget });
    lap('select');

    const keys = sel.nodes.map((s) => `${handles[s.tree].meta.dir}/${s.node.key}`);
    this.cache.pin(keys);
    try {
      const data: NodeData[] = new Array(sel.nodes.length);
      const colours: Uint32Array[] = new Array(sel.nodes.length);
      let loadedNodes = 0;
      const order = sel.nodes.map((_, i) => i);
      // Each node is coloured as soon as it is in: on a cold render the main thread colours while the worker
      // threads read and decode the others (measured: the colour stage was 0.10-0.17 s after every load).
      const colour = (i: number): void => {
        const d = data[i], st = styles[sel.nodes[i].tree];
        colours[i] = this.cache.colours(d, st.key, () => colourNode(st, d, sharedWords(d.count)));
      };
      await eachLimited(order, LOAD_CONCURRENCY, async (i) => {
        const s = sel.nodes[i];
        const r = await this.cache.node(handles[s.tree], s.node, styles[s.tree].columns);
        data[i] = r.data;
        if (r.loaded) { loadedNodes++; colour(i); }
      }, signal);
      lap('load');

      const batches: Rendered['batches'] = [];
      const raster: RasterBatch[] = [];
      let idBase = 0;
      // Splats sized from the finest level drawn where each point is (levels.ts).
      const drawn = handles.map(() => new Map<string, NodeData>());
      sel.nodes.forEach((s, i) => drawn[s.tree].set(s.node.key, data[i]));
      sel.nodes.forEach((s, i) => {
        const d = data[i];
        if (!colours[i]) colour(i);
        const colors = colours[i];
        const a = placements[s.tree];
        const at = a ? this.cache.placedPositions(d, a.key, () => placePositions(a, d.centre, d.positions)) : d;
        batches.push({ dataset: handles[s.tree].meta.id, node: s.node.key, idBase, count: d.count });
        const dn = drawn[s.tree];
        const table = d.codes ? spacingTable(handles[s.tree].nodes, s.node, dn, (k) => dn.get(k)?.codeCounts) : undefined;
        raster.push({ positions: at.positions, colors, origin: at.centre, spacing: s.node.spacing, idBase, sizes: table && { codes: d.codes!, spacings: table } });
        idBase += d.count;
      });
      lap('colour');

      const out = await this.pool.render({ view, background: req.background, shape: req.shape, size: req.size, edl: req.edl }, raster);
      // The threads' own times (the slower thread's); what the messages and buffers cost besides is in total.
      seconds.raster = out.seconds.raster;
      seconds.edl = out.seconds.edl;
      if (signal?.aborted) throw abortError(signal);
      seconds.total = (performance.now() - t0) / 1000;
      return { view, color: out.color, depth: out.depth, id: out.id, batches, stats: { points: idBase, nodes: batches.length, loadedNodes, seconds } };
    } finally {
      this.cache.unpin(keys);
    }
  }

  /**
   * The point an id names: its real position in its dataset's own CRS (for a dataset drawn in another CRS's
   * frame, `frame.ts` framePlacements(...)[i].exact maps it) and every attribute (layer ones as '<layer>.<attr>';
   * no-data → null).
   */
  async point(ds: PanoramaDataset, node: string, index: number): Promise<{ position: [number, number, number]; attributes: Record<string, number | null> }> {
    const h = await this.handles.get(ds);
    const rec = h.nodes.get(node);
    if (!rec) throw new PanoramaInputError('node', `dataset "${ds.meta.id}" has no node "${node}"`);
    if (!(Number.isInteger(index) && index >= 0 && index < rec.numPoints)) throw new PanoramaInputError('index', `node "${node}" of dataset "${ds.meta.id}" has ${rec.numPoints} points, not a point ${index}`);
    const p = await h.source.points(rec);
    const m = h.meta;
    const position: [number, number, number] = [p.X[index] * m.scale[0] + m.offset[0], p.Y[index] * m.scale[1] + m.offset[1], p.Z[index] * m.scale[2] + m.offset[2]];
    const attributes: Record<string, number | null> = {};
    for (const [name, col] of Object.entries(p.attributes)) attributes[name] = Number((col as ArrayLike<number | bigint>)[index]);
    for (const l of ds.layers) {
      const cols = await h.source.layerColumns(l.name, rec);
      for (const a of l.attributes) {
        const v = Number(cols[a.name]?.[index]);
        const none = Number.isNaN(v) || (a.noData !== 'NaN' && v === a.noData);
        attributes[`${l.name}.${a.name}`] = none ? null : v;
      }
    }
    return { position, attributes };
  }

  /** Viewpoints in the frame of the first dataset (the others placed in it, as render does). */
  viewpoints(datasets: PanoramaDataset[], opts: ViewpointOptions = {}): Promise<Viewpoint[]> {
    const placements = framePlacements(datasets);
    return findViewpoints(datasets, placements, opts, (d) => this.handles.get(d), (h: DatasetHandle, rec) => this.cache.node(h, rec).then((r) => r.data));
  }

  async close(): Promise<void> {
    if (this.closed) return;
    this.closed = true;
    await this.pool.close();
    await this.handles.close();
    this.cache.clear();
  }
}

const sharedWords = (n: number): Uint32Array => new Uint32Array(new SharedArrayBuffer(n * 4));

function layerAttribute(d: PanoramaDataset, name: string): { min: number | null; max: number | null; noData: number | 'NaN' } | undefined {
  const dot = name.indexOf('.');
  if (dot < 0) return undefined;
  const l = d.layers.find((x) => x.name === name.slice(0, dot));
  return l?.attributes.find((a) => a.name === name.slice(dot + 1));
}
