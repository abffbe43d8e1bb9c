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
 * The runs of active cells of each line of a masked grid, per direction (0°, 90°, 45°, −45°): pairs of
 * (first cell, length), found once per grid and used by every line filter of the openings, so that the
 * inactive cells of a void or of a strip's box are never visited again.
 */
export interface MaskRuns { act: Uint8Array; runs: Int32Array[] }

export function maskRuns(act: Uint8Array, nx: number, ny: number): MaskRuns {
  const runs = DIRECTIONS.map(([dx, dy]) => {
    const out: number[] = [];
    forEachLine(nx, ny, dx, dy, (base, step, len) => {
      let q = 0;
      while (q < len) {
        while (q < len && !act[base + q * step]) q++;
        const q0 = q;
        while (q < len && act[base + q * step]) q++;
        if (q > q0) out.push(base + q0 * step, q - q0);
      }
    });
    return Int32Array.from(out);
  });
  return { act, runs };
}

const DIRECTIONS: readonly [number, number][] = [[1, 0], [0, 1], [1, 1], [1, -1]];

/** Calls `f(base, step, len)` for each line of direction (dx, dy) ∈ DIRECTIONS. */
function forEachLine(nx: number, ny: number, dx: number, dy: number, f: (base: number, step: number, len: number) => void): void {
  const step = dy * nx + dx;
  if (dy === 0) for (let j = 0; j < ny; j++) f(j * nx, step, nx);
  else if (dx === 0) for (let i = 0; i < nx; i++) f(i, step, ny);
  else if (dy === 1) {
    // Diagonals going up-right, starting on the bottom row and on the left column.
    for (let i = 0; i < nx; i++) f(i, step, Math.min(nx - i, ny));
    for (let j = 1; j < ny; j++) f(j * nx, step, Math.min(nx, ny - j));
  } else {
    // dy = −1: diagonals going down-right, starting on the top row and on the left column.
    for (let i = 0; i < nx; i++) f((ny - 1) * nx + i, step, Math.min(nx - i, ny));
    for (let j = 0; j < ny - 1; j++) f(j * nx, step, Math.min(nx, j + 1));
  }
}

/**
 * Min (erosion) or max (dilation) of half-length `k` along lines of direction DIRECTIONS[d]: van Herk /
 * Gil-Werman, three comparisons per cell whatever k. Cells outside the grid are ignored (the window is
 * clipped), so borders are not pulled towards ±∞; with a mask, each run of active cells is a line of its
 * own (inactive cells are outside the raster, as beyond its border) and inactive cells are not written.
 */
function lineFilter(src: Float64Array, dst: Float64Array, nx: number, ny: number, k: number, d: number, isMin: boolean, buf: Float64Array, mask: MaskRuns | null): void {
  if (k <= 0) { if (dst !== src) dst.set(src); return; }
  const half = buf.length >> 1;
  const fwd = buf.subarray(0, half), bwd = buf.subarray(half);
  const [dx, dy] = DIRECTIONS[d];
  const line = isMin ? lineMin : lineMax;
  if (mask === null) { forEachLine(nx, ny, dx, dy, (base, step, len) => line(src, dst, base, step, len, k, fwd, bwd)); return; }
  const runs = mask.runs[d], step = dy * nx + dx;
  for (let r = 0; r < runs.length; r += 2) line(src, dst, runs[r], step, runs[r + 1], k, fwd, bwd);
}

/*
 * One line of `len` cells from `base` by `step`. Padded positions p = q + k (q the cell); fwd holds the
 * running minimum from each block start (blocks of w = 2k + 1), bwd the running minimum towards it; the
 * window of cell q, padded [q, q + 2k], spans at most two blocks: min(bwd[q], fwd[q + 2k]). The line is
 * read once (strided reads of columns and diagonals are the cost): bwd first holds the padded copy.
 */
