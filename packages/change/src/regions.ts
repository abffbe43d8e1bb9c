/**
 * Change regions: connected areas of significant change, sign by sign, from per-point M3C2 results.
 *
 * The points are binned into a square raster. A cell takes the result of its highest point that has a
 * distance (the surface an airborne sensor sees from above, as a DSM would: over felled trees the canopy,
 * not the ground returns under it; noise points far above have no neighbours, hence no distance, and are
 * passed over). A cell is positive / negative when that point's change is significant with that sign.
 * Cells of one sign that share an edge (4-connectivity) form a region; regions smaller than `minCells`
 * are dropped as speckle. Each region gets its outline (polygon rings along the cell edges: exterior
 * counter-clockwise, holes clockwise, RFC 7946), its area, and the volume between the epochs
 * (Σ distance × cell area over its cells; a distance along a tilted normal counts as it is).
 */

import { xyBounds } from './bounds.ts';

export interface RegionOptions {
  /** Raster cell size (coordinate units). */
  cell: number;
  /** Fewest cells of a region (default 9). */
  minCells?: number;
  /** Added to the output coordinates (points are relative to it). */
  origin?: [number, number, number];
}

export interface ChangeRegion {
  /** 1, 2, … in order of decreasing area (ties: lower first cell). */
  id: number;
  /** +1 surface rose, −1 surface fell. */
  sign: 1 | -1;
  cells: number;
  /** Area in coordinate units² (cells × cell²). */
  area: number;
  /** Σ max(d, 0)·cell² and Σ max(−d, 0)·cell² over the region's cells (units² × distance units). */
  volumeGained: number;
  volumeLost: number;
  /** Mean and extreme of the cells' distances. */
  meanDistance: number;
  maxAbsDistance: number;
  /** Points of the region (significant with its sign, in its cells). */
  points: number;
  bbox: [number, number, number, number];
  /** Polygons (exterior ring first, then holes), closed rings of [x, y] in real coordinates. */
  polygons: [number, number][][][];
}

export interface RegionsResult {
  regions: ChangeRegion[];
  /** Per point: region id, 0 when the point is in no region. */
  regionOf: Int32Array;
  raster: { x0: number; y0: number; cell: number; nx: number; ny: number };
}

const MAX_CELLS = 1 << 26;

/**
 * Regions of points `xyz` (interleaved, relative to `origin`) with per-point `distance` (NaN: none) and
 * `significant` (0/1).
 */
