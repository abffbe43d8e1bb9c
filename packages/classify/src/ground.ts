/**
 * Ground filter: SMRF (Pingel, Clarke & McBride 2013) on one global raster in metres, with two additions
 * that let one configuration serve steep, rural and urban sites alike (design and figures: ../README.md).
 *
 *  1. Minimum surface: the lowest point of each cell (order-independent), empty cells inpainted.
 *  2. Low outliers: cells more than 5 m (slope 5 at radius 1) below their neighbourhood (SMRF / PDAL) —
 *     unless vegetation or slope fills the height between (new, releaseUnderCover): then the cell is
 *     ground seen through a gap in the canopy, not a point below a solid surface.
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
 * Only step 1 sees every point, and step 6 needs a point's own coordinates and the DEM and tolerance
 * rasters: GroundRaster / GroundSurface run it as a stream (memory = the raster), groundFilter on arrays.
 *
 * Everything is computed in metres (the caller gives metres per coordinate unit, horizontal and vertical
 * separately), so a tile in US feet gets the same 1 m cells and thresholds as a metric one.
 */
import { type GridSpec, MASK_UNIT, PiecedSurface, SparseCells, activeCells, maskRuns, coarseningFactor, inpaint, openings, planPieces, slopeOf, within } from './raster.ts';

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
  /**
   * Finest cell size (m). 1 m, SMRF's choice: finer than building walls are apart, coarse enough for ~1 pt/m².
   * Much sparser data (point spacing over 8 cells) get a power-of-two multiple of it (`coarseningFactor`).
   */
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

type GroundParameters = { -readonly [K in keyof typeof GROUND_DEFAULTS]: number };

export const GROUND_DEFAULTS = {
  cell: 1, window: 18, slope: 0.15, hardSlope: 0.4, hardFraction: 0.2, rescueRadius: 2, threshold: 0.5, scalar: 1.25,
} as const;

/**
 * Peak bytes per raster cell of GroundRaster + GroundSurface: during the openings the cell minima, the
 * opened grid and its three scratch grids, the 2 m opening (Float64 each) and three flag bytes. The
 * replay then holds the DEM and the tolerance (16 B per cell).
 */
export const GROUND_BYTES_PER_CELL = 6 * 8 + 3;

/** SMRF's low-outlier test: a cell more than 5 m below its 3 × 3 neighbourhood (slope 5 at radius 1, 1 m cells). */
const LOW_SLOPE = 5;
/**
 * Cover test of low candidates (releaseUnderCover): within 2 m (the 5 × 5 cells around the 3 × 3 test), at
 * least 4 of the 24 neighbours (one in six: a few stems or shrubs, not one stray wall point) with their
 * lowest point more than 1 m (twice the ground threshold) clear of both the candidate and the level above.
 */
const COVER_RADIUS = 2, COVER_CELLS = 4, COVER_MARGIN = 1;

export interface GroundStats {
  points: number; ground: number;
  /** The cell size used (m): the finest cell, or a multiple of it for sparse data. */
  cell: number;
  /** Raster cells computed (bounding box, less the cells far from every point) and the pieces they were computed in. */
  cells: number; pieces: number;
  /** Peak bytes of the rasters (cell minima, SMRF's grids of the largest piece, the finished surface). */
  rasterBytes: number;
  lowCells: number; objectCells: number; rescuedCells: number;
  /** Low candidates kept in the surface because vegetation or slope lies between them and the level above. */
  coveredCells: number;
}

export interface GroundResult {
  /** 1 = ground, 0 = not (excluded points are 0). */
  ground: Uint8Array;
  /** The raster, in metres (x0, y0 are real coordinates × unitXY); 0 × 0 when it was computed in tiles (`stats.pieces` > 1). */
  grid: GridSpec;
  /** The bare-earth DEM the points were tested against (metres), on `grid`. */
  surface: Float64Array;
  stats: GroundStats;
}

/** Classifies ground points. Deterministic and independent of point order. */
export function groundFilter(c: Coordinates, opts: GroundOptions = {}): GroundResult {
  const raster = new GroundRaster(opts);
  raster.add(c, opts.exclude);
  const s = raster.surface();
  const ground = s.classify(c, opts.exclude);
  return { ground, grid: s.grid, surface: s.dem, stats: s.stats };
}

