import { beforeAll, describe, expect, it } from 'vitest';
import { CLASS, GROUND_CLASSES, pointInPolygon, sceneChanges, type ChangeRegion } from '../src/index.ts';
import { collect, median, type Cloud } from './helpers.ts';

const OPTS = { points: 1_000_000, seed: 1 };
let e1: Cloud, e2: Cloud, changes: ChangeRegion[];

beforeAll(() => {
  e1 = collect({ ...OPTS, epoch: 1 });
  e2 = collect({ ...OPTS, epoch: 2 });
  changes = sceneChanges(OPTS);
});

function inPoly(c: Cloud, poly: [number, number][], pred: (i: number) => boolean = () => true): number[] {
  let x0 = Infinity, y0 = Infinity, x1 = -Infinity, y1 = -Infinity;
  for (const [x, y] of poly) { x0 = Math.min(x0, x); y0 = Math.min(y0, y); x1 = Math.max(x1, x); y1 = Math.max(y1, y); }
  const out: number[] = [];
  for (let i = 0; i < c.count; i++) {
    const x = c.x[i], y = c.y[i];
    if (x < x0 || x > x1 || y < y0 || y > y1) continue;
    if (pointInPolygon(x, y, poly) && pred(i)) out.push(i);
  }
  return out;
}
const region = (k: ChangeRegion['kind']) => changes.find((c) => c.kind === k)!;

describe('scene: epoch 2 changes', () => {
  it('stockpile: ground rises by expectedDz over its flat top', () => {
    const r = region('stockpile');
    const z1 = inPoly(e1, r.core!).map((i) => e1.z[i]);
    const z2 = inPoly(e2, r.core!).map((i) => e2.z[i]);
    expect(z1.length).toBeGreaterThan(200);
    expect(z2.length).toBeGreaterThan(200);
    const dz = median(z2) - median(z1);
    expect(Math.abs(dz - r.expectedDz!)).toBeLessThan(0.3);
    // the pile is bare earth: ground class in epoch 2
    const g2 = inPoly(e2, r.core!, (i) => GROUND_CLASSES.includes(e2.cls[i])).length;
    expect(g2 / z2.length).toBeGreaterThan(0.95);
  });

  it('demolished building: class 6 in epoch 1 only, ground returns where it stood', () => {
    const r = region('building-demolished');
    expect(inPoly(e1, r.polygon, (i) => e1.cls[i] === CLASS.building).length).toBeGreaterThan(100);
    expect(inPoly(e2, r.polygon, (i) => e2.cls[i] === CLASS.building).length).toBe(0);
    expect(inPoly(e1, r.polygon, (i) => e1.cls[i] === CLASS.ground).length).toBe(0);
    expect(inPoly(e2, r.polygon, (i) => e2.cls[i] === CLASS.ground).length).toBeGreaterThan(100);
  });

  it('new building: class 6 in epoch 2 only', () => {
    const r = region('building-new');
    expect(inPoly(e1, r.polygon, (i) => e1.cls[i] === CLASS.building).length).toBe(0);
    expect(inPoly(e2, r.polygon, (i) => e2.cls[i] === CLASS.building).length).toBeGreaterThan(100);
    expect(inPoly(e2, r.polygon, (i) => e2.cls[i] === CLASS.ground).length).toBe(0);
  });

  it('felled trees: high vegetation in epoch 1 only, ground only afterwards', () => {
    const r = region('trees-felled');
    const v1 = inPoly(e1, r.polygon, (i) => e1.cls[i] === CLASS.highVegetation).length;
    expect(v1).toBeGreaterThan(500);
    expect(inPoly(e2, r.polygon, (i) => e2.cls[i] === CLASS.highVegetation || e2.cls[i] === CLASS.mediumVegetation && e2.nr[i] > 1).length).toBe(0);
    // the ground is no longer (partially) occluded: many more single-return ground points
    const g1 = inPoly(e1, r.polygon, (i) => e1.cls[i] === CLASS.ground && e1.nr[i] === 1).length;
    const g2 = inPoly(e2, r.polygon, (i) => e2.cls[i] === CLASS.ground && e2.nr[i] === 1).length;
    expect(g2).toBeGreaterThan(g1 * 1.15); // the box also holds open ground between the crowns
  });

  it('outside the change regions the ground and the objects are unchanged', () => {
    const G = 10; // coarse grid, metres
    const E = Math.sqrt(OPTS.points / 9);
    const n = Math.floor(E / G);
    const excluded = (gx: number, gy: number) => changes.some((r) =>
      500000 + (gx + 1) * G > r.bbox.min[0] && 500000 + gx * G < r.bbox.max[0] &&
      5400000 + (gy + 1) * G > r.bbox.min[1] && 5400000 + gy * G < r.bbox.max[1]);
    const cellsOf = (c: Cloud) => {
      const cells: number[][] = Array.from({ length: n * n }, () => []);
      const objs = new Float64Array(n * n);
      for (let i = 0; i < c.count; i++) {
        const gx = Math.floor((c.x[i] - 500000) / G), gy = Math.floor((c.y[i] - 5400000) / G);
        if (gx < 0 || gy < 0 || gx >= n || gy >= n) continue;
        if (GROUND_CLASSES.includes(c.cls[i])) cells[gy * n + gx].push(c.z[i]);
        else if (c.cls[i] === CLASS.building || c.cls[i] === CLASS.highVegetation) objs[gy * n + gx]++;
      }
      return { cells, objs };
    };
    const a = cellsOf(e1), b = cellsOf(e2);
    const diffs: number[] = [];
    let objA = 0, objB = 0;
    for (let gy = 0; gy < n; gy++) {
      for (let gx = 0; gx < n; gx++) {
        if (excluded(gx, gy)) continue;
        const k = gy * n + gx;
        objA += a.objs[k]; objB += b.objs[k];
        if (a.cells[k].length < 50 || b.cells[k].length < 50) continue;
        diffs.push(Math.abs(median(a.cells[k]) - median(b.cells[k])));
      }
    }
    diffs.sort((p, q) => p - q);
    const p50 = diffs[diffs.length >> 1], p95 = diffs[Math.floor(diffs.length * 0.95)];
    console.log(`outside changes: ${diffs.length} cells, |dz| median ${p50.toFixed(3)} p95 ${p95.toFixed(3)} max ${diffs[diffs.length - 1].toFixed(3)}`);
    expect(diffs.length).toBeGreaterThan(500);
    expect(p50).toBeLessThan(0.03);
    expect(p95).toBeLessThan(0.08);
    expect(Math.abs(objB / objA - 1)).toBeLessThan(0.03);
  });
});
