/**
 * The frame of a render: the first dataset's CRS, real coordinates. A dataset in the same CRS is drawn as it is;
 * one in another CRS is placed as the viewer places it (@vantage/store/placement: proj4, then an affine map
 * fitted on the dataset's box, exact to `errorM`), its boxes and positions mapped by that affine. A CRS proj4
 * cannot use is refused, naming both CRSs.
 */
import { crsDefinition, placeDataset, type Placement } from '@vantage/store/placement';
import type { DatasetMeta } from '@vantage/store';
import { PanoramaInputError, type PanoramaDataset } from './types.ts';

type Crs = DatasetMeta['crs'];
export type Vec3 = [number, number, number];

/** Dataset real coordinates → frame real coordinates: A(p) = L·(p − o) + t (L acts on x, y; z passes). */
export interface FrameAffine {
  /** Names the placement (the colour and position caches key on it). */
  key: string;
  /** Column-major 4×4 of (p − origin) → frame, from placeDataset. */
  m: number[];
  origin: Vec3;
  /** Largest distance (m) between the affine and the exact reprojection over the dataset's box. */
  errorM: number;
  /** The exact reprojection (proj4) of one point, for picking. */
  exact: Placement['toFrame'];
}

const crsName = (c: Crs): string => (c.epsg ? `EPSG:${c.epsg}` : c.wkt ? `the WKT CRS "${c.wkt.slice(0, 40)}…"` : 'no CRS');
const sameCrs = (a: Crs, b: Crs): boolean => (a.epsg || b.epsg ? a.epsg === b.epsg : (a.wkt ?? '') === (b.wkt ?? ''));

/** Each dataset's placement in the first one's frame (null: drawn as it is). */
export function framePlacements(datasets: readonly PanoramaDataset[]): (FrameAffine | null)[] {
  if (!datasets.length) throw new PanoramaInputError('datasets', 'no dataset to draw');
  const first = datasets[0].meta;
  const frameDef = crsDefinition(first.crs);
  return datasets.map((d) => {
    const m = d.meta;
    if (sameCrs(first.crs, m.crs)) return null;
    const def = crsDefinition(m.crs);
    const refuse = (why: string): never => {
      throw new PanoramaInputError('datasets', `dataset "${m.id}" is in ${crsName(m.crs)}, the panorama's frame (dataset "${first.id}") in ${crsName(first.crs)}: ${why}`);
    };
    if (!def || !frameDef) refuse(`${!def ? crsName(m.crs) : crsName(first.crs)} cannot be used for reprojection here, so they cannot be drawn together`);
    const origin = [0, 1, 2].map((k) => (m.min[k] + m.max[k]) / 2) as Vec3;
    const p = placeDataset({ crs: m.crs, origin, min: m.min, max: m.max }, { def: frameDef, origin: [0, 0, 0] });
    if (p.note || !p.reprojected) refuse(p.note ?? 'the reprojection failed');
    return { key: `${m.id}>${first.crs.epsg ?? first.crs.wkt ?? ''}:${p.matrix.join(',')}`, m: p.matrix, origin, errorM: p.errorM, exact: p.toFrame };
  });
}

export function toFrame(a: FrameAffine, x: number, y: number, z: number): Vec3 {
  const u = x - a.origin[0], v = y - a.origin[1], w = z - a.origin[2], m = a.m;
  return [m[0] * u + m[4] * v + m[8] * w + m[12], m[1] * u + m[5] * v + m[9] * w + m[13], m[2] * u + m[6] * v + m[10] * w + m[14]];
}

/** The frame's axis-aligned box around a dataset box (its 8 corners mapped). */
export function boxToFrame(a: FrameAffine, min: readonly number[], max: readonly number[]): { min: number[]; max: number[] } {
  const lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity];
  for (let c = 0; c < 8; c++) {
    const p = toFrame(a, c & 1 ? max[0] : min[0], c & 2 ? max[1] : min[1], c & 4 ? max[2] : min[2]);
    for (let k = 0; k < 3; k++) { lo[k] = Math.min(lo[k], p[k]); hi[k] = Math.max(hi[k], p[k]); }
  }
  return { min: lo, max: hi };
}

/** A node's positions in the frame: the centre mapped in float64, the offsets by the linear part (float32, shared). */
export function placePositions(a: FrameAffine, centre: Vec3, positions: Float32Array): { centre: Vec3; positions: Float32Array } {
  const c = toFrame(a, centre[0], centre[1], centre[2]), m = a.m;
  const out = new Float32Array(new SharedArrayBuffer(positions.byteLength));
  for (let i = 0; i < positions.length; i += 3) {
    const u = positions[i], v = positions[i + 1], w = positions[i + 2];
    out[i] = m[0] * u + m[4] * v + m[8] * w;
    out[i + 1] = m[1] * u + m[5] * v + m[9] * w;
    out[i + 2] = m[2] * u + m[6] * v + m[10] * w;
  }
  return { centre: c, positions: out };
}
