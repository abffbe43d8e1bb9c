/**
 * Raster primitives of the ground filter, on flat Float64Array grids (row-major, `nx` columns, `ny` rows,
 * NaN = empty). Every operation is a fixed sweep over the cells, so results depend only on the cell values,
 * never on the order in which points arrived.
 */

/** A regular grid in metres: cell (i, j) covers [x0 + i·cell, x0 + (i+1)·cell) × [y0 + j·cell, …). */
export interface GridSpec {
  x0: number;
  y0: number;
  cell: number;
  nx: number;
  ny: number;
}

/**
 * Min (erosion) or max (dilation) of half-length `k` along lines of direction (dx, dy) ∈ {(1,0), (0,1),
 * (1,1), (1,−1)}: van Herk / Gil-Werman, three comparisons per cell whatever k. Cells outside the grid
 * are ignored (the window is clipped), so borders are not pulled towards ±∞.
 */
function lineFilter(src: Float64Array, dst: Float64Array, nx: number, ny: number, k: number, dx: number, dy: number, isMin: boolean, buf: Float64Array): void {
  if (k <= 0) { if (dst !== src) dst.set(src); return; }
  const half = buf.length >> 1;
  const fwd = buf.subarray(0, half), bwd = buf.subarray(half);
  const step = dy * nx + dx;
  const line = isMin ? lineMin : lineMax;
  if (dy === 0) for (let j = 0; j < ny; j++) line(src, dst, j * nx, step, nx, k, fwd, bwd);
  else if (dx === 0) for (let i = 0; i < nx; i++) line(src, dst, i, step, ny, k, fwd, bwd);
  else if (dy === 1) {
    // Diagonals going up-right, starting on the bottom row and on the left column.
    for (let i = 0; i < nx; i++) line(src, dst, i, step, Math.min(nx - i, ny), k, fwd, bwd);
    for (let j = 1; j < ny; j++) line(src, dst, j * nx, step, Math.min(nx, ny - j), k, fwd, bwd);
  } else {
    // dy = −1: diagonals going down-right, starting on the top row and on the left column.
    for (let i = 0; i < nx; i++) line(src, dst, (ny - 1) * nx + i, step, Math.min(nx - i, ny), k, fwd, bwd);
    for (let j = 0; j < ny - 1; j++) line(src, dst, j * nx, step, Math.min(nx, j + 1), k, fwd, bwd);
  }
}

/*
 * One line of `len` cells from `base` by `step`. Padded positions p = q + k (q the cell); fwd holds the
 * running minimum from each block start (blocks of w = 2k + 1), bwd the running minimum towards it; the
 * window of cell q, padded [q, q + 2k], spans at most two blocks: min(bwd[q], fwd[q + 2k]).
 */
function lineMin(src: Float64Array, dst: Float64Array, base: number, step: number, len: number, k: number, fwd: Float64Array, bwd: Float64Array): void {
  const w = 2 * k + 1, L = Math.ceil((len + 2 * k) / w) * w;
  for (let p = 0; p < L; p++) { const q = p - k; fwd[p] = q >= 0 && q < len ? src[base + q * step] : Infinity; }
  for (let b = 0; b < L; b += w) {
    let m = fwd[b];
    for (let p = b + 1; p < b + w; p++) { const v = fwd[p]; if (v < m) m = v; else fwd[p] = m; }
    let mb = Infinity;
    for (let p = b + w - 1; p >= b; p--) { const q = p - k; const v = q >= 0 && q < len ? src[base + q * step] : Infinity; if (v < mb) mb = v; bwd[p] = mb; }
  }
  for (let q = 0; q < len; q++) { const a = bwd[q], c = fwd[q + 2 * k]; dst[base + q * step] = a < c ? a : c; }
}

function lineMax(src: Float64Array, dst: Float64Array, base: number, step: number, len: number, k: number, fwd: Float64Array, bwd: Float64Array): void {
  const w = 2 * k + 1, L = Math.ceil((len + 2 * k) / w) * w;
  for (let p = 0; p < L; p++) { const q = p - k; fwd[p] = q >= 0 && q < len ? src[base + q * step] : -Infinity; }
  for (let b = 0; b < L; b += w) {
    let m = fwd[b];
    for (let p = b + 1; p < b + w; p++) { const v = fwd[p]; if (v > m) m = v; else fwd[p] = m; }
    let mb = -Infinity;
    for (let p = b + w - 1; p >= b; p--) { const q = p - k; const v = q >= 0 && q < len ? src[base + q * step] : -Infinity; if (v > mb) mb = v; bwd[p] = mb; }
  }
  for (let q = 0; q < len; q++) { const a = bwd[q], c = fwd[q + 2 * k]; dst[base + q * step] = a > c ? a : c; }
}