export function changeRegions(xyz: Float64Array, distance: ArrayLike<number>, significant: ArrayLike<number>, opts: RegionOptions): RegionsResult {
  const n = Math.floor(xyz.length / 3);
  const minCells = opts.minCells ?? 9;
  const [ox, oy] = opts.origin ?? [0, 0, 0];
  let [x0, y0, x1, y1] = xyBounds(xyz);
  if (!n) x0 = y0 = x1 = y1 = 0;
  let cell = opts.cell;
  if (!(cell > 0)) throw new RangeError(`region cell size must be positive (got ${cell})`);
  const dimsFor = (c: number) => [Math.floor((x1 - x0) / c) + 1, Math.floor((y1 - y0) / c) + 1];
  // A raster too fine for the extent is coarsened: regions stay right, outlines get coarser.
  while (dimsFor(cell)[0] * dimsFor(cell)[1] > MAX_CELLS) cell *= 2;
  const [nx, ny] = dimsFor(cell);
  const cellOf = new Int32Array(n);
  // Per cell: the highest point with a distance.
  const top = new Int32Array(nx * ny).fill(-1);
  for (let i = 0; i < n; i++) {
    const c = Math.floor((xyz[3 * i] - x0) / cell) + nx * Math.floor((xyz[3 * i + 1] - y0) / cell);
    cellOf[i] = c;
    if (!Number.isFinite(distance[i])) continue;
    const t = top[c];
    if (t < 0 || xyz[3 * i + 2] > xyz[3 * t + 2]) top[c] = i;
  }
  // Cell sign: +1 / −1 significant, 0 otherwise.
  const sign = new Int8Array(nx * ny);
  for (let c = 0; c < top.length; c++) {
    const t = top[c];
    if (t >= 0 && significant[t]) sign[c] = distance[t] > 0 ? 1 : -1;
  }
  // Connected components (4-connectivity) of equal sign, by an explicit stack.
  const label = new Int32Array(nx * ny);
  const comps: { sign: 1 | -1; cells: number[] }[] = [];
  const stack: number[] = [];
  for (let c = 0; c < sign.length; c++) {
    if (!sign[c] || label[c]) continue;
    const s = sign[c];
    const id = comps.length + 1;
    const cells: number[] = [];
    label[c] = id;
    stack.push(c);
    while (stack.length) {
      const k = stack.pop()!;
      cells.push(k);
      const i = k % nx, j = (k - i) / nx;
      if (i > 0 && sign[k - 1] === s && !label[k - 1]) { label[k - 1] = id; stack.push(k - 1); }
      if (i < nx - 1 && sign[k + 1] === s && !label[k + 1]) { label[k + 1] = id; stack.push(k + 1); }
      if (j > 0 && sign[k - nx] === s && !label[k - nx]) { label[k - nx] = id; stack.push(k - nx); }
      if (j < ny - 1 && sign[k + nx] === s && !label[k + nx]) { label[k + nx] = id; stack.push(k + nx); }
    }
    cells.sort((a, b) => a - b);
    comps.push({ sign: s as 1 | -1, cells });
  }
  // Keep the big enough ones; ids by decreasing area, ties by first cell (the raster order).
  const kept = comps.map((c, k) => ({ ...c, label: k + 1 })).filter((c) => c.cells.length >= minCells)
    .sort((a, b) => b.cells.length - a.cells.length || a.cells[0] - b.cells[0]);
  const finalId = new Int32Array(comps.length + 1);
  kept.forEach((c, k) => { finalId[c.label] = k + 1; });
  const regionOf = new Int32Array(n);
  const pointCount = new Float64Array(kept.length + 1);
  for (let i = 0; i < n; i++) {
    const r = finalId[label[cellOf[i]]];
    if (r && significant[i] && Math.sign(distance[i]) === kept[r - 1].sign) { regionOf[i] = r; pointCount[r]++; }
  }
  const ca = cell * cell;
  const regions: ChangeRegion[] = kept.map((c, k) => {
    let gained = 0, lost = 0, sum = 0, maxAbs = 0;
    let bi0 = Infinity, bj0 = Infinity, bi1 = -Infinity, bj1 = -Infinity;
    for (const cc of c.cells) {
      const d = distance[top[cc]];
      if (d > 0) gained += d * ca; else lost -= d * ca;
      sum += d;
      maxAbs = Math.max(maxAbs, Math.abs(d));
      const i = cc % nx, j = (cc - i) / nx;
      bi0 = Math.min(bi0, i); bi1 = Math.max(bi1, i); bj0 = Math.min(bj0, j); bj1 = Math.max(bj1, j);
    }
    const X = (i: number) => ox + x0 + i * cell, Y = (j: number) => oy + y0 + j * cell;
    return {
      id: k + 1, sign: c.sign, cells: c.cells.length, area: c.cells.length * ca,
      volumeGained: gained, volumeLost: lost, meanDistance: sum / c.cells.length, maxAbsDistance: maxAbs,
      points: pointCount[k + 1],
      bbox: [X(bi0), Y(bj0), X(bi1 + 1), Y(bj1 + 1)],
      polygons: outline(label, c.label, c.cells, nx, ny).map((poly) => poly.map((ring) => ring.map(([i, j]) => [X(i), Y(j)] as [number, number]))),
    };
  });
  return { regions, regionOf, raster: { x0: ox + x0, y0: oy + y0, cell, nx, ny } };
}

// Directions of boundary edges: 0 +x, 1 +y, 2 −x, 3 −y.
const DX = [1, 0, -1, 0], DY = [0, 1, 0, -1];

/**
 * Outline of the cells labelled `id`: boundary edges with the region on their left, linked into rings.
 * At a vertex where two cells of the region meet only diagonally the ring turns left (stays with the cell
 * it came along), so rings never cross; they may touch at such a vertex, as simple features allow.
 * Returns polygons of vertex grid coordinates: counter-clockwise exterior, then its clockwise holes.
 */
