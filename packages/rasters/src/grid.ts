/**
 * The three products on one cell grid, north up (row 0 is the northern edge, as in a GeoTIFF), typed arrays
 * only. Points are added in any batches and order (`RasterAccumulator.add`); `finish` fills the gaps and
 * returns the grids. The gap filling is the ground filter's harmonic inpainting (@vantage/classify's
 * `inpaint`: one home for it), limited to a mask of cells near the data, so a void far from every point
 * stays no-data rather than being invented.
 *
 *  - DTM: the *mean* z of the ground points of each cell. The points are already classified as bare earth,
 *    so the minimum would only add a bias of the ground's noise spread (a few cm downwards on airborne data)
 *    where the mean averages it out; the ground filter's raster, which must find the earth among objects,
 *    is the one that needs the minimum. Cells without ground point (under a roof, beneath dense canopy) are
 *    inpainted within the closing of every point's cells by DTM_REACH cells; the DTM is kept at or below the
 *    DSM (the ground cannot lie above the highest return of a cell).
 *  - DSM: the highest point of each cell (noise left out), gaps of up to 2·SURFACE_REACH cells closed.
 *  - Ortho: the colour of that highest point, on the DSM's cells (alpha 0 where the DSM has no value).
 */
import { inpaint } from '@vantage/classify';

export type ProductName = 'dtm' | 'dsm' | 'ortho';
export const PRODUCTS: readonly ProductName[] = ['dtm', 'dsm', 'ortho'];

/** A north-up grid: column i covers x ∈ [x0 + i·cell, x0 + (i+1)·cell), row j covers y ∈ (y1 − (j+1)·cell, y1 − j·cell]. */
export interface RasterGrid { x0: number; y1: number; cell: number; nx: number; ny: number }

/** ASPRS noise classes (7 low point, 18 high noise): never part of a surface (a lookup table by class). */
const NOISE = new Uint8Array(256);
NOISE[7] = 1; NOISE[18] = 1;
/** ASPRS ground. */
export const GROUND_CLASS = 2;

/**
 * Closing radius (cells) of the DTM's mask: gaps up to 16 cells across between points of any class are
 * terrain to interpolate (a road between hedges, a courtyard), wider voids (a lake without returns) are not.
 */
export const DTM_REACH = 8;
/** Closing radius (cells) of the DSM and ortho: only gaps of a few cells (scan-line gaps, dark roofs) are filled. */
export const SURFACE_REACH = 2;
/**
 * Largest grid (cells): 27 B per cell while accumulating (ground sum and count, top, colour, occupancy), then a
 * Float64 grid per product being filled and its masks: ~1.3 GB at the limit, a 5.8 km square at 1 m cells.
 */
export const MAX_CELLS = 32 * 2 ** 20;

/** A batch of points: real = int · scale + offset; `classes` is the classification ground and noise come from. */
export interface PointBatch {
  count: number;
  X: Int32Array; Y: Int32Array; Z: Int32Array;
  scale: readonly [number, number, number];
  offset: readonly [number, number, number];
  classes: ArrayLike<number>;
  red?: ArrayLike<number>; green?: ArrayLike<number>; blue?: ArrayLike<number>;
}

/** The grid covering a box at `cell` (edges on multiples of the cell, so rebuilding with new points keeps them). */
export function gridFor(min: readonly number[], max: readonly number[], cell: number): RasterGrid {
  if (!(cell > 0) || !Number.isFinite(cell)) throw new RangeError(`resolution must be a positive number (got ${cell})`);
  const x0 = Math.floor(min[0] / cell) * cell, y1 = (Math.floor(max[1] / cell) + 1) * cell;
  const nx = Math.floor(max[0] / cell) - Math.floor(min[0] / cell) + 1, ny = Math.floor(max[1] / cell) - Math.floor(min[1] / cell) + 1;
  if (nx * ny > MAX_CELLS) {
    throw new RangeError(`a raster of ${cell} units per cell over ${(max[0] - min[0]).toFixed(1)} × ${(max[1] - min[1]).toFixed(1)} units is ${nx} × ${ny} cells, more than ${MAX_CELLS}: choose a larger resolution`);
  }
  return { x0, y1, cell, nx, ny };
}

export interface RasterStats { points: number; groundPoints: number; noisePoints: number }

