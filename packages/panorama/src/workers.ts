/**
 * The raster threads: `size` workers (worker.ts), each with its own PointRasterizer, each rendering one band
 * of rows of the frame from every batch. With two workers an ODS panorama splits into its eyes (rows
 * [0, H/2) and [H/2, H)): each thread projects every point once, into its own eye; equirect and cube split
 * into row halves (for cube: the face rows). The batches go as views of SharedArrayBuffers, so the message
 * holds references, not points; each thread writes its band into the image's shared buffers (assembling the
 * bands on the main thread cost 95 ms of CPU for an ODS 2360 × 3200, most of it faulting in fresh pages).
 */
import type { RasterFrame } from '@vantage/wasm-kernels';
import { WorkerPool } from '@vantage/workers';
import type { NodeLoader } from './cache.ts';
import type { LayerLoadResult, LayerLoadTask, NodeLoadResult, NodeLoadTask } from './decode.ts';

export interface RasterBatch {
  positions: Float32Array; colors: Uint32Array; origin: [number, number, number]; spacing: number; idBase: number;
  /** Spacing per point (levels.ts): codes shared, the table copied with the message (73 floats). */
  sizes?: { codes: Uint8Array; spacings: Float32Array };
}

export interface RasterTask {
  kind: 'raster';
  frame: RasterFrame;
  positions: Float32Array[];
  colors: Uint32Array[];
  /** xyz per batch (float64). */
  origins: Float64Array;
  spacings: Float64Array;
  idBases: Float64Array;
  sizes: (RasterBatch['sizes'] | null)[];
  /** The whole image's buffers (SharedArrayBuffers): the thread writes its band's rows in place. */
  out: { color: Uint8Array; depth: Float32Array; id: Uint32Array };
}

export interface RasterResult { y0: number; y1: number; seconds: { raster: number; edl: number } }

export interface Raster { color: Uint8Array; depth: Float32Array; id: Uint32Array; seconds: { raster: number; edl: number } }

/** Row bands of a height for `n` workers (ODS with 2: one eye each). */
export function bands(height: number, n: number): { y0: number; y1: number }[] {
  const k = Math.max(1, Math.min(n, height));
  return Array.from({ length: k }, (_, i) => ({ y0: Math.round((height * i) / k), y1: Math.round((height * (i + 1)) / k) }));
}

/** Points sampled per batch to balance the bands (every point up to this many, else evenly spaced). */
const BALANCE_SAMPLE = 256;

/**
 * Equirect bands of about equal work: halves of the image are not (measured: mono 4096 × 2048 at eye height
 * over the demo store, 4 M points: the upper half's thread drew for 0.65 s, the lower's for 0.22 s). A sample
 * of each batch's points gives its rows (projection.ts's equirect rule: y = (0.5 − el/180°)·H) and a weight
 * per point, a fixed cost plus its splat's pixels (the cost of one thread's draw: the projection of every
 * point, then the points in its band and their pixels); the cuts split the weight evenly.
 */
export function balancedBands(frame: Omit<RasterFrame, 'region'>, batches: readonly RasterBatch[], n: number): { y0: number; y1: number }[] {
  const { height: H, width: W, position: p } = frame.view;
  const k = Math.max(1, Math.min(n, H));
  if (k === 1 || frame.view.projection !== 'equirect') return bands(H, n);
  const rows = new Float64Array(H);
  const pixelAngle = Math.min((2 * Math.PI) / W, Math.PI / H), maxSplat = frame.maxSplat ?? 32;
  let total = 0;
  for (const b of batches) {
    const count = b.positions.length / 3, step = Math.max(1, Math.floor(count / BALANCE_SAMPLE)), scale = step;
    const K = (frame.size * b.spacing) / pixelAngle;
    for (let i = 0; i < count; i += step) {
      if (b.colors[i] >>> 24 === 0) continue;
      const x = b.positions[3 * i] + b.origin[0] - p[0], y = b.positions[3 * i + 1] + b.origin[1] - p[1], z = b.positions[3 * i + 2] + b.origin[2] - p[2];
      const h = Math.hypot(x, y), dep = Math.hypot(h, z);
      if (!(dep > 0)) continue;
      const row = Math.min(H - 1, Math.max(0, Math.floor((0.5 - Math.atan2(z, h) / Math.PI) * H)));
      const d = Math.min(maxSplat, Math.max(1, K / dep));
      const w = scale * (BALANCE_POINT_COST + d * d * (h > 0 ? Math.min(dep / h, W) : W));
      rows[row] += w;
      total += w;
    }
  }
  if (!(total > 0)) return bands(H, n);
  const out: { y0: number; y1: number }[] = [];
  let acc = 0, y0 = 0;
  for (let y = 0; y < H && out.length < k - 1; y++) {
    acc += rows[y];
    // Each band keeps at least one row, and leaves one for each band after it.
    if (acc >= (total * (out.length + 1)) / k && y + 1 - y0 >= 1 && H - (y + 1) >= k - 1 - out.length) { out.push({ y0, y1: y + 1 }); y0 = y + 1; }
  }
  out.push({ y0, y1: H });
  return out.length === k ? out : bands(H, n);
}

