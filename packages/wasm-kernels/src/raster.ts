/**
 * The panorama point rasterizer (wasm/src/raster.cpp → wasm/build/raster.wasm): points splatted with a
 * depth test into an equirect, cube or ODS panorama, analytically per point, then Eye-Dome Lighting.
 * The projection rules are packages/panorama/src/projection.ts's (that package depends on this one, so
 * the view type is restated here structurally: a PanoramaView is a RasterView).
 *
 * One instance renders one frame at a time (begin → draw… → finish); give each worker its own.
 */
import { compileKernel, instantiateKernel, type BaseExports, type LoadKernelOptions } from './loader.ts';
import type { WasmHeap } from './heap.ts';

export interface RasterView {
  projection: 'equirect' | 'cube' | 'ods';
  width: number;
  height: number;
  position: [number, number, number];
  /** Degrees clockwise from +y (grid north). */
  heading: number;
  /** Metres, ods only (default 0.064). */
  ipd: number;
}

export interface RasterFrame {
  view: RasterView;
  /** Rows this call renders (default all); the kernel renders the margin EDL needs beyond it itself. */
  region?: { y0: number; y1: number };
  background: [number, number, number];
  shape: 'round' | 'square';
  /** Splat diameter = size · spacing / (depth · pixelAngle) pixels, at least 1, at most maxSplat. */
  size: number;
  /** Default 32 px, at most MAX_SPLAT (256). */
  maxSplat?: number;
  /** The thick client's EDL (apps/web/src/edl.ts); never across an eye or a cube face edge; wraps horizontally in equirect/ods. */
  edl: { strength: number; radius: number } | null;
}

export interface RasterBatch {
  /** xyz float32 relative to `origin` (non-finite points are not drawn). */
  positions: Float32Array;
  /** RGBA8 per point (little-endian: r | g << 8 | b << 16 | a << 24); alpha 0 = not drawn. */
  colors: Uint32Array;
  /** Real coordinates (float64). */
  origin: [number, number, number];
  /** The node's point spacing (metres). */
  spacing: number;
  /** Point i gets id idBase + i + 1 (ids are unique within a frame: a pixel's colour is looked up by its id). */
  idBase: number;
  /**
   * Spacing per point instead of `spacing`: point i's splat is sized from spacings[codes[i]] (a code past
   * the table: `spacing`). The engine gives a node's points the spacing of the finest level drawn where
   * they are (packages/panorama/src/levels.ts).
   */
  sizes?: { codes: Uint8Array; spacings: Float32Array };
}

export interface RasterResult {
  y0: number;
  y1: number;
  /** RGB8, W × rows × 3. */
  color: Uint8Array;
  /** Metres from the eye, 0 = no point. */
  depth: Float32Array;
  /** 0 = no point. */
  id: Uint32Array;
}

/** Raw exports of raster.wasm (see wasm/src/raster.cpp). */
export interface RasterExports extends BaseExports {
  raster_begin(
    projection: number, W: number, H: number, px: number, py: number, pz: number, heading: number, ipd: number,
    y0: number, y1: number, bgRgb: number, shape: number, size: number, maxSplat: number, edl: number, strength: number, radius: number,
  ): number;
  raster_scratch(n: number): number;
  raster_draw(pos: number, colors: number, n: number, ox: number, oy: number, oz: number, spacing: number, idBase: number, codes: number, table: number, tableLen: number): number;
  raster_project(pos: number, n: number, ox: number, oy: number, oz: number, spacing: number, out: number): number;
  raster_finish(): number;
  raster_out(which: number): number;
}

const PROJECTIONS = { equirect: 0, cube: 1, ods: 2 } as const;
const MAX_SIDE = 65536;
/** Largest splat diameter (px) a frame may ask for: bounds the work per point (raster.cpp MAX_SPLAT). */
export const MAX_SPLAT = 256;

function fail(field: string, problem: string): never {
  throw new RangeError(`raster: ${field} ${problem}`);
}

function finite(v: unknown, field: string): number {
  if (typeof v !== 'number' || !Number.isFinite(v)) fail(field, `must be a finite number, got ${String(v)}`);
  return v;
}