/**
 * Half-lengths of the four line segments whose Minkowski sum is an octagon of radius r (cells): a along
 * the axes, b along the diagonals, a + 2b = r and (a + b)·√2 ≈ r, so the octagon stays within 4 % of the
 * disk of radius r that SMRF's structuring element is.
 */
export function octagon(r: number): { a: number; b: number } {
  const b = Math.round(r / (2 + Math.SQRT2));
  return { a: r - 2 * b, b };
}

/** Erosion (isMin) or dilation by the octagon of radius r, O(1) per cell. */
function octagonFilter(src: Float64Array, nx: number, ny: number, r: number, isMin: boolean, out: Float64Array, tmp: Float64Array): Float64Array {
  const { a, b } = octagon(r);
  const buf = new Float64Array(2 * (Math.max(nx, ny) + 4 * Math.max(a, b, 1) + 2));
  lineFilter(src, tmp, nx, ny, a, 1, 0, isMin, buf);
  lineFilter(tmp, out, nx, ny, a, 0, 1, isMin, buf);
  if (b > 0) {
    lineFilter(out, tmp, nx, ny, b, 1, 1, isMin, buf);
    lineFilter(tmp, out, nx, ny, b, 1, -1, isMin, buf);
  }
  return out;
}

/** Morphological opening (erosion then dilation) by the octagon of radius r cells: removes bumps narrower than the disk. */
export function open(src: Float64Array, nx: number, ny: number, r: number, out = new Float64Array(src.length)): Float64Array {
  const tmp = new Float64Array(src.length), ero = new Float64Array(src.length);
  octagonFilter(src, nx, ny, r, true, ero, tmp);
  return octagonFilter(ero, nx, ny, r, false, out, tmp);
}

/**
 * SMRF's progressive openings: for r = 1 … maxRadius, cur = opening of prev by radius r (prev starts as
 * src), handed to `visit(r, prev, cur)` before the next step. Four grids in all (three when `consume`), whatever maxRadius.
 */
export function openings(src: Float64Array, nx: number, ny: number, maxRadius: number, visit: (r: number, prev: Float64Array, cur: Float64Array) => void, consume = false): void {
  // consume: src is the caller's scratch copy and may be overwritten (one grid less at the peak).
  let prev: Float64Array = consume ? src : Float64Array.from(src), cur: Float64Array = new Float64Array(src.length);
  const tmp = new Float64Array(src.length), ero = new Float64Array(src.length);
  for (let r = 1; r <= maxRadius; r++) {
    octagonFilter(prev, nx, ny, r, true, ero, tmp);
    octagonFilter(ero, nx, ny, r, false, cur, tmp);
    visit(r, prev, cur);
    const t = prev; prev = cur; cur = t;
  }
}

/**
 * Fills the NaN cells with a harmonic (Laplace) surface pinned to the known cells, which is what SMRF's
 * inpainting (D'Errico's "springs") converges to: flat fills stay flat, a hole on a slope is bridged by
 * the slope, a hole under a removed building by the ground around it. Solved as a pyramid: each level's
 * holes start from the coarser level's solution (cell means of the known children), then relax with a
 * few Gauss-Seidel sweeps over the hole cells only, so the cost is O(cells) whatever the hole size.
 * A grid without a known cell is left as is.
 */
