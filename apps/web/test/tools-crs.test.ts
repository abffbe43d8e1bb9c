/**
 * The tools between the workspace frame and a dataset's CRS (pure functions, Node): the inverse of a
 * reprojected placement, a selection box of the frame carried into the dataset's CRS for its export link, the
 * attribute range's `range=`, and labels of measurements naming a dataset pinned through its placement.
 */
import proj4 from 'proj4';
import { describe, expect, it } from 'vitest';
import { labelOf } from '../src/annotations.ts';
import type { Vec3, WorkspaceElement } from '../src/api.ts';
import { crsDefinition, placeDataset } from '../src/core/placement.ts';
import { boxToDataset, inverseOf, SAME_CRS } from '../src/tools/crs.ts';
import { exportUrl } from '../src/tools/export-url.ts';

// A dataset in UTM 33 (ETRS89) shown in a workspace whose frame is UTM 32: 1.3 km square near the zone border.
const ds = { crs: { epsg: 25833 }, origin: [300650, 5400650, 400] as Vec3, min: [300000, 5400000, 380] as Vec3, max: [301300, 5401300, 450] as Vec3 };
const frameDef = crsDefinition({ epsg: 25832 })!;
const frameOrigin: Vec3 = [730000, 5400000, 400];
const placement = placeDataset(ds, { def: frameDef, origin: frameOrigin });
const centre: Vec3 = [300650, 5400650, 415];
const inv = inverseOf(placement, centre);
const exact = proj4(crsDefinition(ds.crs)!, frameDef);

describe('frame → dataset CRS', () => {
  it('is the placement\'s own inverse to a micrometre over the dataset (and beyond it)', () => {
    expect(placement.reprojected).toBe(true);
    for (const [x, y] of [[300000, 5400000], [301300, 5401300], [300123.456, 5400987.654], [299000, 5399000]]) {
      const f = placement.toFrame([x, y, 401.25]);
      const back = inv.fromFrame(f);
      expect(Math.hypot(back[0] - x, back[1] - y)).toBeLessThan(1e-6);
      expect(back[2]).toBe(401.25);
      // proj4's own inverse agrees.
      const p = exact.inverse([f[0], f[1]]);
      expect(Math.hypot(back[0] - p[0], back[1] - p[1])).toBeLessThan(1e-6);
    }
  });

  it('is the identity for a dataset in the frame\'s CRS', () => {
    const same = placeDataset({ ...ds, crs: { epsg: 25832 } }, { def: frameDef, origin: frameOrigin });
    expect(inverseOf(same, centre)).toBe(SAME_CRS);
    expect(SAME_CRS.fromFrame([1.5, 2.5, 3.5])).toEqual([1.5, 2.5, 3.5]);
  });
});

/** Crossing-number rule, as the export's filter applies it. */
function inside(poly: number[][], x: number, y: number): boolean {
  let c = false;
  for (let i = 0, j = poly.length - 1; i < poly.length; j = i++) {
    const [xi, yi] = poly[i], [xj, yj] = poly[j];
    if ((yi > y) !== (yj > y) && x < ((xj - xi) * (y - yi)) / (yj - yi) + xi) c = !c;
  }
  return c;
}