/**
 * The streaming form of groundFilter (which is built from it, so both give the same result): `add` the
 * points in any batches and order — only each cell's lowest point is kept, in a sparse raster that grows
 * where points land — then `surface()` runs SMRF on the raster, and the surface's `classify` tests any
 * batch of the same points. Memory is the raster's, whatever the number of points.
 */
export class GroundRaster {
  private readonly o: GroundParameters;
  readonly unitXY: number;
  readonly unitZ: number;
  private readonly cells: SparseCells;
  private points = 0;

  constructor(opts: GroundOptions = {}) {
    this.o = { ...GROUND_DEFAULTS, ...definedOnly(opts) };
    const { cell, window } = this.o;
    if (!(cell > 0) || !(window >= cell)) throw new RangeError(`cell (${cell}) must be positive and window (${window}) at least one cell`);
    this.unitXY = opts.unitXY ?? 1;
    this.unitZ = opts.unitZ ?? this.unitXY;
    if (!(this.unitXY > 0) || !(this.unitZ > 0)) throw new RangeError(`unit sizes must be positive (unitXY ${this.unitXY}, unitZ ${this.unitZ})`);
    this.cells = new SparseCells(cell, 1, [NaN]);
  }

  /** Adds a batch of points; those with a non-zero `exclude` (noise, water) stay out of the surface. */
  add(c: Coordinates, exclude?: Uint8Array): void {
    const n = checkBatch(c, exclude);
    const mx = metric(c, 0, this.unitXY), my = metric(c, 1, this.unitXY), mz = metric(c, 2, this.unitZ);
    const cells = this.cells;
    this.points += n;
    for (let i = 0; i < n; i++) {
      if (exclude && exclude[i]) continue;
      const x = mx(c.x[i]), y = my(c.y[i]), z = mz(c.z[i]);
      if (!(Number.isFinite(x) && Number.isFinite(y) && Number.isFinite(z))) throw new RangeError(`point ${i} has a non-finite coordinate`);
      const k = cells.slot(x, y);
      const b = cells.block;
      if (!(b[k] <= z)) b[k] = z;
    }
  }

  /** Bytes the raster holds now (before `surface`). */
  get bytes(): number {
    return this.cells.bytes;
  }

  /**
   * SMRF on the collected cell minima (the raster is released). Sparse data is first coarsened (the factor
   * comes from the set of occupied cells, so from the points, not their order); cells far from every point
   * (voids, the empty corners of a strip's box) are left out; an extent of more than ONE_PIECE_CELLS cells
   * is computed tile by tile.
   */
  surface(): GroundSurface {
    const o = this.o;
    const factor = coarseningFactor(this.cells.medianSetCells(0));
    const cells = factor > 1 ? this.cells.coarsen(factor, ['min']) : this.cells;
    if (cells !== this.cells) this.cells.release();
    const cell = cells.cell;
    // Cells within the opening's reach (erosion + dilation: twice the window) of a point stay in.
    const margin = Math.max(1, Math.ceil((2 * o.window) / (cell * MASK_UNIT)));
    const { pieces, tiled } = planPieces(cells, Math.ceil((2 * o.window) / cell) + (margin + 1) * MASK_UNIT);
    const out = new PiecedSurface(cell, tiled);
    const counts = { cells: 0, lowCells: 0, objectCells: 0, rescuedCells: 0, coveredCells: 0 };
    let peak = 0;
    const blockBytes = tiled ? cells.bytes : 0;
    for (const p of pieces) {
      const { grid, layers: [zmin] } = cells.window(p.window);
      if (!tiled) cells.release();
      const act = activeCells(grid, (k) => zmin[k] === zmin[k], margin);
      const r = smrf(zmin, grid, o, act);
      // Counts over the core only: a tile's halo is another tile's core.
      const c = within(grid, p.core);
      for (let j = c.j0; j <= c.j1; j++) {
        for (let i = c.i0; i <= c.i1; i++) {
          const k = j * grid.nx + i;
          if (act && !act[k]) continue;
          const f = r.flags[k];
          counts.cells++;
          counts.lowCells += f & LOW;
          counts.objectCells += (f & OBJECT) >> 1;
          counts.rescuedCells += (f & RESCUED) >> 2;
          counts.coveredCells += (f & COVERED) >> 3;
        }
      }
      out.add(p, grid, [r.dem, r.tolerance], act);
      peak = Math.max(peak, blockBytes + grid.nx * grid.ny * GROUND_BYTES_PER_CELL + (tiled ? out.bytes : 0));
    }
    cells.release();
    const stats: GroundStats = { points: this.points, ground: 0, cell, pieces: pieces.length, rasterBytes: peak, ...counts };
    return new GroundSurface(out, stats, this.unitXY, this.unitZ);
  }
}

