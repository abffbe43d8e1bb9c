/**
 * A selection's LAS / LAZ export link (GET /api/datasets/:id/export): box and lasso kept in the workspace
 * frame, named in the dataset's CRS; z ranges as the box's heights, other attributes as `range=`; on a share
 * link the token in `share=`.
 */
import { auth, type Vec3 } from '../api.ts';
import { boxToDataset, polygonToDataset, SAME_CRS, type Inverse } from './crs.ts';

export interface Selection {
  name: string;
  dataset: string;
  /** Box and lasso: in the workspace frame (as drawn and saved); the export carries them into the dataset's CRS. */
  box?: { min: Vec3; max: Vec3 };
  polygon?: Vec3[];
  classes?: number[];
  /** An attribute range: z as the box's heights, any other stored or layer (`<layer>.<attr>`) attribute as `range=`. */
  range?: { attribute: string; min: number; max: number };
}

/** The export URL of a selection (LAS or LAZ); `inv` carries the frame's coordinates into the dataset's CRS. */
export function exportUrl(s: Selection, format: 'las' | 'laz', inv: Inverse = SAME_CRS): string {
  const q = new URLSearchParams({ format });
  let box: { min: Vec3; max: Vec3 } | undefined;
  let polygon: Vec3[] | undefined;
  if (s.polygon) {
    const zs = s.box ? [s.box.min[2], s.box.max[2]] : s.polygon.map((p) => p[2]);
    ({ bbox: box, polygon } = polygonToDataset(s.polygon, Math.min(...zs), Math.max(...zs), inv));
  } else if (s.box) {
    ({ bbox: box, polygon } = boxToDataset(s.box, inv));
  }
  if (polygon) q.set('polygon', polygon.flatMap((p) => [p[0], p[1]]).join(','));
  const r = s.range;
  if (r?.attribute === 'z') {
    // Heights are not an attribute column: the box's z bounds (heights pass unchanged between CRSs).
    const b = box ?? { min: [-1e15, -1e15, r.min], max: [1e15, 1e15, r.max] };
    box = { min: [b.min[0], b.min[1], Math.max(b.min[2], r.min)], max: [b.max[0], b.max[1], Math.min(b.max[2], r.max)] };
  }
  if (box) q.set('bbox', [...box.min, ...box.max].join(','));
  if (s.classes?.length) q.set('classes', s.classes.join(','));
  if (r && r.attribute !== 'z') q.set('range', `${r.attribute}:${r.min}:${r.max}`);
  if (auth.share) q.set('share', auth.share);
  return `/api/datasets/${encodeURIComponent(s.dataset)}/export?${q.toString().replace(/%2C/g, ',').replace(/%3A/g, ':').replace(/%3B/g, ';')}`;
}

