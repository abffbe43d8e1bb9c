/**
 * A uniform 3-D grid over interleaved xyz points (Float64Array, 3 per point), built by counting sort:
 * `order` lists point indices cell by cell, `start[c]..start[c+1]` is cell c's slice. Why a grid and
 * not a kd-tree: change detection queries fixed radii (normal scale, cylinder) at a few thousand cores,
 * and a grid answers those with no per-query allocation and no recursion.
 */
export interface PointGrid {
  xyz: Float64Array;
  min: [number, number, number];
  cell: number;
  dims: [number, number, number];
  start: Int32Array;
  order: Int32Array;
}

/** Cells (per axis) a cell size gives over an extent; at least one. */
const cellsOver = (extent: number, cell: number): number => Math.max(1, Math.floor(extent / cell) + 1);

/**
 * Build the grid. Without `cell`, the size is the largest power-of-two fraction of the longest extent that
 * still leaves about one cell per point — flat (airborne) data then gets a 2-D-like grid on its own.
 */
export function buildGrid(xyz: Float64Array, cell?: number): PointGrid {
  const n = Math.floor(xyz.length / 3);
  const min: [number, number, number] = [Infinity, Infinity, Infinity];
  const max: [number, number, number] = [-Infinity, -Infinity, -Infinity];
  for (let i = 0; i < n; i++) {
    for (let a = 0; a < 3; a++) {
      const v = xyz[3 * i + a];
      if (!Number.isFinite(v)) throw new RangeError(`point ${i} has a non-finite coordinate (${v})`);
      if (v < min[a]) min[a] = v;
      if (v > max[a]) max[a] = v;
    }
  }
  if (n === 0) { min.fill(0); max.fill(0); }
  const ext = [max[0] - min[0], max[1] - min[1], max[2] - min[2]];
  let c = cell ?? 0;
  if (!(c > 0)) {
    c = Math.max(ext[0], ext[1], ext[2], 1e-9);
    while (cellsOver(ext[0], c / 2) * cellsOver(ext[1], c / 2) * cellsOver(ext[2], c / 2) <= Math.max(n, 1)) c /= 2;
  }
  const dims: [number, number, number] = [cellsOver(ext[0], c), cellsOver(ext[1], c), cellsOver(ext[2], c)];
  const cells = dims[0] * dims[1] * dims[2];
  if (cells > 1 << 26) throw new RangeError(`grid of ${cells} cells (cell size ${c}) is too fine for these bounds`);
  const start = new Int32Array(cells + 1);
  const key = new Int32Array(n);
  const g: PointGrid = { xyz, min, cell: c, dims, start, order: new Int32Array(n) };
  for (let i = 0; i < n; i++) {
    const k = cellIndex(g, 0, xyz[3 * i]) + dims[0] * (cellIndex(g, 1, xyz[3 * i + 1]) + dims[1] * cellIndex(g, 2, xyz[3 * i + 2]));
    key[i] = k;
    start[k + 1]++;
  }
  for (let k = 0; k < cells; k++) start[k + 1] += start[k];
  const fill = start.slice(0, cells);
  for (let i = 0; i < n; i++) g.order[fill[key[i]]++] = i;
  return g;
}

/** Cell coordinate of a value along an axis, clamped into the grid (a query outside it starts at the border). */
export function cellIndex(g: PointGrid, axis: number, v: number): number {
  const i = Math.floor((v - g.min[axis]) / g.cell);
  return i < 0 ? 0 : i >= g.dims[axis] ? g.dims[axis] - 1 : i;
}

/**
 * Call `visit(i)` for every point whose cell overlaps the box [lo, hi]. The caller does the exact test:
 * the box only bounds a sphere or a cylinder.
 */
export function forEachInBox(g: PointGrid, lo: ArrayLike<number>, hi: ArrayLike<number>, visit: (i: number) => void): void {
  const [nx, ny] = g.dims;
  const x0 = cellIndex(g, 0, lo[0]), x1 = cellIndex(g, 0, hi[0]);
  const y0 = cellIndex(g, 1, lo[1]), y1 = cellIndex(g, 1, hi[1]);
  const z0 = cellIndex(g, 2, lo[2]), z1 = cellIndex(g, 2, hi[2]);
  for (let z = z0; z <= z1; z++) {
    for (let y = y0; y <= y1; y++) {
      const row = nx * (y + ny * z);
      for (let k = g.start[row + x0], end = g.start[row + x1 + 1]; k < end; k++) visit(g.order[k]);
    }
  }
}

/**
 * Exact nearest neighbour of (x, y, z): rings of cells at growing Chebyshev distance r around the query's
 * cell; after ring r, any unvisited point is at least r·cell away, so the search stops once the best is
 * that close. Returns the point index (−1 for an empty grid) and writes the squared distance to `out[0]`.
 */
export function nearest(g: PointGrid, x: number, y: number, z: number, out: Float64Array): number {
  const [nx, ny, nz] = g.dims;
  const cx = cellIndex(g, 0, x), cy = cellIndex(g, 1, y), cz = cellIndex(g, 2, z);
  const xyz = g.xyz;
  let best = -1, bestD2 = Infinity;
  const maxR = Math.max(nx, ny, nz);
  for (let r = 0; r <= maxR; r++) {
    const zl = Math.max(0, cz - r), zh = Math.min(nz - 1, cz + r);
    const yl = Math.max(0, cy - r), yh = Math.min(ny - 1, cy + r);
    const xl = Math.max(0, cx - r), xh = Math.min(nx - 1, cx + r);
    for (let k = zl; k <= zh; k++) {
      for (let j = yl; j <= yh; j++) {
        const shellRow = Math.abs(k - cz) === r || Math.abs(j - cy) === r;
        for (let i = xl; i <= xh; i++) {
          // Only the shell: inner cells were visited by earlier rings.
          if (!shellRow && Math.abs(i - cx) !== r) { i = Math.max(i, cx + r - 1); continue; }
          const c = i + nx * (j + ny * k);
          for (let s = g.start[c], e = g.start[c + 1]; s < e; s++) {
            const p = g.order[s];
            const dx = xyz[3 * p] - x, dy = xyz[3 * p + 1] - y, dz = xyz[3 * p + 2] - z;
            const d2 = dx * dx + dy * dy + dz * dz;
            if (d2 < bestD2 || (d2 === bestD2 && p < best)) { bestD2 = d2; best = p; }
          }
        }
      }
    }
    // A hair under r·cell: a point whose cell was rounded one way by floor() must not be missed.
    const reach = r * g.cell * (1 - 1e-9);
    if (best >= 0 && bestD2 <= reach * reach) break;
  }
  out[0] = bestD2;
  return best;
}
