/** The angle at the middle of three points (in 3D). */
import type { Vec3 } from '../api.ts';
import { fmt } from './csv.ts';
import { vertexRows, type MeasureSpec } from './spec.ts';

export const angle: MeasureSpec = {
  id: 'angle', label: 'Angle', hint: 'Click three points: the angle is measured at the second.', min: 3, max: 3,
  data: (v) => ({ type: 'angle', points: v.slice(0, 3).map((p) => p.scene) }),
  vertices: (d) => d.points as Vec3[],
  rows: (_d, r) => [['Angle', fmt(r.angleDeg, '°', 3)]],
  csv: (d, r) => [...vertexRows(d.points as Vec3[]), [], ['angle_deg'], [r.angleDeg]],
};
