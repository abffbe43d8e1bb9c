/**
 * Volume inside a polygon above / below a base (a plane at a height, or the lowest point inside): the server
 * computes it from every stored point of the region when the measurement is saved.
 */
import type { Vec3 } from '../api.ts';
import { h } from '../app/dom.ts';
import { fmt } from './csv.ts';
import { vertexRows, type MeasureSpec } from './spec.ts';

export const volume: MeasureSpec = {
  id: 'volume', label: 'Volume', hint: 'Click the outline; double-click or Enter to close it. The server computes the volume.', min: 3, closed: true, fill: true,
  options() {
    const kind = h('select', { id: 'volume-base' }, h('option', { value: 'lowest', textContent: 'lowest point inside' }), h('option', { value: 'plane', textContent: 'plane at height' }));
    const z = h('input', { type: 'number', id: 'volume-z', step: 'any', placeholder: 'height' });
    z.disabled = true;
    kind.onchange = () => { z.disabled = kind.value !== 'plane'; };
    return {
      el: h('label', { className: 'vt-opt' }, h('span', { textContent: 'Base' }), kind, z),
      read: () => ({ base: kind.value === 'plane' ? { type: 'plane', z: Number(z.value) } : { type: 'lowest' } }),
    };
  },
  data(v, o, ctx) {
    const base = o.base as { type: string; z?: number };
    if (base.type === 'plane' && !Number.isFinite(base.z)) throw new Error('Base: enter the height of the plane');
    return { type: 'volume', dataset: ctx.dataset ?? v[0].dataset, polygon: v.map((p) => p.position), base };
  },
  vertices: (d) => d.polygon as Vec3[],
  rows: (_d, r) => [
    ['Net', fmt(r.net, 'm³', 2)], ['Above base (fill)', fmt(r.above, 'm³', 2)], ['Below base (cut)', fmt(r.below, 'm³', 2)],
    ['Base height', fmt(r.base, 'm')], ['Area XY', fmt(r.areaXY, 'm²', 2)], ['Cell size', fmt(r.cellSize, 'm')],
    ['Coverage', fmt(r.coverage * 100, '%', 1)], ['Points', fmt(r.points, '', 0)],
  ],
  csv: (d, r) => [
    ...vertexRows(d.polygon as Vec3[]), [],
    ['net', 'above', 'below', 'base', 'area_xy', 'cell_size', 'coverage', 'cells', 'points'],
    [r.net, r.above, r.below, r.base, r.areaXY, r.cellSize, r.coverage, r.cells, r.points],
  ],
};