/** A bare-earth DEM and the tolerance of each cell: what a point needs to be called ground. */
export class GroundSurface {
  /** The grid of the raster (a 0 × 0 grid when it was computed in tiles: see `pieces`). */
  readonly grid: GridSpec;
  /** DEM (metres) on `grid`, gap-free near the points. */
  readonly dem: Float64Array;
  /** Largest |z − DEM| of a ground point per cell of `grid`: threshold + scalar · slope (metres). */
  readonly tolerance: Float64Array;

  constructor(
    /** The DEM and tolerance layers, piece by piece. */
    readonly pieces: PiecedSurface,
    /** Counts of the run; `ground` grows with each `classify`. */
    readonly stats: GroundStats,
    private readonly unitXY: number,
    private readonly unitZ: number,
  ) {
    const one = pieces.single;
    this.grid = one?.grid ?? { x0: 0, y0: 0, cell: pieces.cell, nx: 0, ny: 0 };
    [this.dem, this.tolerance] = one?.layers ?? [new Float64Array(0), new Float64Array(0)];
  }

  /** 1 for the ground points of the batch, 0 for the others and for excluded points. */
  classify(c: Coordinates, exclude?: Uint8Array): Uint8Array {
    const n = checkBatch(c, exclude);
    const out = new Uint8Array(n);
    if (this.pieces.pieces === 0) return out;
    const mx = metric(c, 0, this.unitXY), my = metric(c, 1, this.unitXY), mz = metric(c, 2, this.unitZ);
    const s = this.pieces;
    let ng = 0;
    for (let i = 0; i < n; i++) {
      if (exclude && exclude[i]) continue;
      const x = mx(c.x[i]), y = my(c.y[i]);
      // (NaN, outside every piece: not ground.)
      if (Math.abs(mz(c.z[i]) - s.bilinear(0, x, y)) <= s.cellValue(1, x, y)) { out[i] = 1; ng++; }
    }
    this.stats.ground += ng;
    return out;
  }
}

/** Bits of smrf's per-cell flags. */
const LOW = 1, OBJECT = 2, RESCUED = 4, COVERED = 8;

/**
 * Steps 2–5 of the header on a grid of cell minima (consumed): the DEM, the per-cell tolerance and flags
 * (LOW, OBJECT, RESCUED, COVERED). With a mask only the active cells are computed (the others are NaN).
 */
function smrf(zmin: Float64Array, g: GridSpec, o: GroundParameters, act: Uint8Array | null) {
  const { nx, ny, cell } = g;
  const N = nx * ny;
  if (N === 0) return { dem: zmin, tolerance: new Float64Array(0), flags: new Uint8Array(0) };

  // 2. Low outliers: the progressive test on the negated (filled) surface, radius 1; then the cover test.
  const mask = act ? maskRuns(act, nx, ny) : null;
  const neg = inpaint(Float64Array.from(zmin), nx, ny, undefined, act);
  for (let k = 0; k < N; k++) neg[k] = -neg[k];
  const low = new Uint8Array(N);
  let closing: Float64Array | null = null; // the negated 3 × 3 closing: the level each cell was compared with
  openings(neg, nx, ny, 1, (r, prev, cur) => {
    const th = LOW_SLOPE * r * cell;
    for (let k = 0; k < N; k++) if (prev[k] - cur[k] > th) low[k] = 1;
    closing = cur;
  }, true, mask);
  const released = releaseUnderCover(low, zmin, closing as Float64Array | null, nx, ny, cell);

  // 3. Progressive opening of the surface without low cells; soft and hard tests from the same openings.
  const z1 = Float64Array.from(zmin);
  for (let k = 0; k < N; k++) if (low[k]) z1[k] = NaN;
  inpaint(z1, nx, ny, undefined, act);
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
  }, true, mask);

  // 4. Terrain rescue.
  const obj = Uint8Array.from(soft);
  if (rescue) rescueTerrain(obj, hard, nx, ny, o.hardFraction);

  // 5. Provisional DEM.
  const dem = Float64Array.from(zmin);
  for (let k = 0; k < N; k++) if (low[k] || obj[k]) dem[k] = NaN;
  inpaint(dem, nx, ny, undefined, act);
  const open2 = small as Float64Array | null;
  for (let k = 0; k < N; k++) {
    if (open2 && soft[k] && !obj[k] && open2[k] < dem[k]) dem[k] = open2[k];
    if (obj[k] && !low[k] && zmin[k] < dem[k]) dem[k] = zmin[k];
  }

  // 6. The tolerance of the point test: SMRF's threshold plus the scalar times the DEM slope.
  const tolerance = slopeOf(dem, nx, ny, cell);
  for (let k = 0; k < N; k++) tolerance[k] = o.threshold + o.scalar * tolerance[k];
  const flags = new Uint8Array(N);
  for (let k = 0; k < N; k++) flags[k] = low[k] * LOW + obj[k] * OBJECT + (soft[k] & (obj[k] ^ 1)) * RESCUED;
  for (const k of released) flags[k] |= COVERED;
  return { dem, tolerance, flags };
}