export interface FinishedRasters {
  grid: RasterGrid;
  dtm?: Float32Array;
  dsm?: Float32Array;
  /** RGBA, row-major. */
  ortho?: Uint8Array;
  stats: RasterStats;
}

export class RasterAccumulator {
  private readonly n: number;
  private readonly gsum: Float64Array | null;
  private readonly gcnt: Uint32Array | null;
  /** Highest z per cell (−∞: none); kept for the DTM's clamp too. */
  private readonly top: Float64Array;
  private readonly occ: Uint8Array;
  private readonly rgb: Uint16Array | null;
  readonly stats: RasterStats = { points: 0, groundPoints: 0, noisePoints: 0 };

  constructor(readonly grid: RasterGrid, readonly products: ReadonlySet<ProductName>) {
    this.n = grid.nx * grid.ny;
    const dtm = products.has('dtm');
    this.gsum = dtm ? new Float64Array(this.n) : null;
    this.gcnt = dtm ? new Uint32Array(this.n) : null;
    this.top = new Float64Array(this.n).fill(-Infinity);
    this.occ = new Uint8Array(this.n);
    this.rgb = products.has('ortho') ? new Uint16Array(this.n * 3) : null;
  }

  add(b: PointBatch): void {
    const { nx, ny, x0, y1, cell } = this.grid;
    const [sx, sy, sz] = b.scale, [ox, oy, oz] = b.offset;
    const { gsum, gcnt, top, occ, rgb } = this;
    if (rgb && !(b.red && b.green && b.blue)) throw new Error('the points carry no RGB colours: an orthophoto needs red, green and blue');
    for (let p = 0; p < b.count; p++) {
      const c = b.classes[p];
      if (NOISE[c & 255]) { this.stats.noisePoints++; continue; }
      const x = b.X[p] * sx + ox, y = b.Y[p] * sy + oy, z = b.Z[p] * sz + oz;
      const i = Math.floor((x - x0) / cell), j = Math.floor((y1 - y) / cell);
      if (i < 0 || i >= nx || j < 0 || j >= ny) continue;
      const k = j * nx + i;
      this.stats.points++;
      occ[k] = 1;
      if (gsum && c === GROUND_CLASS) { gsum[k] += z; gcnt![k]++; this.stats.groundPoints++; }
      if (z > top[k] || (z === top[k] && rgb && packed(b, p) > rgb[3 * k] * 65536 + rgb[3 * k + 1] * 256 + rgb[3 * k + 2])) {
        // On equal heights the larger colour wins: the result does not depend on the order of the points.
        top[k] = z;
        if (rgb) { rgb[3 * k] = b.red![p]; rgb[3 * k + 1] = b.green![p]; rgb[3 * k + 2] = b.blue![p]; }
      }
    }
  }

  private surfaceMask: Uint8Array | null = null;
  private filledTop: Float64Array | null = null;

  /** The DSM's and ortho's mask: the point cells closed by SURFACE_REACH. */
  private mask(): Uint8Array {
    return (this.surfaceMask ??= closing(this.occ, this.grid.nx, this.grid.ny, SURFACE_REACH));
  }

  /** Highest point per cell, small gaps inpainted (computed once: the DSM, and the DTM's upper bound). */
  private top64(): Float64Array {
    if (this.filledTop) return this.filledTop;
    const t = new Float64Array(this.n);
    for (let k = 0; k < this.n; k++) t[k] = this.top[k] > -Infinity ? this.top[k] : NaN;
    return (this.filledTop = inpaint(t, this.grid.nx, this.grid.ny, 6, this.mask()));
  }

  /** DSM heights (NaN: no data). */
  dsm(): Float32Array {
    return Float32Array.from(this.top64());
  }

  /** DTM heights (NaN: no data); NoGroundError when no point was ground. */
  dtm(): Float32Array {
    if (!this.gsum) throw new Error('the accumulator was not asked for a DTM');
    if (this.stats.groundPoints === 0) throw new NoGroundError();
    const { nx, ny } = this.grid;
    const z = new Float64Array(this.n);
    for (let k = 0; k < this.n; k++) z[k] = this.gcnt![k] ? this.gsum[k] / this.gcnt![k] : NaN;
    inpaint(z, nx, ny, 6, closing(this.occ, nx, ny, DTM_REACH));
    const top = this.top64(), f = new Float32Array(this.n);
    for (let k = 0; k < this.n; k++) { const d = top[k]; f[k] = d < z[k] ? d : z[k]; }
    return f;
  }

