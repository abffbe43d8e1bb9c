/** Point coordinates: the picked stored point, its position in full precision and every attribute. */
import type { Vec3 } from '../api.ts';
import { fmt } from './csv.ts';
import type { MeasureSpec } from './spec.ts';

export const point: MeasureSpec = {
  id: 'point', label: 'Point', hint: 'Click a point to read its coordinates and attributes.', min: 1, max: 1,
  data: (v) => ({ type: 'point', position: v[0].position, dataset: v[0].dataset, attributes: v[0].attributes }),
  vertices: (d) => [d.position as Vec3],
  rows: (d) => [
    ['x', String(d.position[0])], ['y', String(d.position[1])], ['z', String(d.position[2])],
    ...(d.dataset ? [['dataset', d.dataset] as [string, string]] : []),
    ...Object.entries((d.attributes ?? {}) as Record<string, number>).map(([k, v]) => [k, fmt(v, '', 6)] as [string, string]),
  ],
  csv: (d) => {
    const attrs = Object.entries((d.attributes ?? {}) as Record<string, number>);
    return [['x', 'y', 'z', 'dataset', ...attrs.map((a) => a[0])], [...(d.position as Vec3), d.dataset ?? '', ...attrs.map((a) => a[1])]];
  },
};
