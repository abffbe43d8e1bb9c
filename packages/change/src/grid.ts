/**
 * A uniform XY grid of columns over interleaved xyz points (Float64Array, 3 per point), built by counting
 * sort: `order` lists point indices cell by cell, `start[c]..start[c+1]` is cell c's slice, and within a
 * cell the points are sorted by z (ties by index), with their coordinates copied beside (`sx`, `sy`, `sz`)
 * so queries read memory in order.
 *
 * Why columns and not a 3-D grid: airborne scenes are thin in z but carry noise returns tens of metres
 * above and below the surface; a 3-D grid at the query radius then has mostly empty cells (too many to
 * allocate at 10 M points), while a column answers a z range by binary search. Why a grid and not a
 * kd-tree: change detection queries fixed radii (normal scale, cylinder), and a grid answers those with
 * no per-query allocation and no recursion.
 */
export interface PointGrid {
  xyz: Float64Array;
  /** Lower corner (x, y) of the grid. */
  min: [number, number];
  cell: number;
  dims: [number, number];
  start: Int32Array;
  order: Int32Array;
  /** Coordinates of `order[k]` at slot k. */
  sx: Float64Array;
  sy: Float64Array;
  sz: Float64Array;
}

/** Cells (per axis) a cell size gives over an extent; at least one. */
const cellsOver = (extent: number, cell: number): number => Math.max(1, Math.floor(extent / cell) + 1);

/** Most cells a grid may have (its `start` array is 4 bytes a cell). */
const MAX_CELLS = 1 << 26;

/**
 * Build the grid. Without `cell`, the size is the largest power-of-two fraction of the longest XY extent
 * that still leaves at least one point per cell on average. A cell size that would need more than 2^26
 * cells is coarsened (queries stay exact, only slower).
 */
export function buildGrid(xyz: Float64Array, cell?: number): PointGrid {
  const n = Math.floor(xyz.length / 3);
  let x0 = Infinity, y0 = Infinity, x1 = -Infinity, y1 = -Infinity;
  for (let i = 0; i < n; i++) {
    const x = xyz[3 * i], y = xyz[3 * i + 1], z = xyz[3 * i + 2];
    if (!Number.isFinite(x) || !Number.isFinite(y) || !Number.isFinite(z)) throw new RangeError(`point ${i} has a non-finite coordinate (${x}, ${y}, ${z})`);
    if (x < x0) x0 = x;
    if (x > x1) x1 = x;
    if (y < y0) y0 = y;
    if (y > y1) y1 = y;
  }
  if (n === 0) x0 = y0 = x1 = y1 = 0;
  const ex = x1 - x0, ey = y1 - y0;
  let c = cell ?? 0;
  if (!(c > 0)) {
    c = Math.max(ex, ey, 1e-9);
    while (cellsOver(ex, c / 2) * cellsOver(ey, c / 2) <= Math.max(n, 1)) c /= 2;
  }
  while (cellsOver(ex, c) * cellsOver(ey, c) > MAX_CELLS) c *= 2;
  const dims: [number, number] = [cellsOver(ex, c), cellsOver(ey, c)];
  const cells = dims[0] * dims[1];
  const start = new Int32Array(cells + 1);
  const key = new Int32Array(n);
  const g: PointGrid = {
    xyz, min: [x0, y0], cell: c, dims, start, order: new Int32Array(n),
    sx: new Float64Array(n), sy: new Float64Array(n), sz: new Float64Array(n),
  };
  for (let i = 0; i < n; i++) {
    const k = cellIndex(g, 0, xyz[3 * i]) + dims[0] * cellIndex(g, 1, xyz[3 * i + 1]);
    key[i] = k;
    start[k + 1]++;
  }
  for (let k = 0; k < cells; k++) start[k + 1] += start[k];
  const fill = start.slice(0, cells);
  for (let i = 0; i < n; i++) g.order[fill[key[i]]++] = i;
  // Sort each column by z, ties by index (insertion sort for the usual handful of points, stable).
  const { order, sz } = g;
  for (let k = 0; k < cells; k++) {
    const a = start[k], b = start[k + 1];
    if (b - a > 32) {
      const part = Array.from(order.subarray(a, b)).sort((p, q) => xyz[3 * p + 2] - xyz[3 * q + 2] || p - q);
      order.set(part, a);
      continue;
    }
    for (let s = a + 1; s < b; s++) {
      const p = order[s], z = xyz[3 * p + 2];
      let t = s - 1;
      while (t >= a && xyz[3 * order[t] + 2] > z) { order[t + 1] = order[t]; t--; }
      order[t + 1] = p;
    }
  }
  for (let s = 0; s < n; s++) {
    const p = order[s];
    g.sx[s] = xyz[3 * p]; g.sy[s] = xyz[3 * p + 1]; sz[s] = xyz[3 * p + 2];
  }
  return g;
}

