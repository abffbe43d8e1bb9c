/** Area of a polygon projected on XY, with its perimeter. */
import type { Vec3 } from '../api.ts';
import { fmt } from './csv.ts';
import { vertexRows, type MeasureSpec } from './spec.ts';

export const area: MeasureSpec = {
  id: 'area', label: 'Area', hint: 'Click the corners of the area; double-click or Enter to close it.', min: 3, closed: true, fill: true,
  data: (v) => ({ type: 'area', polygon: v.map((p) => p.scene) }),
  vertices: (d) => d.polygon as Vec3[],
  rows: (_d, r) => [['Area XY', fmt(r.areaXY, 'm²')], ['Perimeter XY', fmt(r.perimeterXY, 'm')], ['Perimeter 3D', fmt(r.perimeter3d, 'm')]],
  csv: (d, r) => [...vertexRows(d.polygon as Vec3[]), [], ['area_xy', 'perimeter_xy', 'perimeter_3d'], [r.areaXY, r.perimeterXY, r.perimeter3d]],
};