/**
 * A deep cell is a low outlier only when nothing stands between it and the level it was compared with:
 * below a solid surface (ground, roof) no point can lie, but under vegetation stems, understorey and lower
 * branches do, and so does the ground of a steep slope. A low candidate is released (stays in the surface)
 * when at least COVER_CELLS of the cells within COVER_RADIUS m have their lowest point in that open band,
 * more than COVER_MARGIN m above the candidate and below the compared level, and are not low candidates
 * themselves: deep points (multipath clusters, mirror images below glass) cannot vouch for each other, and
 * a lower terrace next to a deep point is no cover either. What is released is ground seen through a
 * gap in a canopy, which SMRF's low-noise step (PDAL's too) would otherwise drop — and with it the ground
 * under a whole forest, where every ground hit is a pit among canopy cells. Returns the cells released.
 */
export function releaseUnderCover(low: Uint8Array, zmin: Float64Array, negClosing: Float64Array | null, nx: number, ny: number, cell: number): number[] {
  if (!negClosing) return [];
  const R = Math.max(1, Math.round(COVER_RADIUS / cell));
  const release: number[] = [];
  for (let k = 0; k < nx * ny; k++) {
    if (!low[k] || zmin[k] !== zmin[k]) continue;
    const i = k % nx, j = (k - i) / nx;
    const lo = zmin[k] + COVER_MARGIN, hi = -negClosing[k] - COVER_MARGIN;
    let between = 0;
    for (let jj = Math.max(0, j - R); jj <= Math.min(ny - 1, j + R); jj++) {
      for (let ii = Math.max(0, i - R); ii <= Math.min(nx - 1, i + R); ii++) {
        const l = jj * nx + ii, v = zmin[l];
        if (!low[l] && v > lo && v < hi) between++;
      }
    }
    if (between >= COVER_CELLS) release.push(k);
  }
  // Decided on the flags as found, then applied: the result does not depend on the scan order.
  for (const k of release) low[k] = 0;
  return release;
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

/**
 * Axis `a` of a batch's coordinates in metres: (value · scale + offset) · unit, rounded to the micrometre
 * so that a tile in feet lands on exactly the cells of the same tile in metres.
 */
export function metric(c: Coordinates, a: 0 | 1 | 2, unit: number): (v: number) => number {
  const s = c.scale?.[a] ?? 1, o = c.offset?.[a] ?? 0;
  return (v) => Math.round((v * s + o) * unit * 1e6) / 1e6;
}

/** The batch's length, after checking that its arrays agree. */
export function checkBatch(c: Coordinates, flags?: Uint8Array, name = 'exclude'): number {
  const n = c.x.length;
  if (c.y.length !== n || c.z.length !== n) throw new RangeError(`x, y and z differ in length (${n}, ${c.y.length}, ${c.z.length})`);
  if (flags && flags.length !== n) throw new RangeError(`${name} has ${flags.length} entries for ${n} points`);
  return n;
}

function definedOnly<T extends object>(o: T): Partial<T> {
  const r: Partial<T> = {};
  for (const [k, v] of Object.entries(o)) if (v !== undefined) (r as Record<string, unknown>)[k] = v;
  return r;
}