  /** Orthophoto, RGBA (alpha 0: no data). */
  ortho(): Uint8Array {
    if (!this.rgb) throw new Error('the accumulator was not asked for an orthophoto');
    return this.orthoOf(this.mask());
  }

  /** Every product asked for. */
  finish(): FinishedRasters {
    const out: FinishedRasters = { grid: this.grid, stats: this.stats };
    if (this.products.has('dtm')) out.dtm = this.dtm();
    if (this.products.has('dsm')) out.dsm = this.dsm();
    if (this.products.has('ortho')) out.ortho = this.ortho();
    return out;
  }

  private orthoOf(mask: Uint8Array): Uint8Array {
    const rgb = this.rgb!, n = this.n;
    // 16-bit colours (the LAS norm) become 8-bit; files that store 0–255 keep their values.
    let maxc = 0;
    for (let k = 0; k < rgb.length; k++) if (rgb[k] > maxc) maxc = rgb[k];
    const div = maxc > 255 ? 257 : 1;
    const o = new Uint8Array(n * 4);
    const ch = new Float64Array(n);
    for (let c = 0; c < 3; c++) {
      for (let k = 0; k < n; k++) ch[k] = this.occ[k] ? rgb[3 * k + c] / div : NaN;
      inpaint(ch, this.grid.nx, this.grid.ny, 6, mask);
      for (let k = 0; k < n; k++) o[4 * k + c] = ch[k] === ch[k] ? Math.max(0, Math.min(255, Math.round(ch[k]))) : 0;
    }
    for (let k = 0; k < n; k++) if (mask[k] && (this.occ[k] || ch[k] === ch[k])) o[4 * k + 3] = 255;
    return o;
  }
}

const packed = (b: PointBatch, p: number): number => b.red![p] * 65536 + b.green![p] * 256 + b.blue![p];

/** Raised by `finish` when the DTM has no ground point to stand on. */
export class NoGroundError extends Error {
  constructor() { super('no ground points'); }
}

/** Binary dilation (grow) or erosion by a (2r+1)² square, separable; cells outside the grid count as unset. */
function squareFilter(src: Uint8Array, nx: number, ny: number, r: number, grow: boolean): Uint8Array {
  const tmp = new Uint8Array(src.length), out = new Uint8Array(src.length);
  const line = (get: (q: number) => number, set: (q: number, v: number) => void, len: number): void => {
    // Sliding count of set cells in [q − r, q + r].
    let count = 0;
    const at = (q: number): number => (q < 0 || q >= len ? 0 : get(q));
    for (let q = -r; q <= r; q++) count += at(q);
    for (let q = 0; q < len; q++) {
      set(q, grow ? (count > 0 ? 1 : 0) : (count === 2 * r + 1 ? 1 : 0));
      count += at(q + r + 1) - at(q - r);
    }
  };
  for (let j = 0; j < ny; j++) line((q) => src[j * nx + q], (q, v) => { tmp[j * nx + q] = v; }, nx);
  for (let i = 0; i < nx; i++) line((q) => tmp[q * nx + i], (q, v) => { out[q * nx + i] = v; }, ny);
  return out;
}

/**
 * Morphological closing (dilate, then erode) by a square of radius r: gaps up to 2r cells are filled, the
 * outline does not grow. Computed on the grid padded by r cells each side, so that the grid's own border
 * neither erodes data lying along it nor grows the outline there.
 */
export function closing(occ: Uint8Array, nx: number, ny: number, r: number): Uint8Array {
  const px = nx + 2 * r, py = ny + 2 * r, pad = new Uint8Array(px * py);
  for (let j = 0; j < ny; j++) pad.set(occ.subarray(j * nx, (j + 1) * nx), (j + r) * px + r);
  const c = squareFilter(squareFilter(pad, px, py, r, true), px, py, r, false);
  const out = new Uint8Array(nx * ny);
  for (let j = 0; j < ny; j++) out.set(c.subarray((j + r) * px + r, (j + r) * px + r + nx), j * nx);
  return out;
}
