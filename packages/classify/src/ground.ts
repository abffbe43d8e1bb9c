/**
 * Ground filter: SMRF (Pingel, Clarke & McBride 2013) on one global raster in metres, with two additions
 * that let one configuration serve steep, rural and urban sites alike (design and figures: ../README.md).
 *
 *  1. Minimum surface: the lowest point of each cell (order-independent), empty cells inpainted.
 *  2. Low outliers: cells more than 5 m (slope 5 at radius 1) below their neighbourhood (SMRF / PDAL).
 *  3. Progressive opening, octagon radius 1 … window/cell: a cell whose surface drops by more than
 *     slope·r·cell when the window grows to r is an object. The openings are computed once and tested
 *     against two slopes: SOFT (0.15, SMRF's default: catches buildings, cars, shrubs — and also the tops
 *     of ridges and embankments) and HARD (0.4: only objects that rise more steeply than terrain does).
 *  4. Terrain rescue (new): an 8-connected region of soft cells of which fewer than 20 % are hard cells
 *     rises without walls — a ridge, an embankment, a hill top cut by the opening — and is given back
 *     to the ground. Buildings and tall crowns are mostly hard cells and stay objects. On a rescued
 *     region the surface is the opening of radius 2 m (not the minimum surface itself): it keeps the
 *     landform but still removes what stands on it (shrubs, cars up to ~4 m across).
 *  5. Provisional DEM: the minimum surface without low and object cells, inpainted (harmonic), and never
 *     above a cell's own minimum (an object cannot lie below the ground: that cell was mis-flagged).
 *  6. Points: ground when |z − DEM| ≤ threshold + scalar · slope(DEM) (SMRF's 0.5 m and 1.25).
 *
 * Everything is computed in metres (the caller gives metres per coordinate unit, horizontal and vertical
 * separately), so a tile in US feet gets the same 1 m cells and thresholds as a metric one.
 */
import { type GridSpec, bilinear, inpaint, openings, slopeOf } from './raster.ts';

export type CoordArray = Float64Array | Float32Array | Int32Array;

/** Point coordinates as typed arrays: real = value · scale + offset per axis (default 1 and 0). */
export interface Coordinates {
  x: CoordArray;
  y: CoordArray;
  z: CoordArray;
  scale?: readonly [number, number, number];
  offset?: readonly [number, number, number];
}

/** Every length is in metres, whatever the coordinate units. */
export interface GroundOptions {
  /** Metres per horizontal coordinate unit (1 for metres, 1200/3937 for US survey feet). */
  unitXY?: number;
  /** Metres per vertical coordinate unit (default: unitXY). */
  unitZ?: number;
  /** Points (non-zero) left out of the surface and never ground: noise, water. */
  exclude?: Uint8Array;
  /** Cell size (m). 1 m, SMRF's choice: finer than building walls are apart, coarse enough for ~1 pt/m². */
  cell?: number;
  /** Largest window radius (m): half the width of the largest building the filter must remove. */
  window?: number;
  /** Soft slope (rise over run) of the progressive test. */
  slope?: number;
  /** Hard slope: regions without enough cells this steep are terrain (0 or ≤ slope turns the rescue off). */
  hardSlope?: number;
  /** Least fraction of hard cells that keeps a soft region an object. */
  hardFraction?: number;
  /** Radius (m) of the opening that stands for the surface on rescued regions. */
  rescueRadius?: number;
  /** Elevation threshold (m) of the final point test. */
  threshold?: number;
  /** Multiplies the DEM slope in the final point test (m per unit slope). */
  scalar?: number;
}

export const GROUND_DEFAULTS = {
  cell: 1, window: 18, slope: 0.15, hardSlope: 0.4, hardFraction: 0.2, rescueRadius: 2, threshold: 0.5, scalar: 1.25,
} as const;

/** SMRF's low-outlier test: a cell more than 5 m below its 3 × 3 neighbourhood (slope 5 at radius 1, 1 m cells). */
const LOW_SLOPE = 5;

export interface GroundResult {
  /** 1 = ground, 0 = not (excluded points are 0). */
  ground: Uint8Array;
  /** The raster, in metres (x0, y0 are real coordinates × unitXY). */
  grid: GridSpec;
  /** The bare-earth DEM the points were tested against (metres). */
  surface: Float64Array;
  stats: { points: number; ground: number; cells: number; lowCells: number; objectCells: number; rescuedCells: number };
}