export function inpaint(z: Float64Array, nx: number, ny: number, sweeps = 6): Float64Array {
  let holes = 0;
  for (let i = 0; i < z.length; i++) if (z[i] !== z[i]) holes++;
  if (holes === 0 || holes === z.length) return z;
  const known = new Uint8Array(z.length);
  for (let i = 0; i < z.length; i++) known[i] = z[i] === z[i] ? 1 : 0;
  if (nx > 1 || ny > 1) {
    const cx = (nx + 1) >> 1, cy = (ny + 1) >> 1;
    const coarse = new Float64Array(cx * cy);
    for (let j = 0; j < cy; j++) {
      for (let i = 0; i < cx; i++) {
        let s = 0, m = 0;
        for (let dj = 0; dj < 2; dj++) {
          const jj = 2 * j + dj;
          if (jj >= ny) continue;
          for (let di = 0; di < 2; di++) {
            const ii = 2 * i + di;
            if (ii >= nx) continue;
            const v = z[jj * nx + ii];
            if (v === v) { s += v; m++; }
          }
        }
        coarse[j * cx + i] = m ? s / m : NaN;
      }
    }
    inpaint(coarse, cx, cy, sweeps);
    // Bilinear from the coarse cell centres (coarse cell centre i ↔ fine coordinate 2i + 0.5).
    for (let j = 0; j < ny; j++) {
      const fy = Math.min(Math.max((j - 0.5) / 2, 0), cy - 1);
      const j0 = Math.min(Math.floor(fy), cy - 1), j1 = Math.min(j0 + 1, cy - 1), ty = fy - j0;
      for (let i = 0; i < nx; i++) {
        const k = j * nx + i;
        if (known[k]) continue;
        const fx = Math.min(Math.max((i - 0.5) / 2, 0), cx - 1);
        const i0 = Math.min(Math.floor(fx), cx - 1), i1 = Math.min(i0 + 1, cx - 1), tx = fx - i0;
        const a = coarse[j0 * cx + i0], b = coarse[j0 * cx + i1], c = coarse[j1 * cx + i0], d = coarse[j1 * cx + i1];
        z[k] = (a * (1 - tx) + b * tx) * (1 - ty) + (c * (1 - tx) + d * tx) * ty;
      }
    }
  }
  for (let s = 0; s < sweeps; s++) {
    for (let j = 0; j < ny; j++) {
      for (let i = 0; i < nx; i++) {
        const k = j * nx + i;
        if (known[k]) continue;
        let sum = 0, m = 0;
        if (i > 0) { sum += z[k - 1]; m++; }
        if (i < nx - 1) { sum += z[k + 1]; m++; }
        if (j > 0) { sum += z[k - nx]; m++; }
        if (j < ny - 1) { sum += z[k + nx]; m++; }
        z[k] = sum / m;
      }
    }
  }
  return z;
}

/** Gradient magnitude (rise over run, both in metres) by central differences (one-sided at the border). */
export function slopeOf(z: Float64Array, nx: number, ny: number, cell: number): Float64Array {
  const out = new Float64Array(z.length);
  for (let j = 0; j < ny; j++) {
    const ja = j > 0 ? j - 1 : j, jb = j < ny - 1 ? j + 1 : j;
    for (let i = 0; i < nx; i++) {
      const ia = i > 0 ? i - 1 : i, ib = i < nx - 1 ? i + 1 : i;
      const gx = ib > ia ? (z[j * nx + ib] - z[j * nx + ia]) / ((ib - ia) * cell) : 0;
      const gy = jb > ja ? (z[jb * nx + i] - z[ja * nx + i]) / ((jb - ja) * cell) : 0;
      out[j * nx + i] = Math.sqrt(gx * gx + gy * gy);
    }
  }
  return out;
}

/** Bilinear value at (x, y) metres between the cell centres of a gap-free grid (clamped at the border). */
export function bilinear(g: GridSpec, z: Float64Array, x: number, y: number): number {
  const { nx, ny } = g;
  let fx = (x - g.x0) / g.cell - 0.5, fy = (y - g.y0) / g.cell - 0.5;
  fx = fx < 0 ? 0 : fx > nx - 1 ? nx - 1 : fx;
  fy = fy < 0 ? 0 : fy > ny - 1 ? ny - 1 : fy;
  const i0 = Math.min(Math.floor(fx), nx - 2 < 0 ? 0 : nx - 2), j0 = Math.min(Math.floor(fy), ny - 2 < 0 ? 0 : ny - 2);
  const i1 = Math.min(i0 + 1, nx - 1), j1 = Math.min(j0 + 1, ny - 1);
  const tx = fx - i0, ty = fy - j0;
  const a = z[j0 * nx + i0], b = z[j0 * nx + i1], c = z[j1 * nx + i0], d = z[j1 * nx + i1];
  return (a * (1 - tx) + b * tx) * (1 - ty) + (c * (1 - tx) + d * tx) * ty;
}

/** Cells per side of a SparseCells block: 64 × 64 cells, 32 KiB per layer, small against a tile's raster. */
const BLOCK = 64;
/** Blocks either side of 0 on each axis (2^30 cells): the keys stay exact integers below 2^51. */
const BLOCK_RANGE = 2 ** 24;

/**
 * Per-cell accumulators (`layers` Float64 values per cell) on an unbounded grid of `cell` metres anchored at
 * 0, stored as fixed-size blocks created when a point first lands in them and keyed by block coordinates.
 * A stream's announced bounds are not needed — real files often carry header bounds their points exceed —
 * and only blocks that received points take memory. `dense()` then lays the touched cells out as one grid.
 */