describe('selection export links in the dataset\'s CRS', () => {
  // A box drawn in the frame over the middle of the dataset.
  const c = placement.toFrame(centre);
  const box = { min: [c[0] - 200, c[1] - 150, 390] as Vec3, max: [c[0] + 250, c[1] + 100, 430] as Vec3 };

  it('a box of the frame becomes the polygon of its outline in the dataset\'s CRS: the same points are in it', () => {
    const url = new URL(exportUrl({ name: 'S', dataset: 'utm33', box }, 'las', inv), 'http://x');
    const poly = url.searchParams.get('polygon')!.split(',').map(Number);
    const ring = Array.from({ length: poly.length / 2 }, (_, i) => [poly[2 * i], poly[2 * i + 1]]);
    expect(ring).toHaveLength(32);
    const bbox = url.searchParams.get('bbox')!.split(',').map(Number);
    expect(bbox[2]).toBe(390); expect(bbox[5]).toBe(430);
    // Points of the dataset on a grid: inside the frame box exactly when inside the exported polygon (and its bbox),
    // except within a few millimetres of the edge (the sides are cut in 8).
    let n = 0;
    for (let i = 0; i <= 60; i++) for (let j = 0; j <= 60; j++) {
      const x = 300200 + i * 15.3, y = 5400200 + j * 14.7;
      const f = placement.toFrame([x, y, 400]);
      const inBox = f[0] >= box.min[0] && f[0] <= box.max[0] && f[1] >= box.min[1] && f[1] <= box.max[1];
      const edge = Math.min(Math.abs(f[0] - box.min[0]), Math.abs(f[0] - box.max[0]), Math.abs(f[1] - box.min[1]), Math.abs(f[1] - box.max[1]));
      if (edge < 0.01) continue;
      const inPoly = inside(ring, x, y) && x >= bbox[0] && x <= bbox[3] && y >= bbox[1] && y <= bbox[4];
      expect(inPoly, `${x},${y}`).toBe(inBox);
      if (inBox) n++;
    }
    expect(n).toBeGreaterThan(200);
    // Not the frame's numbers: the dataset's (UTM 33 eastings near 300 km, not 730 km).
    expect(bbox[0]).toBeGreaterThan(300000); expect(bbox[3]).toBeLessThan(301300);
  });

  it('a lasso\'s vertices are each carried back', () => {
    const pts: Vec3[] = [[300300, 5400300, 0], [300900, 5400350, 0], [300600, 5400900, 0]];
    const polygon = pts.map((p) => placement.toFrame(p));
    const url = new URL(exportUrl({ name: 'S', dataset: 'utm33', polygon, box: { min: [0, 0, 380], max: [0, 0, 450] } }, 'laz', inv), 'http://x');
    const got = url.searchParams.get('polygon')!.split(',').map(Number);
    pts.forEach((p, i) => { expect(got[2 * i]).toBeCloseTo(p[0], 6); expect(got[2 * i + 1]).toBeCloseTo(p[1], 6); });
    const xs = [got[0], got[2], got[4]], ys = [got[1], got[3], got[5]];
    expect(url.searchParams.get('bbox')!.split(',').map(Number)).toEqual([Math.min(...xs), Math.min(...ys), 380, Math.max(...xs), Math.max(...ys), 450]);
  });

  it('in the frame\'s own CRS a box stays a box (no polygon)', () => {
    const url = exportUrl({ name: 'S', dataset: 'a', box }, 'las');
    expect(url).toBe(`/api/datasets/a/export?format=las&bbox=${[...box.min, ...box.max].join(',')}`);
    expect(boxToDataset(box, SAME_CRS)).toEqual({ bbox: box });
  });

  it('an attribute range other than z exports as range=, z as the box\'s heights', () => {
    expect(exportUrl({ name: 'S', dataset: 'a', range: { attribute: 'intensity', min: 100, max: 2000 } }, 'las'))
      .toBe('/api/datasets/a/export?format=las&range=intensity:100:2000');
    expect(exportUrl({ name: 'S', dataset: 'a', range: { attribute: 'change.change_distance', min: -0.5, max: 0.25 } }, 'laz'))
      .toBe('/api/datasets/a/export?format=laz&range=change.change_distance:-0.5:0.25');
    expect(exportUrl({ name: 'S', dataset: 'a', range: { attribute: 'z', min: 400, max: 410 } }, 'las'))
      .toBe('/api/datasets/a/export?format=las&bbox=-1000000000000000,-1000000000000000,400,1000000000000000,1000000000000000,410');
  });
});

describe('labels of measurements naming a dataset', () => {
  it('say the dataset\'s coordinates and name it, so the layer pins them through its placement', () => {
    const p: Vec3 = [300123.456, 5400987.654, 401.25];
    const e = { id: 'm1', kind: 'measurement', version: 1, data: { type: 'point', position: p, dataset: 'utm33' } } as unknown as WorkspaceElement;
    const l = labelOf(e)!;
    expect(l.detail).toBe('300123.456, 5400987.654, 401.250');
    expect(l.dataset).toBe('utm33');
    const dist = { id: 'm2', kind: 'measurement', version: 1, data: { type: 'distance', points: [p, p] } } as unknown as WorkspaceElement;
    expect(labelOf(dist)!.dataset).toBeUndefined();
  });
});