/** Classifies ground points. Deterministic and independent of point order. */
export function groundFilter(c: Coordinates, opts: GroundOptions = {}): GroundResult {
  const o = { ...GROUND_DEFAULTS, ...definedOnly(opts) };
  const n = c.x.length;
  if (c.y.length !== n || c.z.length !== n) throw new RangeError(`x, y and z differ in length (${n}, ${c.y.length}, ${c.z.length})`);
  if (opts.exclude && opts.exclude.length !== n) throw new RangeError(`exclude has ${opts.exclude.length} entries for ${n} points`);
  if (!(o.cell > 0) || !(o.window >= o.cell)) throw new RangeError(`cell (${o.cell}) must be positive and window (${o.window}) at least one cell`);
  const ux = opts.unitXY ?? 1, uz = opts.unitZ ?? ux;
  if (!(ux > 0) || !(uz > 0)) throw new RangeError(`unit sizes must be positive (unitXY ${ux}, unitZ ${uz})`);
  const m = toMetres(c, ux, uz, opts.exclude);
  const ground = new Uint8Array(n);
  const cell = o.cell;
  if (m.used === 0) {
    return { ground, grid: { x0: 0, y0: 0, cell, nx: 0, ny: 0 }, surface: new Float64Array(0), stats: { points: n, ground: 0, cells: 0, lowCells: 0, objectCells: 0, rescuedCells: 0 } };
  }
  const g = gridOver(m.xmin, m.ymin, m.xmax, m.ymax, cell);
  const { nx, ny } = g;
  const N = nx * ny;
  const cellOf = new Int32Array(n);
  const zmin = new Float64Array(N).fill(NaN);
  for (let i = 0; i < n; i++) {
    if (opts.exclude && opts.exclude[i]) { cellOf[i] = -1; continue; }
    const k = cellIndex(g, m.X[i], m.Y[i]);
    cellOf[i] = k;
    const v = zmin[k];
    if (!(v <= m.Z[i])) zmin[k] = m.Z[i];
  }

  // 2. Low outliers: the progressive test on the negated (filled) surface, radius 1.
  const neg = inpaint(Float64Array.from(zmin), nx, ny);
  for (let k = 0; k < N; k++) neg[k] = -neg[k];
  const low = new Uint8Array(N);
  openings(neg, nx, ny, 1, (r, prev, cur) => {
    const th = LOW_SLOPE * r * cell;
    for (let k = 0; k < N; k++) if (prev[k] - cur[k] > th) low[k] = 1;
  });

  // 3. Progressive opening of the surface without low cells; soft and hard tests from the same openings.
  const z1 = Float64Array.from(zmin);
  for (let k = 0; k < N; k++) if (low[k]) z1[k] = NaN;
  inpaint(z1, nx, ny);
  const soft = new Uint8Array(N), hard = new Uint8Array(N);
  const rescue = o.hardSlope > o.slope;
  const rr = Math.max(1, Math.round(o.rescueRadius / cell));
  let small: Float64Array | null = null;
  openings(z1, nx, ny, Math.ceil(o.window / cell), (r, prev, cur) => {
    const ts = o.slope * r * cell, th = o.hardSlope * r * cell;
    for (let k = 0; k < N; k++) {
      const d = prev[k] - cur[k];
      if (d > ts) { soft[k] = 1; if (d > th) hard[k] = 1; }
    }
    if (r === rr) small = Float64Array.from(cur);
  });

  // 4. Terrain rescue.
  const obj = Uint8Array.from(soft);
  const rescued = rescue ? rescueTerrain(obj, hard, nx, ny, o.hardFraction) : 0;

  // 5. Provisional DEM.
  const dem = Float64Array.from(zmin);
  for (let k = 0; k < N; k++) if (low[k] || obj[k]) dem[k] = NaN;
  inpaint(dem, nx, ny);
  const open2 = small as Float64Array | null;
  for (let k = 0; k < N; k++) {
    if (open2 && soft[k] && !obj[k] && open2[k] < dem[k]) dem[k] = open2[k];
    if (obj[k] && !low[k] && zmin[k] < dem[k]) dem[k] = zmin[k];
  }

  // 6. Points against the DEM.
  const gs = slopeOf(dem, nx, ny, cell);
  let ng = 0, nobj = 0, nlow = 0;
  for (let k = 0; k < N; k++) { nobj += obj[k]; nlow += low[k]; }
  for (let i = 0; i < n; i++) {
    const k = cellOf[i];
    if (k < 0) continue;
    if (Math.abs(m.Z[i] - bilinear(g, dem, m.X[i], m.Y[i])) <= o.threshold + o.scalar * gs[k]) { ground[i] = 1; ng++; }
  }
  return { ground, grid: g, surface: dem, stats: { points: n, ground: ng, cells: N, lowCells: nlow, objectCells: nobj, rescuedCells: rescued } };
}

