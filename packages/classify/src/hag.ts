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
import { PiecedSurface, SparseCells, activeCells, coarseningFactor, inpaint, planPieces } from './raster.ts';

export interface HagOptions {
  /** Metres per horizontal coordinate unit. */
  unitXY?: number;
  /** Metres per vertical coordinate unit (default: unitXY). */
  unitZ?: number;
  /** Finest cell of the ground raster (m); sparse ground gets a power-of-two multiple (`coarseningFactor`). */
  cell?: number;
}

export const HAG_CELL = 1;

/**
 * Peak bytes per raster cell of HagRaster: the blocks (sum, count and points, Float64) and the dense grids
 * they are laid out to; the surface then holds 8 B per cell.
 */
export const HAG_BYTES_PER_CELL = 6 * 8;

/** Units (MASK_UNIT cells) around the cells with points that the fill covers: the rest is far from every point. */
const HAG_MARGIN = 2;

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
    // Per cell: sum of ground heights in quanta, ground points, all points (which cells must have a surface).
    this.cells = new SparseCells(cell, 3, [0, 0, 0]);
  }

  private sum = 0;

  /** Adds a batch: the ground points (non-zero `isGround`) to the surface, every point to the cells it must cover. */
  add(c: Coordinates, isGround: Uint8Array): void {
    const n = checkBatch(c, isGround, 'isGround');
    const mx = metric(c, 0, this.unitXY), my = metric(c, 1, this.unitXY), mz = metric(c, 2, this.unitZ);
    const cells = this.cells;
    for (let i = 0; i < n; i++) {
      const x = mx(c.x[i]), y = my(c.y[i]);
      if (!(Number.isFinite(x) && Number.isFinite(y))) throw new RangeError(`point ${i} has a non-finite coordinate`);
      const k = cells.slot(x, y);
      cells.block[k + 2] = 1;
      if (!isGround[i]) continue;
      const z = mz(c.z[i]);
      if (!Number.isFinite(z)) throw new RangeError(`point ${i} has a non-finite coordinate`);
      const q = Math.round(z / QUANTUM);
      cells.block[k] += q;
      cells.block[k + 1]++;
      this.sum += q;
      this.groundPoints++;
    }
  }

  /**
   * The ground surface: mean height per cell, empty cells filled (the raster is released). As in the ground
   * filter, sparse ground gets coarser cells, cells far from every point are left out and a large extent is
   * computed tile by tile; a tile without a ground point takes the mean height of all ground points.
   */
  surface(): HagSurface {
    if (this.groundPoints === 0) throw new RangeError('there are no ground points to measure heights from');
    const factor = coarseningFactor(this.cells.medianSetCells(1));
    const cells = factor > 1 ? this.cells.coarsen(factor, ['sum', 'sum', 'sum']) : this.cells;
    if (cells !== this.cells) this.cells.release();
    const { pieces, tiled } = planPieces(cells);
    const out = new PiecedSurface(cells.cell, tiled);
    const blockBytes = tiled ? cells.bytes : 0;
    let peak = 0;
    for (const p of pieces) {
      const { grid, layers: [sum, cnt, pts] } = cells.window(p.window);
      if (!tiled) cells.release();
      const N = grid.nx * grid.ny;
      let any = false;
      for (let k = 0; k < N; k++) { sum[k] = cnt[k] ? (sum[k] / cnt[k]) * QUANTUM : NaN; if (cnt[k]) any = true; }
      const act = activeCells(grid, (k) => pts[k] > 0, HAG_MARGIN);
      if (any) inpaint(sum, grid.nx, grid.ny, undefined, act);
      else sum.fill((this.sum / this.groundPoints) * QUANTUM);
      out.add(p, grid, [sum], act);
      peak = Math.max(peak, blockBytes + N * HAG_BYTES_PER_CELL + (tiled ? out.bytes : 0));
    }
    cells.release();
    return new HagSurface(out, peak, this.unitXY, this.unitZ);
  }
}

export class HagSurface {
  constructor(
    /** The surface (metres), piece by piece. */
    readonly pieces: PiecedSurface,
    /** Peak bytes of the rasters while it was made. */
    readonly rasterBytes: number,
    private readonly unitXY: number,
    private readonly unitZ: number,
  ) {}

  /** Height of each point of a batch above the surface, in the vertical coordinate unit (NaN outside it). */
  heights(c: Coordinates): Float32Array {
    const n = checkBatch(c);
    const mx = metric(c, 0, this.unitXY), my = metric(c, 1, this.unitXY), mz = metric(c, 2, this.unitZ);
    const hag = new Float32Array(n), uz = this.unitZ;
    for (let i = 0; i < n; i++) {
      const x = mx(c.x[i]), y = my(c.y[i]);
      hag[i] = (mz(c.z[i]) - this.pieces.bilinear(0, x, y)) / uz;
    }
    return hag;
  }
}
