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
import { type Coordinates, cellIndex, gridOver, toMetres } from './ground.ts';
import { bilinear, inpaint } from './raster.ts';

export interface HagOptions {
  /** Metres per horizontal coordinate unit. */
  unitXY?: number;
  /** Metres per vertical coordinate unit (default: unitXY). */
  unitZ?: number;
  /** Cell of the ground raster (m). */
  cell?: number;
}

export const HAG_CELL = 1;

/** Height quantum of the per-cell sums (m): integer sums are exact, so the mean does not depend on order. */
const QUANTUM = 1e-4;

/**
 * Height above ground of every point, in the vertical coordinate unit (as PDAL's HeightAboveGround), from
 * the points where `isGround` is non-zero. Throws when there is no ground point.
 */
export function heightAboveGround(c: Coordinates, isGround: Uint8Array, opts: HagOptions = {}): { hag: Float32Array; groundPoints: number } {
  const n = c.x.length;
  if (isGround.length !== n) throw new RangeError(`isGround has ${isGround.length} entries for ${n} points`);
  const ux = opts.unitXY ?? 1, uz = opts.unitZ ?? ux, cell = opts.cell ?? HAG_CELL;
  if (!(ux > 0) || !(uz > 0) || !(cell > 0)) throw new RangeError(`unitXY (${ux}), unitZ (${uz}) and cell (${cell}) must be positive`);
  const notGround = new Uint8Array(n);
  let ng = 0;
  for (let i = 0; i < n; i++) { if (isGround[i]) ng++; else notGround[i] = 1; }
  if (ng === 0) throw new RangeError('there are no ground points to measure heights from');
  const m = toMetres(c, ux, uz, notGround);
  const g = gridOver(m.xmin, m.ymin, m.xmax, m.ymax, cell);
  const N = g.nx * g.ny;
  const sum = new Float64Array(N), cnt = new Float64Array(N);
  for (let i = 0; i < n; i++) {
    if (notGround[i]) continue;
    const k = cellIndex(g, m.X[i], m.Y[i]);
    sum[k] += Math.round(m.Z[i] / QUANTUM);
    cnt[k]++;
  }
  const surface = new Float64Array(N);
  for (let k = 0; k < N; k++) surface[k] = cnt[k] ? (sum[k] / cnt[k]) * QUANTUM : NaN;
  inpaint(surface, g.nx, g.ny);
  const hag = new Float32Array(n);
  for (let i = 0; i < n; i++) hag[i] = (m.Z[i] - bilinear(g, surface, m.X[i], m.Y[i])) / uz;
  return { hag, groundPoints: ng };
}