/** A drawn point's fixed cost against one splat pixel (projection, depth key, the call), for balancedBands. */
const BALANCE_POINT_COST = 8;

export type Task = RasterTask | NodeLoadTask | LayerLoadTask;
export type TaskResult = RasterResult | NodeLoadResult | LayerLoadResult;

/** The threads rasterize, and (cold renders) read and decode nodes: NodeLoader for the node cache. */
export class RasterPool implements NodeLoader {
  private readonly pool: WorkerPool<Task, TaskResult>;

  constructor(readonly size: number) {
    // --no-liftoff: raster.wasm compiled by the optimising compiler up front. With V8's default (baseline code
    // first, optimised code once a function is hot) the first renders of a process ran on baseline code:
    // measured (ODS 2360 × 3200, demo store, warm, machine load 2.6): 0.69-0.76 s → 0.49-0.55 s wall. The flag
    // is V8's, process-wide: other wasm kernels in the process (all under 70 KB) compile a little slower too.
    this.pool = new WorkerPool<Task, TaskResult>({ source: new URL('./worker.ts', import.meta.url), size, name: 'panorama raster', unref: true, v8Flags: ['--no-liftoff'] });
  }

  /** Renders `frame` (its region ignored: the bands are the pool's) from `batches` into whole-image buffers. */
  async render(frame: Omit<RasterFrame, 'region'>, batches: readonly RasterBatch[]): Promise<Raster> {
    const n = batches.length;
    const origins = new Float64Array(n * 3), spacings = new Float64Array(n), idBases = new Float64Array(n);
    batches.forEach((b, i) => { origins.set(b.origin, i * 3); spacings[i] = b.spacing; idBases[i] = b.idBase; });
    const positions = batches.map((b) => b.positions), colors = batches.map((b) => b.colors), sizes = batches.map((b) => b.sizes ?? null);
    const { width: W, height: H } = frame.view;
    const out = {
      color: new Uint8Array(new SharedArrayBuffer(W * H * 3)), depth: new Float32Array(new SharedArrayBuffer(W * H * 4)), id: new Uint32Array(new SharedArrayBuffer(W * H * 4)),
    };
    const parts = await Promise.all(balancedBands(frame, batches, this.size).map((region) =>
      this.pool.run({ kind: 'raster', frame: { ...frame, region }, positions, colors, origins, spacings, idBases, sizes, out }) as Promise<RasterResult>));
    // The stages run side by side in the threads: the slowest one's time is the stage's.
    const seconds = { raster: Math.max(...parts.map((p) => p.seconds.raster)), edl: Math.max(...parts.map((p) => p.seconds.edl)) };
    return { ...out, seconds };
  }

  node(t: NodeLoadTask): Promise<NodeLoadResult> { return this.pool.run(t) as Promise<NodeLoadResult>; }
  layer(t: LayerLoadTask): Promise<LayerLoadResult> { return this.pool.run(t) as Promise<LayerLoadResult>; }

  close(): Promise<void> { return this.pool.close(); }
}