export class SparseCells {
  private readonly blocks = new Map<number, Float64Array>();
  private lastKey = NaN;
  /** The block of the cell of the last `slot` call. */
  block: Float64Array = new Float64Array(0);
  /** Integer cell bounds of the cells touched so far (cell i covers [i·cell, (i+1)·cell)). */
  imin = Infinity; jmin = Infinity; imax = -Infinity; jmax = -Infinity;

  constructor(readonly cell: number, readonly layers: number, private readonly init: readonly number[]) {
    if (init.length !== layers) throw new RangeError(`${layers} layers need ${layers} initial values`);
  }

  /** Index in `this.block` of the first value of the cell holding (x, y) metres; the block is created on first use. */
  slot(x: number, y: number): number {
    const i = Math.floor(x / this.cell), j = Math.floor(y / this.cell);
    const bi = Math.floor(i / BLOCK), bj = Math.floor(j / BLOCK);
    const key = (bi + BLOCK_RANGE) * (2 * BLOCK_RANGE) + (bj + BLOCK_RANGE);
    if (key !== this.lastKey) {
      if (!(Math.abs(bi) < BLOCK_RANGE && Math.abs(bj) < BLOCK_RANGE)) {
        throw new RangeError(`a point at (${x}, ${y}) m lies too far from the origin for a raster of ${this.cell} m cells (are the units right?)`);
      }
      let b = this.blocks.get(key);
      if (!b) {
        b = new Float64Array(BLOCK * BLOCK * this.layers);
        for (let l = 0; l < this.layers; l++) if (this.init[l] !== 0) for (let k = l; k < b.length; k += this.layers) b[k] = this.init[l];
        this.blocks.set(key, b);
      }
      this.block = b;
      this.lastKey = key;
    }
    if (i < this.imin) this.imin = i;
    if (i > this.imax) this.imax = i;
    if (j < this.jmin) this.jmin = j;
    if (j > this.jmax) this.jmax = j;
    return ((j - bj * BLOCK) * BLOCK + (i - bi * BLOCK)) * this.layers;
  }

  /** Bytes held by the blocks. */
  get bytes(): number {
    return this.blocks.size * BLOCK * BLOCK * this.layers * 8;
  }

  /**
   * The touched cells as one row-major grid per layer (cells never touched hold the initial value); the
   * blocks are released. No cell touched: a 0 × 0 grid.
   */
  dense(): { grid: GridSpec; layers: Float64Array[] } {
    const cell = this.cell;
    if (this.imin > this.imax) return { grid: { x0: 0, y0: 0, cell, nx: 0, ny: 0 }, layers: this.init.map(() => new Float64Array(0)) };
    const nx = this.imax - this.imin + 1, ny = this.jmax - this.jmin + 1;
    if (nx * ny > 2 ** 31 - 1) throw new RangeError(`the data spans ${nx} × ${ny} cells of ${cell} m: too large for one raster (are the units right?)`);
    const grid: GridSpec = { x0: this.imin * cell, y0: this.jmin * cell, cell, nx, ny };
    const layers = this.init.map((v) => new Float64Array(nx * ny).fill(v));
    const L = this.layers;
    for (const [key, b] of this.blocks) {
      const bi = Math.floor(key / (2 * BLOCK_RANGE)) - BLOCK_RANGE, bj = (key % (2 * BLOCK_RANGE)) - BLOCK_RANGE;
      for (let r = 0; r < BLOCK; r++) {
        const j = bj * BLOCK + r - this.jmin;
        if (j < 0 || j >= ny) continue;
        for (let c = 0; c < BLOCK; c++) {
          const i = bi * BLOCK + c - this.imin;
          if (i < 0 || i >= nx) continue;
          const s = (r * BLOCK + c) * L, k = j * nx + i;
          for (let l = 0; l < L; l++) layers[l][k] = b[s + l];
        }
      }
    }
    this.blocks.clear();
    this.lastKey = NaN;
    this.block = new Float64Array(0);
    return { grid, layers };
  }
}

/** The cell of `g` holding (x, y) metres, on the same integer cells as SparseCells (clamped to the grid). */
export function cellAt(g: GridSpec, x: number, y: number): number {
  const i = Math.min(g.nx - 1, Math.max(0, Math.floor(x / g.cell) - Math.round(g.x0 / g.cell)));
  const j = Math.min(g.ny - 1, Math.max(0, Math.floor(y / g.cell) - Math.round(g.y0 / g.cell)));
  return j * g.nx + i;
}
