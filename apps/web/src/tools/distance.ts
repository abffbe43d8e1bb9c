/** Distance along a polyline: each segment and the total, in 3D and in XY. */
import type { Vec3 } from '../api.ts';
import { fmt } from './csv.ts';
import { vertexRows, type MeasureSpec } from './spec.ts';

export const distance: MeasureSpec = {
  id: 'distance', label: 'Distance', hint: 'Click the vertices of a line; double-click or Enter to finish.', min: 2,
  data: (v) => ({ type: 'distance', points: v.map((p) => p.scene) }),
  vertices: (d) => d.points as Vec3[],
  rows: (_d, r) => [
    ['Length 3D', fmt(r.length3d, 'm')], ['Length XY', fmt(r.lengthXY, 'm')], ['Height difference', fmt(r.heightDifference, 'm')],
    ...((r.segments ?? []) as number[]).map((s, i) => [`Segment ${i + 1}`, fmt(s, 'm')] as [string, string]),
  ],
  csv: (d, r) => {
    const pts = d.points as Vec3[];
    const seg = (r.segments ?? []) as number[];
    return [
      ['vertex', 'x', 'y', 'z', 'segment_3d', 'segment_xy'],
      ...pts.map((p, i) => [i + 1, p[0], p[1], p[2], i ? seg[i - 1] : null, i ? Math.hypot(p[0] - pts[i - 1][0], p[1] - pts[i - 1][1]) : null]),
      ['total', null, null, null, r.length3d, r.lengthXY],
    ];
  },
};
export { vertexRows };
