/** Height difference between two points, with their horizontal distance and the slope. */
import type { Vec3 } from '../api.ts';
import { fmt } from './csv.ts';
import { vertexRows, type MeasureSpec } from './spec.ts';

export const height: MeasureSpec = {
  id: 'height', label: 'Height', hint: 'Click the lower and the upper point.', min: 2, max: 2,
  data: (v) => ({ type: 'height', points: [v[0].scene, v[1].scene] }),
  vertices: (d) => d.points as Vec3[],
  rows: (_d, r) => [['Height difference', fmt(r.heightDifference, 'm')], ['Distance XY', fmt(r.lengthXY, 'm')], ['Distance 3D', fmt(r.length3d, 'm')], ['Slope', fmt(r.slopePercent, '%', 2)]],
  csv: (d, r) => [...vertexRows(d.points as Vec3[]), [], ['height_difference', 'distance_xy', 'distance_3d', 'slope_percent'], [r.heightDifference, r.lengthXY, r.length3d, r.slopePercent]],
};
