/**
 * Height above ground from the ground points (class 2) of a cloud.
 *
 * The ground surface is a raster, not a TIN: the mean height of the ground points of each cell (1 m by
 * default), empty cells (under buildings, water, gaps) filled by the same harmonic inpainting the ground
 * filter uses, read bilinearly between cell centres. Why a raster: it is O(n) in time and memory, the
 * mean per cell averages the LiDAR noise (a TIN through every ground point passes through the noise
 * too), and it is exactly order-independent — the heights are summed as integers (0.1 mm steps), so
 * the same points give the same surface in any order, package size or worker count. The 1 m cell is
 * finer than the ground filter's tolerance (0.5 m + slope term), so it follows the terrain the filter
 * accepted; under a building the harmonic fill bridges the ground around it like a TIN would.
 */
import { type Coordinates, checkBatch, metric } from './ground.ts';
import { type GridSpec, SparseCells, bilinear, inpaint } from './raster.ts';

export interface HagOptions {
  /** Metres per horizontal coordinate unit. */
  unitXY?: number;
  /** Metres per vertical coordinate unit (default: unitXY). */
  unitZ?: number;
  /** Cell of the ground raster (m). */
  cell?: number;
}

export const HAG_CELL = 1;

/**
 * Peak bytes per raster cell of HagRaster: the blocks (sum and count, Float64) and the dense grids they are
 * laid out to; the surface then holds 8 B per cell.
 */
export const HAG_BYTES_PER_CELL = 4 * 8;

/** Height quantum of the per-cell sums (m): integer sums are exact, so the mean does not depend on order. */
const QUANTUM = 1e-4;

/**
 * Height above ground of every point, in the vertical coordinate unit (as PDAL's HeightAboveGround), from
 * the points where `isGround` is non-zero. Throws when there is no ground point.
 */
export function heightAboveGround(c: Coordinates, isGround: Uint8Array, opts: HagOptions = {}): { hag: Float32Array; groundPoints: number } {
  checkBatch(c, isGround, 'isGround');
  const r = new HagRaster(opts);
  r.add(c, isGround);
  return { hag: r.surface().heights(c), groundPoints: r.groundPoints };
}

/**
 * The streaming form of heightAboveGround (which is built from it): `add` batches of points with their
 * ground flags — each cell sums its ground heights in a sparse raster that grows where points land —
 * then `surface()` fills the empty cells and `heights` measures any batch against it.
 */
export class HagRaster {
  readonly unitXY: number;
  readonly unitZ: number;
  private readonly cells: SparseCells;
  groundPoints = 0;

  constructor(opts: HagOptions = {}) {
    const ux = opts.unitXY ?? 1, uz = opts.unitZ ?? ux, cell = opts.cell ?? HAG_CELL;
    if (!(ux > 0) || !(uz > 0) || !(cell > 0)) throw new RangeError(`unitXY (${ux}), unitZ (${uz}) and cell (${cell}) must be positive`);
    this.unitXY = ux;
    this.unitZ = uz;
    this.cells = new SparseCells(cell, 2, [0, 0]); // per cell: sum of heights in quanta, count
  }

  /** Adds the ground points (non-zero `isGround`) of a batch. */
  add(c: Coordinates, isGround: Uint8Array): void {
    const n = checkBatch(c, isGround, 'isGround');
    const mx = metric(c, 0, this.unitXY), my = metric(c, 1, this.unitXY), mz = metric(c, 2, this.unitZ);
    const cells = this.cells;
    for (let i = 0; i < n; i++) {
      if (!isGround[i]) continue;
      const x = mx(c.x[i]), y = my(c.y[i]), z = mz(c.z[i]);
      if (!(Number.isFinite(x) && Number.isFinite(y) && Number.isFinite(z))) throw new RangeError(`point ${i} has a non-finite coordinate`);
      const k = cells.slot(x, y);
      cells.block[k] += Math.round(z / QUANTUM);
      cells.block[k + 1]++;
      this.groundPoints++;
    }
  }

  /** The ground surface: mean height per cell, empty cells filled (the raster is released). */
  surface(): HagSurface {
    if (this.groundPoints === 0) throw new RangeError('there are no ground points to measure heights from');
    const { grid, layers: [sum, cnt] } = this.cells.dense();
    const N = grid.nx * grid.ny;
    for (let k = 0; k < N; k++) sum[k] = cnt[k] ? (sum[k] / cnt[k]) * QUANTUM : NaN;
    return new HagSurface(grid, inpaint(sum, grid.nx, grid.ny), this.unitXY, this.unitZ);
  }
}

export class HagSurface {
  constructor(readonly grid: GridSpec, readonly z: Float64Array, private readonly unitXY: number, private readonly unitZ: number) {}

  /** Height of each point of a batch above the surface, in the vertical coordinate unit. */
  heights(c: Coordinates): Float32Array {
    const n = checkBatch(c);
    const mx = metric(c, 0, this.unitXY), my = metric(c, 1, this.unitXY), mz = metric(c, 2, this.unitZ);
    const hag = new Float32Array(n), uz = this.unitZ;
    for (let i = 0; i < n; i++) hag[i] = (mz(c.z[i]) - bilinear(this.grid, this.z, mx(c.x[i]), my(c.y[i]))) / uz;
    return hag;
  }
}
