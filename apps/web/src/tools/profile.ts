/**
 * Height profile along a line within a width: the server gathers the stored points of the corridor; they
 * show as a scatter plot of distance along the line × height (uPlot) and export as CSV.
 */
import uPlot from 'uplot';
import 'uplot/dist/uPlot.min.css';
import type { Vec3 } from '../api.ts';
import { h } from '../app/dom.ts';
import { fmt } from './csv.ts';
import type { MeasureSpec } from './spec.ts';

export const profile: MeasureSpec = {
  id: 'profile', label: 'Profile', hint: 'Click the line of the profile; double-click or Enter to finish. The server gathers the points.', min: 2,
  options() {
    const w = h('input', { type: 'number', id: 'profile-width', step: 'any', min: '0.01', value: '2' });
    return { el: h('label', { className: 'vt-opt' }, h('span', { textContent: 'Width (m)' }), w), read: () => ({ width: Number(w.value) }) };
  },
  data(v, o, ctx) {
    const width = o.width as number;
    if (!(width > 0)) throw new Error('Width: enter a width greater than 0');
    return { type: 'profile', dataset: ctx.dataset ?? v[0].dataset, line: v.map((p) => p.position), width };
  },
  vertices: (d) => d.line as Vec3[],
  rows: (_d, r) => [
    ['Length', fmt(r.length, 'm')], ['Width', fmt(r.width, 'm')], ['Points', `${fmt(r.points, '', 0)}${r.truncated ? ' (thinned for the plot)' : ''}`],
    ['Lowest', fmt(r.minZ, 'm')], ['Highest', fmt(r.maxZ, 'm')],
  ],
  csv: (_d, r) => [['distance', 'offset', 'z'], ...(r.station as number[]).map((s, i) => [s, r.offset[i], r.z[i]])],
  render(into, _d, r) {
    const box = h('div', { className: 'vt-chart', id: 'profile-chart' });
    into.append(box);
    // The panel sits between the list (left) and the settings (right) on a desktop, full width on a phone.
    const width = Math.max(240, Math.min(560, window.innerWidth - (window.innerWidth > 700 ? 580 : 40)));
    // Points only (no line): a scatter over the stations, which the server sorts by distance along the line.
    const chart = new uPlot({
      width, height: 220,
      scales: { x: { time: false } },
      legend: { show: false },
      cursor: { drag: { x: true, y: true } },
      axes: [{ stroke: '#c8d2e0', grid: { stroke: '#2a3040' }, label: 'distance (m)' }, { stroke: '#c8d2e0', grid: { stroke: '#2a3040' }, label: 'height (m)' }],
      series: [{}, { stroke: '#4ad0ff', paths: () => null, points: { show: true, size: 3, fill: '#4ad0ff', stroke: '#4ad0ff' } }],
    }, [r.station as number[], r.z as number[]], box);
    (box as HTMLElement & { chart?: uPlot }).chart = chart;
  },
};