/** Cell coordinate of a value along axis 0 (x) or 1 (y), clamped into the grid (a query outside it starts at the border). */
export function cellIndex(g: PointGrid, axis: 0 | 1, v: number): number {
  const i = Math.floor((v - g.min[axis]) / g.cell);
  return i < 0 ? 0 : i >= g.dims[axis] ? g.dims[axis] - 1 : i;
}

/** First slot in [a, b) of a z-sorted column whose z is ≥ z. */
export function lowerBound(sz: Float64Array, a: number, b: number, z: number): number {
  while (a < b) {
    const m = (a + b) >>> 1;
    if (sz[m] < z) a = m + 1; else b = m;
  }
  return a;
}

/**
 * Call `visit(slot)` for every point in the box [lo, hi] (inclusive on every axis): its coordinates are
 * `g.sx[slot]`, `g.sy[slot]`, `g.sz[slot]`, its index `g.order[slot]`. The caller does the exact test of a
 * sphere or a cylinder.
 */
export function forEachInBox(g: PointGrid, lo: ArrayLike<number>, hi: ArrayLike<number>, visit: (slot: number) => void): void {
  const nx = g.dims[0];
  const x0 = cellIndex(g, 0, lo[0]), x1 = cellIndex(g, 0, hi[0]);
  const y0 = cellIndex(g, 1, lo[1]), y1 = cellIndex(g, 1, hi[1]);
  const { sx, sy, sz, start } = g;
  const zl = lo[2], zh = hi[2], xl = lo[0], xh = hi[0], yl = lo[1], yh = hi[1];
  for (let y = y0; y <= y1; y++) {
    for (let x = x0; x <= x1; x++) {
      const c = x + nx * y;
      const end = start[c + 1];
      for (let s = lowerBound(sz, start[c], end, zl); s < end && sz[s] <= zh; s++) {
        if (sx[s] >= xl && sx[s] <= xh && sy[s] >= yl && sy[s] <= yh) visit(s);
      }
    }
  }
}

/**
 * Exact nearest neighbour of (x, y, z): rings of cells at growing Chebyshev distance r around the query's
 * cell; after ring r, any unvisited point is at least r·cell away in XY, so the search stops once the best
 * is that close. Within a column (sorted by z) the scan starts at the query's z and walks both ways while
 * dz alone can still beat the best. Ties go to the lower index. Returns the point index (−1 for an empty
 * grid) and writes the squared distance to `out[0]`.
 */
export function nearest(g: PointGrid, x: number, y: number, z: number, out: Float64Array): number {
  const [nx, ny] = g.dims;
  const cx = cellIndex(g, 0, x), cy = cellIndex(g, 1, y);
  const { sx, sy, sz, start, order } = g;
  let best = -1, bestD2 = Infinity;
  const scan = (c: number): void => {
    const a = start[c], b = start[c + 1];
    if (a === b) return;
    const mid = lowerBound(sz, a, b, z);
    for (let s = mid; s < b; s++) {
      const dz = sz[s] - z;
      if (dz * dz > bestD2) break;
      const dx = sx[s] - x, dy = sy[s] - y;
      const d2 = dx * dx + dy * dy + dz * dz;
      if (d2 < bestD2 || (d2 === bestD2 && order[s] < best)) { bestD2 = d2; best = order[s]; }
    }
    for (let s = mid - 1; s >= a; s--) {
      const dz = sz[s] - z;
      if (dz * dz > bestD2) break;
      const dx = sx[s] - x, dy = sy[s] - y;
      const d2 = dx * dx + dy * dy + dz * dz;
      if (d2 < bestD2 || (d2 === bestD2 && order[s] < best)) { bestD2 = d2; best = order[s]; }
    }
  };
  const maxR = Math.max(nx, ny);
  for (let r = 0; r <= maxR; r++) {
    const yl = Math.max(0, cy - r), yh = Math.min(ny - 1, cy + r);
    const xl = Math.max(0, cx - r), xh = Math.min(nx - 1, cx + r);
    for (let j = yl; j <= yh; j++) {
      const shellRow = Math.abs(j - cy) === r;
      if (shellRow) {
        for (let i = xl; i <= xh; i++) scan(i + nx * j);
      } else {
        // Only the shell: inner cells were visited by earlier rings.
        if (cx - r >= 0) scan(cx - r + nx * j);
        if (r > 0 && cx + r < nx) scan(cx + r + nx * j);
      }
    }
    // A hair under r·cell: a point whose cell was rounded one way by floor() must not be missed.
    const reach = r * g.cell * (1 - 1e-9);
    if (best >= 0 && bestD2 <= reach * reach) break;
  }
  out[0] = bestD2;
  return best;
}