function checkFrame(frame: RasterFrame): { y0: number; y1: number } {
  const v = frame.view;
  if (!v || !(v.projection in PROJECTIONS)) fail('view.projection', `must be equirect, cube or ods, got ${String(v?.projection)}`);
  for (const f of ['width', 'height'] as const)
    if (!Number.isInteger(v[f]) || v[f] < 1 || v[f] > MAX_SIDE) fail(`view.${f}`, `must be an integer in [1, ${MAX_SIDE}], got ${v[f]}`);
  if (v.projection === 'ods' && v.height % 2 !== 0) fail('view.height', `of an ods panorama must be even (two eyes), got ${v.height}`);
  if (v.projection === 'cube' && (v.width % 3 !== 0 || (v.width / 3) * 2 !== v.height))
    fail('view', `of a cube panorama needs width/3 = height/2, got ${v.width}×${v.height}`);
  if (!Array.isArray(v.position) || v.position.length !== 3) fail('view.position', 'must be [x, y, z]');
  v.position.forEach((c, i) => finite(c, `view.position[${i}]`));
  finite(v.heading, 'view.heading');
  if (v.projection === 'ods' && !(finite(v.ipd ?? 0.064, 'view.ipd') >= 0)) fail('view.ipd', `must be >= 0, got ${v.ipd}`);
  const y0 = frame.region?.y0 ?? 0, y1 = frame.region?.y1 ?? v.height;
  if (!Number.isInteger(y0) || !Number.isInteger(y1) || y0 < 0 || y1 > v.height || y0 >= y1)
    fail('region', `must be integer rows 0 <= y0 < y1 <= ${v.height}, got ${y0}..${y1}`);
  if (!Array.isArray(frame.background) || frame.background.length !== 3 || frame.background.some((c) => !Number.isInteger(c) || c < 0 || c > 255))
    fail('background', 'must be [r, g, b] integers in 0..255');
  if (frame.shape !== 'round' && frame.shape !== 'square') fail('shape', `must be round or square, got ${String(frame.shape)}`);
  if (!(finite(frame.size, 'size') > 0)) fail('size', `must be > 0, got ${frame.size}`);
  if (frame.maxSplat !== undefined && !(finite(frame.maxSplat, 'maxSplat') >= 1 && frame.maxSplat <= MAX_SPLAT))
    fail('maxSplat', `must be in [1, ${MAX_SPLAT}] px, got ${frame.maxSplat}`);
  if (frame.edl) {
    if (!(finite(frame.edl.strength, 'edl.strength') >= 0)) fail('edl.strength', `must be >= 0, got ${frame.edl.strength}`);
    const r = finite(frame.edl.radius, 'edl.radius');
    if (!(r >= 0 && r <= 64)) fail('edl.radius', `must be in [0, 64] px, got ${r}`);
  }
  return { y0, y1 };
}

export class PointRasterizer {
  #region: { y0: number; y1: number } | null = null;
  #width = 0;
  #height = 0;

  private constructor(
    /** Raw wasm exports. */
    readonly raw: RasterExports,
    readonly heap: WasmHeap,
  ) {}

  static async create(opts: LoadKernelOptions = {}): Promise<PointRasterizer> {
    const module = await compileKernel('raster', opts);
    const { exports, heap } = await instantiateKernel<RasterExports>(module, opts);
    for (const f of ['raster_begin', 'raster_scratch', 'raster_draw', 'raster_project', 'raster_finish', 'raster_out'] as const)
      if (typeof exports[f] !== 'function') throw new Error(`raster.wasm does not export ${f}() - rebuild with npm run build:wasm`);
    return new PointRasterizer(exports, heap);
  }

  begin(frame: RasterFrame): void {
    const { y0, y1 } = checkFrame(frame);
    const v = frame.view;
    const [r, g, b] = frame.background;
    const rc = this.raw.raster_begin(
      PROJECTIONS[v.projection], v.width, v.height, v.position[0], v.position[1], v.position[2], v.heading, v.ipd ?? 0.064,
      y0, y1, (r << 16) | (g << 8) | b, frame.shape === 'round' ? 1 : 0, frame.size, frame.maxSplat ?? 32,
      frame.edl ? 1 : 0, frame.edl?.strength ?? 0, frame.edl?.radius ?? 0,
    );
    if (rc === 2) throw new RangeError(`raster: out of wasm memory for a ${v.width}×${y1 - y0} region`);
    if (rc !== 0) throw new RangeError(`raster: the kernel refused the frame (code ${rc})`);
    this.#region = { y0, y1 };
    this.#width = v.width;
    this.#height = v.height;
  }