/**
 * Clears the 8-connected regions of `obj` with fewer than `fraction` of their cells in `hard`; returns
 * how many cells it cleared. Regions are found by a fixed raster scan, so the result is deterministic.
 */
export function rescueTerrain(obj: Uint8Array, hard: Uint8Array, nx: number, ny: number, fraction: number): number {
  const N = nx * ny;
  const seen = new Uint8Array(N);
  const stack = new Int32Array(N);
  const members = new Int32Array(N);
  let cleared = 0;
  for (let s0 = 0; s0 < N; s0++) {
    if (!obj[s0] || seen[s0]) continue;
    let top = 0, nm = 0, nh = 0;
    stack[top++] = s0; seen[s0] = 1;
    while (top) {
      const k = stack[--top];
      members[nm++] = k;
      nh += hard[k];
      const i = k % nx, j = (k - i) / nx;
      for (let jj = Math.max(0, j - 1); jj <= Math.min(ny - 1, j + 1); jj++) {
        for (let ii = Math.max(0, i - 1); ii <= Math.min(nx - 1, i + 1); ii++) {
          const l = jj * nx + ii;
          if (obj[l] && !seen[l]) { seen[l] = 1; stack[top++] = l; }
        }
      }
    }
    if (nh < fraction * nm) {
      for (let t = 0; t < nm; t++) obj[members[t]] = 0;
      cleared += nm;
    }
  }
  return cleared;
}

/** Coordinates in metres and the bounds of the points that take part. */
export function toMetres(c: Coordinates, ux: number, uz: number, exclude?: Uint8Array) {
  const n = c.x.length;
  const [sx, sy, sz] = c.scale ?? [1, 1, 1];
  const [ox, oy, oz] = c.offset ?? [0, 0, 0];
  const X = new Float64Array(n), Y = new Float64Array(n), Z = new Float64Array(n);
  let xmin = Infinity, ymin = Infinity, xmax = -Infinity, ymax = -Infinity, used = 0;
  for (let i = 0; i < n; i++) {
    // Rounded to the micrometre, so that a tile in feet lands on exactly the cells of the same tile in metres.
    const x = Math.round((c.x[i] * sx + ox) * ux * 1e6) / 1e6, y = Math.round((c.y[i] * sy + oy) * ux * 1e6) / 1e6;
    X[i] = x; Y[i] = y; Z[i] = Math.round((c.z[i] * sz + oz) * uz * 1e6) / 1e6;
    if (exclude && exclude[i]) continue;
    if (!(Number.isFinite(x) && Number.isFinite(y) && Number.isFinite(Z[i]))) throw new RangeError(`point ${i} has a non-finite coordinate`);
    used++;
    if (x < xmin) xmin = x;
    if (x > xmax) xmax = x;
    if (y < ymin) ymin = y;
    if (y > ymax) ymax = y;
  }
  return { X, Y, Z, xmin, ymin, xmax, ymax, used };
}

/** The grid of square cells that covers the bounds, anchored at multiples of the cell size (so it does not depend on point order). */
export function gridOver(xmin: number, ymin: number, xmax: number, ymax: number, cell: number): GridSpec {
  const x0 = Math.floor(xmin / cell) * cell, y0 = Math.floor(ymin / cell) * cell;
  const nx = Math.floor((xmax - x0) / cell) + 1, ny = Math.floor((ymax - y0) / cell) + 1;
  if (nx * ny > 2 ** 31 - 1) throw new RangeError(`the data spans ${nx} × ${ny} cells of ${cell} m: too large for one raster (are the units right?)`);
  return { x0, y0, cell, nx, ny };
}

export function cellIndex(g: GridSpec, x: number, y: number): number {
  const i = Math.min(g.nx - 1, Math.max(0, Math.floor((x - g.x0) / g.cell)));
  const j = Math.min(g.ny - 1, Math.max(0, Math.floor((y - g.y0) / g.cell)));
  return j * g.nx + i;
}

function definedOnly<T extends object>(o: T): Partial<T> {
  const r: Partial<T> = {};
  for (const [k, v] of Object.entries(o)) if (v !== undefined) (r as Record<string, unknown>)[k] = v;
  return r;
}