function outline(label: Int32Array, id: number, cells: number[], nx: number, ny: number): [number, number][][][] {
  const inR = (i: number, j: number) => i >= 0 && j >= 0 && i < nx && j < ny && label[i + nx * j] === id;
  const W = nx + 1;
  // Outgoing edge directions per vertex (at most two).
  const out = new Map<number, number[]>();
  const add = (i: number, j: number, d: number) => {
    const v = i + W * j;
    const e = out.get(v);
    if (e) e.push(d); else out.set(v, [d]);
  };
  for (const c of cells) {
    const i = c % nx, j = (c - i) / nx;
    if (!inR(i, j - 1)) add(i, j, 0);
    if (!inR(i + 1, j)) add(i + 1, j, 1);
    if (!inR(i, j + 1)) add(i + 1, j + 1, 2);
    if (!inR(i - 1, j)) add(i, j + 1, 3);
  }
  const rings: [number, number][][] = [];
  // Start at vertices with one outgoing edge (never a diagonal meeting, so a ring never passes its start
  // twice), in increasing order for a deterministic output.
  const starts = [...out.keys()].sort((a, b) => a - b);
  for (const pass of [1, 2]) {
    for (const s of starts) {
      const e = out.get(s)!;
      if (pass === 1 && e.length !== 1) continue;
      while (e.length) {
        let v = s, d = e.shift()!;
        const first = d;
        const ring: [number, number][] = [];
        for (;;) {
          const i = v % W, j = (v - i) / W;
          ring.push([i, j]);
          v = i + DX[d] + W * (j + DY[d]);
          const opts = out.get(v)!;
          // Left, straight, right; the start edge closes the ring.
          const pick = [(d + 1) % 4, d, (d + 3) % 4].find((q) => opts.includes(q) || (v === s && q === first));
          if (pick === undefined || (v === s && pick === first && !opts.includes(pick))) break;
          opts.splice(opts.indexOf(pick), 1);
          d = pick;
        }
        rings.push(simplify(ring));
      }
    }
  }
  const area = (r: [number, number][]) => {
    let a = 0;
    for (let k = 0, m = r.length - 1; k < r.length; m = k++) a += r[m][0] * r[k][1] - r[k][0] * r[m][1];
    return a / 2;
  };
  const outers = rings.filter((r) => area(r) > 0), holes = rings.filter((r) => area(r) < 0);
  const polys = outers.map((r) => [close(r)]);
  for (const h of holes) {
    // A point just right of the hole's first edge lies inside the hole, so inside its exterior ring.
    const [a, b] = [h[0], h[1]];
    const px = (a[0] + b[0]) / 2 + (b[1] - a[1]) * 0.25, py = (a[1] + b[1]) / 2 - (b[0] - a[0]) * 0.25;
    const k = polys.length === 1 ? 0 : polys.findIndex((p) => inside(px, py, p[0]));
    (polys[Math.max(0, k)] ?? polys[0])?.push(close(h));
  }
  return polys;
}

/** Drop the vertices in the middle of straight runs. */
function simplify(r: [number, number][]): [number, number][] {
  const out: [number, number][] = [];
  const m = r.length;
  for (let k = 0; k < m; k++) {
    const p = r[(k + m - 1) % m], q = r[k], s = r[(k + 1) % m];
    if ((q[0] - p[0]) * (s[1] - q[1]) - (q[1] - p[1]) * (s[0] - q[0]) !== 0) out.push(q);
  }
  return out;
}

const close = (r: [number, number][]): [number, number][] => [...r, r[0]];

function inside(x: number, y: number, ring: [number, number][]): boolean {
  let c = false;
  for (let k = 0, m = ring.length - 1; k < ring.length; m = k++) {
    const [xi, yi] = ring[k], [xj, yj] = ring[m];
    if ((yi > y) !== (yj > y) && x < ((xj - xi) * (y - yi)) / (yj - yi) + xi) c = !c;
  }
  return c;
}