  /** Copies the batch into the kernel's scratch area and splats it. */
  draw(batch: RasterBatch): void {
    if (!this.#region) throw new Error('raster: draw() before begin()');
    const n = this.#checkBatch(batch);
    if (n === 0) return;
    const ptr = this.#copyIn(batch.positions, n, batch.colors);
    let codes = 0, table = 0, tableLen = 0;
    if (batch.sizes) {
      const buf = this.heap.buffer;
      codes = ptr + 16 * n;
      table = (codes + n + 15) & ~15;
      tableLen = batch.sizes.spacings.length;
      new Uint8Array(buf, codes, n).set(batch.sizes.codes);
      new Float32Array(buf, table, tableLen).set(batch.sizes.spacings);
    }
    const rc = this.raw.raster_draw(ptr, ptr + 12 * n, n, batch.origin[0], batch.origin[1], batch.origin[2], batch.spacing, batch.idBase >>> 0, codes, table, tableLen);
    if (rc !== 0) throw new RangeError(`raster: the kernel refused the batch (code ${rc})`);
  }

  /**
   * EDL (when asked) and the region's buffers, copied out of the wasm heap. Ends the frame. With `into`
   * (whole-image views, W × H: e.g. the image's SharedArrayBuffers) the region's rows are written straight
   * from the heap at row y0 and the result's arrays are views of `into` (one copy instead of two: for an
   * ODS eye, 2360 × 1600, the `.slice()` copies into fresh memory and the copy into the image after them
   * cost 45-80 ms of the 0.12 s finish on this machine).
   */
  finish(into?: { color: Uint8Array; depth: Float32Array; id: Uint32Array }): RasterResult {
    const region = this.#region;
    if (!region) throw new Error('raster: finish() before begin()');
    const W = this.#width, n = W * (region.y1 - region.y0);
    if (into) {
      const whole = W * this.#height;
      if (!(into.color instanceof Uint8Array) || into.color.length !== whole * 3) fail('into.color', `must be a Uint8Array of ${whole * 3} bytes (RGB8 of the whole image)`);
      if (!(into.depth instanceof Float32Array) || into.depth.length !== whole) fail('into.depth', `must be a Float32Array of ${whole} values (the whole image)`);
      if (!(into.id instanceof Uint32Array) || into.id.length !== whole) fail('into.id', `must be a Uint32Array of ${whole} values (the whole image)`);
    }
    this.#region = null;
    const rc = this.raw.raster_finish();
    if (rc === 2) throw new RangeError('raster: out of wasm memory for the outputs');
    if (rc !== 0) throw new RangeError(`raster: finish failed (code ${rc})`);
    const buf = this.heap.buffer;
    const color = new Uint8Array(buf, this.raw.raster_out(0) >>> 0, n * 3);
    const depth = new Float32Array(buf, this.raw.raster_out(1) >>> 0, n);
    const id = new Uint32Array(buf, this.raw.raster_out(2) >>> 0, n);
    if (!into) return { y0: region.y0, y1: region.y1, color: color.slice(), depth: depth.slice(), id: id.slice() };
    const at = region.y0 * W;
    into.color.set(color, at * 3);
    into.depth.set(depth, at);
    into.id.set(id, at);
    return { y0: region.y0, y1: region.y1, color: into.color.subarray(at * 3, (at + n) * 3), depth: into.depth.subarray(at, at + n), id: into.id.subarray(at, at + n) };
  }

  /**
   * The kernel's own projection of points under the current frame (between begin and finish), for
   * tests against projectPoint: 8 floats per point: x, y, depth (mono or left eye), x, y, depth (right
   * eye, ods), splat half-width in x and y (px); NaN where not drawable.
   */
  project(positions: Float32Array, origin: [number, number, number], spacing: number): Float32Array {
    if (!this.#region) throw new Error('raster: project() before begin()');
    const n = this.#checkBatch({ positions, colors: new Uint32Array(positions.length / 3), origin, spacing, idBase: 0 });
    const ptr = this.#copyIn(positions, n, null);
    const out = this.heap.malloc(32 * n);
    try {
      this.raw.raster_project(ptr, n, origin[0], origin[1], origin[2], spacing, out);
      return new Float32Array(this.heap.buffer, out, 8 * n).slice();
    } finally {
      this.heap.free(out);
    }
  }

  #checkBatch(b: RasterBatch): number {
    if (!(b.positions instanceof Float32Array) || b.positions.length % 3 !== 0) fail('positions', 'must be a Float32Array of interleaved x, y, z');
    const n = b.positions.length / 3;
    if (!(b.colors instanceof Uint32Array) || b.colors.length !== n) fail('colors', `must be a Uint32Array of ${n} RGBA8 values (one per point)`);
    if (!Array.isArray(b.origin) || b.origin.length !== 3) fail('origin', 'must be [x, y, z]');
    b.origin.forEach((c, i) => finite(c, `origin[${i}]`));
    if (!(finite(b.spacing, 'spacing') >= 0)) fail('spacing', `must be >= 0, got ${b.spacing}`);
    if (!Number.isInteger(b.idBase) || b.idBase < 0 || b.idBase + n > 0xffffffff) fail('idBase', `must be an integer with idBase + count <= 2^32 - 1, got ${b.idBase}`);
    if (b.sizes) {
      if (!(b.sizes.codes instanceof Uint8Array) || b.sizes.codes.length !== n) fail('sizes.codes', `must be a Uint8Array of ${n} codes (one per point)`);
      const t = b.sizes.spacings;
      if (!(t instanceof Float32Array) || t.length < 1 || t.length > 256) fail('sizes.spacings', 'must be a Float32Array of 1 to 256 spacings');
      for (let i = 0; i < t.length; i++) if (!(t[i] >= 0 && t[i] < Infinity)) fail('sizes.spacings', `must be finite spacings >= 0, got ${t[i]} at ${i}`);
    }
    return n;
  }

  #copyIn(positions: Float32Array, n: number, colors: Uint32Array | null): number {
    const ptr = this.raw.raster_scratch(n) >>> 0;
    if (ptr === 0) throw new RangeError(`raster: out of wasm memory for a batch of ${n} points`);
    const buf = this.heap.buffer; // after raster_scratch: it may have grown the memory
    new Float32Array(buf, ptr, 3 * n).set(positions);
    if (colors) new Uint32Array(buf, ptr + 12 * n, n).set(colors);
    return ptr;
  }
}