function lineMin(src: Float64Array, dst: Float64Array, base: number, step: number, len: number, k: number, fwd: Float64Array, bwd: Float64Array): void {
  const w = 2 * k + 1, L = Math.ceil((len + 2 * k) / w) * w;
  for (let p = 0; p < L; p++) { const q = p - k; const v = q >= 0 && q < len ? src[base + q * step] : Infinity; fwd[p] = v; bwd[p] = v; }
  for (let b = 0; b < L; b += w) {
    let m = fwd[b];
    for (let p = b + 1; p < b + w; p++) { const v = fwd[p]; if (v < m) m = v; else fwd[p] = m; }
    let mb = Infinity;
    for (let p = b + w - 1; p >= b; p--) { const v = bwd[p]; if (v < mb) mb = v; bwd[p] = mb; }
  }
  for (let q = 0; q < len; q++) { const a = bwd[q], c = fwd[q + 2 * k]; dst[base + q * step] = a < c ? a : c; }
}

function lineMax(src: Float64Array, dst: Float64Array, base: number, step: number, len: number, k: number, fwd: Float64Array, bwd: Float64Array): void {
  const w = 2 * k + 1, L = Math.ceil((len + 2 * k) / w) * w;
  for (let p = 0; p < L; p++) { const q = p - k; const v = q >= 0 && q < len ? src[base + q * step] : -Infinity; fwd[p] = v; bwd[p] = v; }
  for (let b = 0; b < L; b += w) {
    let m = fwd[b];
    for (let p = b + 1; p < b + w; p++) { const v = fwd[p]; if (v > m) m = v; else fwd[p] = m; }
    let mb = -Infinity;
    for (let p = b + w - 1; p >= b; p--) { const v = bwd[p]; if (v > mb) mb = v; bwd[p] = mb; }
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

/** Erosion (isMin) or dilation by the octagon of radius r, O(1) per cell; only the active cells when masked. */
function octagonFilter(src: Float64Array, nx: number, ny: number, r: number, isMin: boolean, out: Float64Array, tmp: Float64Array, mask: MaskRuns | null = null): Float64Array {
  const { a, b } = octagon(r);
  const buf = new Float64Array(2 * (Math.max(nx, ny) + 4 * Math.max(a, b, 1) + 2));
  lineFilter(src, tmp, nx, ny, a, 0, isMin, buf, mask);
  lineFilter(tmp, out, nx, ny, a, 1, isMin, buf, mask);
  if (b > 0) {
    lineFilter(out, tmp, nx, ny, b, 2, isMin, buf, mask);
    lineFilter(tmp, out, nx, ny, b, 3, isMin, buf, mask);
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
 * With a mask (`maskRuns` of `activeCells`), only the active cells are opened; the others are NaN (src's
 * inactive cells must be NaN).
 */
export function openings(src: Float64Array, nx: number, ny: number, maxRadius: number, visit: (r: number, prev: Float64Array, cur: Float64Array) => void, consume = false, mask: MaskRuns | null = null): void {
  // consume: src is the caller's scratch copy and may be overwritten (one grid less at the peak).
  let prev: Float64Array = consume ? src : Float64Array.from(src), cur: Float64Array = new Float64Array(src.length);
  const tmp = new Float64Array(src.length), ero = new Float64Array(src.length);
  if (mask) { cur.fill(NaN); tmp.fill(NaN); ero.fill(NaN); } // inactive cells are never written: NaN throughout
  for (let r = 1; r <= maxRadius; r++) {
    octagonFilter(prev, nx, ny, r, true, ero, tmp, mask);
    octagonFilter(ero, nx, ny, r, false, cur, tmp, mask);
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
 * A grid without a known cell is left as is. With a mask (`activeCells`) only the active cells are filled
 * and the others are not part of the surface (no flux across them, as at the border): a void far from
 * every point costs nothing but the sweeps' test. Without inactive cells the arithmetic is the unmasked one.
 */
export function inpaint(z: Float64Array, nx: number, ny: number, sweeps = 6, act: Uint8Array | null = null): Float64Array {
  let holes = 0, knownCells = 0;
  const known = new Uint8Array(z.length);
  for (let i = 0; i < z.length; i++) {
    if (act && !act[i]) continue;
    if (z[i] === z[i]) { known[i] = 1; knownCells++; } else holes++;
  }
  if (holes === 0 || knownCells === 0) return z;
  // The hole cells in raster order: each sweep visits only them (same order, same arithmetic as a full scan).
  const hole = new Int32Array(holes);
  for (let i = 0, h = 0; i < z.length; i++) if (!known[i] && (!act || act[i])) hole[h++] = i;
  if (nx > 1 || ny > 1) {
    const cx = (nx + 1) >> 1, cy = (ny + 1) >> 1;
    const coarse = new Float64Array(cx * cy);
    const cact = act ? new Uint8Array(cx * cy) : null;
    for (let j = 0; j < cy; j++) {
      for (let i = 0; i < cx; i++) {
        let s = 0, m = 0;
        for (let dj = 0; dj < 2; dj++) {
          const jj = 2 * j + dj;
          if (jj >= ny) continue;
          for (let di = 0; di < 2; di++) {
            const ii = 2 * i + di;
            if (ii >= nx) continue;
            const k = jj * nx + ii;
            if (cact && act![k]) cact[j * cx + i] = 1;
            if (known[k]) { s += z[k]; m++; }
          }
        }
        coarse[j * cx + i] = m ? s / m : NaN;
      }
    }
    inpaint(coarse, cx, cy, sweeps, cact);
    // Bilinear from the coarse cell centres (coarse cell centre i ↔ fine coordinate 2i + 0.5); where a
    // corner is inactive (NaN), the coarse cell the fine cell lies in.
    for (let h = 0; h < holes; h++) {
      const k = hole[h], i = k % nx, j = (k - i) / nx;
      const fy = Math.min(Math.max((j - 0.5) / 2, 0), cy - 1);
      const j0 = Math.min(Math.floor(fy), cy - 1), j1 = Math.min(j0 + 1, cy - 1), ty = fy - j0;
      const fx = Math.min(Math.max((i - 0.5) / 2, 0), cx - 1);
      const i0 = Math.min(Math.floor(fx), cx - 1), i1 = Math.min(i0 + 1, cx - 1), tx = fx - i0;
      const a = coarse[j0 * cx + i0], b = coarse[j0 * cx + i1], c = coarse[j1 * cx + i0], d = coarse[j1 * cx + i1];
      const v = (a * (1 - tx) + b * tx) * (1 - ty) + (c * (1 - tx) + d * tx) * ty;
      z[k] = v === v ? v : coarse[(j >> 1) * cx + (i >> 1)];
    }
  }
  for (let s = 0; s < sweeps; s++) {
    for (let h = 0; h < holes; h++) {
      {
        const k = hole[h], i = k % nx, j = (k - i) / nx;
        let sum = 0, m = 0;
        if (i > 0 && (!act || act[k - 1])) { sum += z[k - 1]; m++; }
        if (i < nx - 1 && (!act || act[k + 1])) { sum += z[k + 1]; m++; }
        if (j > 0 && (!act || act[k - nx])) { sum += z[k - nx]; m++; }
        if (j < ny - 1 && (!act || act[k + nx])) { sum += z[k + nx]; m++; }
        if (m) z[k] = sum / m;
      }
    }
  }
  return z;
}

/** Cells per side of the units the active region is decided in (`activeCells`). */
export const MASK_UNIT = 16;

/**
 * The cells a raster computation needs: those within `margin` units (MASK_UNIT × MASK_UNIT cells, aligned to
 * the absolute cell indices, Chebyshev distance) of a unit holding a cell with `known(k)`. null when every
 * cell is needed. A lake, a data gap or the empty corners of a diagonal strip's bounding box are then left
 * out of the morphology and the inpainting, so their cost follows the data, not the box.
 */
export function activeCells(g: GridSpec, known: (k: number) => boolean, margin: number): Uint8Array | null {
  const { nx, ny } = g;
  const i0 = Math.round(g.x0 / g.cell), j0 = Math.round(g.y0 / g.cell);
  const u0 = Math.floor(i0 / MASK_UNIT), v0 = Math.floor(j0 / MASK_UNIT);
  const nu = Math.floor((i0 + nx - 1) / MASK_UNIT) - u0 + 1, nv = Math.floor((j0 + ny - 1) / MASK_UNIT) - v0 + 1;
  if (nx === 0 || ny === 0) return null;
  const colUnit = new Int32Array(nx);
  for (let i = 0; i < nx; i++) colUnit[i] = Math.floor((i0 + i) / MASK_UNIT) - u0;
  const occ = new Uint8Array(nu * nv);
  for (let j = 0; j < ny; j++) {
    const row = (Math.floor((j0 + j) / MASK_UNIT) - v0) * nu;
    for (let i = 0; i < nx; i++) if (known(j * nx + i)) occ[row + colUnit[i]] = 1;
  }
  // Dilation by `margin` units: along the rows, then along the columns.
  const tmp = new Uint8Array(nu * nv), dil = new Uint8Array(nu * nv);
  for (let v = 0; v < nv; v++) for (let u = 0; u < nu; u++) {
    if (!occ[v * nu + u]) continue;
    for (let w = Math.max(0, u - margin); w <= Math.min(nu - 1, u + margin); w++) tmp[v * nu + w] = 1;
  }
  let all = true;
  for (let u = 0; u < nu; u++) for (let v = 0; v < nv; v++) {
    let on = 0;
    for (let w = Math.max(0, v - margin); w <= Math.min(nv - 1, v + margin) && !on; w++) on = tmp[w * nu + u];
    dil[v * nu + u] = on;
    if (!on) all = false;
  }
  if (all) return null;
  const act = new Uint8Array(nx * ny);
  for (let j = 0; j < ny; j++) {
    const row = (Math.floor((j0 + j) / MASK_UNIT) - v0) * nu;
    for (let i = 0; i < nx; i++) act[j * nx + i] = dil[row + colUnit[i]];
  }
  return act;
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
    return this.slotOf(Math.floor(x / this.cell), Math.floor(y / this.cell), x, y);
  }

  /** As `slot`, for the integer cell (i, j); (x, y) only name the point in an error. */
  slotOf(i: number, j: number, x = i * this.cell, y = j * this.cell): number {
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

  /** Touched cells of the bounding box (nx · ny). */
  get boxCells(): number {
    return this.imin > this.imax ? 0 : (this.imax - this.imin + 1) * (this.jmax - this.jmin + 1);
  }

  /** Whether a cell's value in `layer` differs from that layer's initial value (NaN-aware). */
  private isSet(v: number, layer: number): boolean {
    const e = this.init[layer];
    return e !== e ? v === v : v !== e;
  }

  /**
   * The median, over the blocks with at least one set cell in `layer`, of their set cells: a density the
   * order of the points cannot change (a set of blocks and counts), and one that a void, a coast line or the
   * ragged edge of a strip hardly moves.
   */
  medianSetCells(layer: number): number {
    const counts: number[] = [];
    const L = this.layers;
    for (const b of this.blocks.values()) {
      let m = 0;
      for (let k = layer; k < b.length; k += L) if (this.isSet(b[k], layer)) m++;
      if (m) counts.push(m);
    }
    counts.sort((p, q) => p - q);
    return counts.length ? counts[counts.length >> 1] : 0;
  }

  /**
   * The same data on cells `factor` times as large (anchored at 0 too, so each coarse cell is exactly
   * `factor` × `factor` fine cells), each layer combined by min or sum over the set fine cells. Min and
   * sums of integers are exact in any order, so the result does not depend on the order of the points.
   */
  coarsen(factor: number, combine: readonly ('min' | 'sum')[]): SparseCells {
    const out = new SparseCells(this.cell * factor, this.layers, this.init);
    const L = this.layers;
    for (const [key, b] of this.blocks) {
      const bi = Math.floor(key / (2 * BLOCK_RANGE)) - BLOCK_RANGE, bj = (key % (2 * BLOCK_RANGE)) - BLOCK_RANGE;
      for (let r = 0; r < BLOCK; r++) {
        for (let c = 0; c < BLOCK; c++) {
          const s = (r * BLOCK + c) * L;
          let any = false;
          for (let l = 0; l < L; l++) if (this.isSet(b[s + l], l)) any = true;
          if (!any) continue;
          const k = out.slotOf(Math.floor((bi * BLOCK + c) / factor), Math.floor((bj * BLOCK + r) / factor));
          const o = out.block;
          for (let l = 0; l < L; l++) {
            const v = b[s + l];
            if (!this.isSet(v, l)) continue;
            if (combine[l] === 'sum') o[k + l] += v;
            else if (!(o[k + l] <= v)) o[k + l] = v;
          }
        }
      }
    }
    return out;
  }

  /** Keys of the tiles of `tile` cells (a multiple of the block size) that hold blocks, sorted. */
  tiles(tile: number): [number, number][] {
    const per = tile / BLOCK, seen = new Set<number>(), out: [number, number][] = [];
    for (const key of this.blocks.keys()) {
      const bi = Math.floor(key / (2 * BLOCK_RANGE)) - BLOCK_RANGE, bj = (key % (2 * BLOCK_RANGE)) - BLOCK_RANGE;
      const ti = Math.floor(bi / per), tj = Math.floor(bj / per), tk = (ti + BLOCK_RANGE) * (2 * BLOCK_RANGE) + (tj + BLOCK_RANGE);
      if (!seen.has(tk)) { seen.add(tk); out.push([ti, tj]); }
    }
    return out.sort((p, q) => p[1] - q[1] || p[0] - q[0]);
  }

  /**
   * The touched cells as one row-major grid per layer (cells never touched hold the initial value); the
   * blocks are released. No cell touched: a 0 × 0 grid.
   */
  dense(): { grid: GridSpec; layers: Float64Array[] } {
    if (this.imin > this.imax) return { grid: { x0: 0, y0: 0, cell: this.cell, nx: 0, ny: 0 }, layers: this.init.map(() => new Float64Array(0)) };
    const r = this.window({ i0: this.imin, j0: this.jmin, i1: this.imax, j1: this.jmax });
    this.release();
    return r;
  }

  /** The cells of a window (integer cell bounds, inclusive) as one row-major grid per layer; the blocks stay. */
  window(w: CellWindow): { grid: GridSpec; layers: Float64Array[] } {
    const cell = this.cell;
    const nx = w.i1 - w.i0 + 1, ny = w.j1 - w.j0 + 1;
    if (nx * ny > 2 ** 31 - 1) throw new RangeError(`the data spans ${nx} × ${ny} cells of ${cell} m: too large for one raster (are the units right?)`);
    const grid: GridSpec = { x0: w.i0 * cell, y0: w.j0 * cell, cell, nx, ny };
    const layers = this.init.map((v) => new Float64Array(nx * ny).fill(v));
    const L = this.layers;
    for (let bj = Math.floor(w.j0 / BLOCK); bj <= Math.floor(w.j1 / BLOCK); bj++) {
      for (let bi = Math.floor(w.i0 / BLOCK); bi <= Math.floor(w.i1 / BLOCK); bi++) {
        const b = this.blocks.get((bi + BLOCK_RANGE) * (2 * BLOCK_RANGE) + (bj + BLOCK_RANGE));
        if (!b) continue;
        for (let r = 0; r < BLOCK; r++) {
          const j = bj * BLOCK + r - w.j0;
          if (j < 0 || j >= ny) continue;
          for (let c = 0; c < BLOCK; c++) {
            const i = bi * BLOCK + c - w.i0;
            if (i < 0 || i >= nx) continue;
            const s = (r * BLOCK + c) * L, k = j * nx + i;
            for (let l = 0; l < L; l++) layers[l][k] = b[s + l];
          }
        }
      }
    }
    return { grid, layers };
  }

  /** Frees the blocks. */
  release(): void {
    this.blocks.clear();
    this.lastKey = NaN;
    this.block = new Float64Array(0);
  }
}

/** Integer cell bounds, inclusive. */
export interface CellWindow { i0: number; j0: number; i1: number; j1: number }

/**
 * Coarsening factor (a power of two) of a raster of cell minima or sums whose typical block (median of
 * `medianSetCells`) has `setCells` of its BLOCK² cells set: the largest f for which a cell of f times the
 * size still sees at most one point per 16 cells' worth of area, i.e. f ≤ spacing / 4 with spacing =
 * √(BLOCK² / setCells) cells. Data with a point spacing below 8 cells keep their cells (the ISPRS samples,
 * 1.4–3 m, stay at 1 m with a margin of 2.7 ×); a 5 km tile of one point per 400 m² (20 m spacing) gets
 * 4 m cells, 16 × fewer, and still a minimum surface with a point every few cells.
 */
export function coarseningFactor(setCells: number): number {
  let f = 1;
  if (setCells <= 0) return f;
  while (setCells * (2 * f) * (2 * f) * 16 <= BLOCK * BLOCK) f *= 2;
  return f;
}

/** Largest bounding box (cells) computed as one grid: 2^22, 4 km² of 1 m cells (~200 MB at SMRF's peak). */
export const ONE_PIECE_CELLS = 2 ** 22;
/** Beyond it the data is computed in tiles of TILE² cells, each inside a window with a HALO of cells around. */
export const TILE = 1024, HALO = 128;

/** A piece of a raster computation: the window it is computed on, the core whose results it keeps. */
export interface Piece { window: CellWindow; core: CellWindow }

/**
 * The pieces of a raster: one, the bounding box, when it has at most ONE_PIECE_CELLS cells (every tile of
 * ordinary size: the result is the plain global computation); otherwise the TILE × TILE tiles that hold
 * data, each computed in a window HALO cells larger (clipped to the box), more than the ground filter's
 * reach (its 18 m opening erodes and dilates: 36 m), so that memory is bounded by the window whatever the
 * extent, and a diagonal strip of 20 km does not become a 20 × 20 km raster. Tiles are anchored at cell 0:
 * the plan depends on the data only.
 */
export function planPieces(cells: SparseCells, halo = HALO): { pieces: Piece[]; tiled: boolean } {
  if (cells.imin > cells.imax) return { pieces: [], tiled: false };
  const box: CellWindow = { i0: cells.imin, j0: cells.jmin, i1: cells.imax, j1: cells.jmax };
  if (cells.boxCells <= ONE_PIECE_CELLS) return { pieces: [{ window: box, core: box }], tiled: false };
  const pieces = cells.tiles(TILE).map(([ti, tj]) => {
    const core = clip({ i0: ti * TILE, j0: tj * TILE, i1: (ti + 1) * TILE - 1, j1: (tj + 1) * TILE - 1 }, box);
    return { core, window: clip(grow(core, Math.max(HALO, halo)), box) };
  });
  return { pieces, tiled: true };
}

const grow = (w: CellWindow, d: number): CellWindow => ({ i0: w.i0 - d, j0: w.j0 - d, i1: w.i1 + d, j1: w.j1 + d });
const clip = (w: CellWindow, b: CellWindow): CellWindow => ({ i0: Math.max(w.i0, b.i0), j0: Math.max(w.j0, b.j0), i1: Math.min(w.i1, b.i1), j1: Math.min(w.j1, b.j1) });

/** Index range of window `w`'s cells inside grid `g` of the same cells: [i0, i1] × [j0, j1] relative to g. */
export function within(g: GridSpec, w: CellWindow): CellWindow {
  const gi = Math.round(g.x0 / g.cell), gj = Math.round(g.y0 / g.cell);
  return { i0: w.i0 - gi, j0: w.j0 - gj, i1: w.i1 - gi, j1: w.j1 - gj };
}

/** A finished surface on one grid: its grid and layers. */
export interface SurfacePiece { grid: GridSpec; layers: Float64Array[] }

/**
 * Layers computed piece by piece. One piece: its grids as they are (read with `bilinear`, exactly the
 * global computation). Tiles: each tile's core is kept as the BLOCK × BLOCK blocks that hold an active
 * cell, so memory follows the data (a 20 km strip keeps its band, not its 200 km² box), and reads cross
 * tile borders seamlessly.
 */
export class PiecedSurface {
  /** The single piece (not tiled). */
  single: SurfacePiece | undefined;
  pieces = 0;
  private readonly blocks = new Map<number, Float64Array>();
  private nlayers = 0;
  private lastKey = NaN;
  private last: Float64Array | undefined;

  constructor(readonly cell: number, readonly tiled: boolean) {}

  /** Keeps the core of layers computed on `grid`, the window of piece `p` (`act`: its active cells, null = all). */
  add(p: Piece, grid: GridSpec, layers: Float64Array[], act: Uint8Array | null): void {
    this.pieces++;
    this.nlayers = layers.length;
    if (!this.tiled) { this.single = { grid, layers }; return; }
    const gi = Math.round(grid.x0 / grid.cell), gj = Math.round(grid.y0 / grid.cell), L = layers.length;
    for (let bj = Math.floor(p.core.j0 / BLOCK); bj <= Math.floor(p.core.j1 / BLOCK); bj++) {
      for (let bi = Math.floor(p.core.i0 / BLOCK); bi <= Math.floor(p.core.i1 / BLOCK); bi++) {
        const w = clip({ i0: bi * BLOCK, j0: bj * BLOCK, i1: bi * BLOCK + BLOCK - 1, j1: bj * BLOCK + BLOCK - 1 }, p.core);
        let any = act === null;
        for (let j = w.j0; j <= w.j1 && !any; j++) for (let i = w.i0; i <= w.i1 && !any; i++) any = act![(j - gj) * grid.nx + (i - gi)] === 1;
        if (!any) continue;
        const b = new Float64Array(BLOCK * BLOCK * L).fill(NaN);
        for (let j = w.j0; j <= w.j1; j++) {
          for (let i = w.i0; i <= w.i1; i++) {
            const k = (j - gj) * grid.nx + (i - gi), s = ((j - bj * BLOCK) * BLOCK + (i - bi * BLOCK)) * L;
            for (let l = 0; l < L; l++) b[s + l] = layers[l][k];
          }
        }
        this.blocks.set(tileKey(bi, bj), b);
      }
    }
  }

  /** Value of `layer` at the integer cell (i, j) of a tiled surface (NaN where nothing was kept). */
  private value(layer: number, i: number, j: number): number {
    const bi = Math.floor(i / BLOCK), bj = Math.floor(j / BLOCK), key = tileKey(bi, bj);
    if (key !== this.lastKey) { this.lastKey = key; this.last = this.blocks.get(key); }
    const b = this.last;
    return b ? b[((j - bj * BLOCK) * BLOCK + (i - bi * BLOCK)) * this.nlayers + layer] : NaN;
  }

  /** Value of `layer` in the cell holding (x, y) metres. */
  cellValue(layer: number, x: number, y: number): number {
    const p = this.single;
    if (p) return p.layers[layer][cellAt(p.grid, x, y)];
    return this.value(layer, Math.floor(x / this.cell), Math.floor(y / this.cell));
  }

  /** Bilinear value of `layer` at (x, y) metres between cell centres (the cell's own value next to a missing cell). */
  bilinear(layer: number, x: number, y: number): number {
    const p = this.single;
    if (p) return bilinear(p.grid, p.layers[layer], x, y);
    const fx = x / this.cell - 0.5, fy = y / this.cell - 0.5;
    const i0 = Math.floor(fx), j0 = Math.floor(fy), tx = fx - i0, ty = fy - j0;
    const a = this.value(layer, i0, j0), b = this.value(layer, i0 + 1, j0), c = this.value(layer, i0, j0 + 1), d = this.value(layer, i0 + 1, j0 + 1);
    const v = (a * (1 - tx) + b * tx) * (1 - ty) + (c * (1 - tx) + d * tx) * ty;
    return v === v ? v : this.cellValue(layer, x, y);
  }

  /** Bytes held. */
  get bytes(): number {
    if (this.single) return this.single.grid.nx * this.single.grid.ny * this.nlayers * 8;
    return this.blocks.size * BLOCK * BLOCK * this.nlayers * 8;
  }
}

const tileKey = (ti: number, tj: number) => (ti + BLOCK_RANGE) * (2 * BLOCK_RANGE) + (tj + BLOCK_RANGE);

/** The cell of `g` holding (x, y) metres, on the same integer cells as SparseCells (clamped to the grid). */
export function cellAt(g: GridSpec, x: number, y: number): number {
  const i = Math.min(g.nx - 1, Math.max(0, Math.floor(x / g.cell) - Math.round(g.x0 / g.cell)));
  const j = Math.min(g.ny - 1, Math.max(0, Math.floor(y / g.cell) - Math.round(g.y0 / g.cell)));
  return j * g.nx + i;
}
