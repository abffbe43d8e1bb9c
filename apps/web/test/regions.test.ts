/** Change regions as the viewer outlines them (core/regions.ts, three/regions-view.ts: every dataset of a scene, placed) and the diverging ramp's default range (state.ts). */
import http from 'node:http';
import type { AddressInfo } from 'node:net';
import proj4 from 'proj4';
import * as THREE from 'three';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { HeightGrid, regionOutlines, regionSign } from '../src/core/regions.ts';
import { crsDefinition, placeDataset } from '../src/core/placement.ts';
import { RegionsView } from '../src/three/regions-view.ts';
import type { SceneDataset } from '../src/three/scene.ts';
import { defaultValueRange, formatView, parseView, rampFor } from '../src/state.ts';
import { rampColor } from '../src/material.ts';

describe('region outlines', () => {
  it('takes the rings of polygons and multipolygons (closing position dropped), skipping what is not a polygon', () => {
    const out = regionOutlines({
      type: 'FeatureCollection',
      features: [
        { type: 'Feature', properties: { volumeGained: 5, volumeLost: 1 }, geometry: { type: 'Polygon', coordinates: [[[0, 0], [1, 0], [1, 1], [0, 0]], [[0.2, 0.2, 7], [0.4, 0.2, 7], [0.2, 0.2, 7]]] } },
        { type: 'Feature', properties: { volumeGained: 0, volumeLost: 3 }, geometry: { type: 'MultiPolygon', coordinates: [[[[5, 5], [6, 5], [6, 6], [5, 5]]], [[[8, 8], [9, 8], [9, 9]]]] } },
        { type: 'Feature', properties: {}, geometry: { type: 'Point', coordinates: [1, 2] } },
        { type: 'Feature', properties: null, geometry: { type: 'Polygon', coordinates: [[[0, 0], ['x', 1], [2, 2]]] } },
        { type: 'Feature', geometry: null },
      ],
    });
    expect(out.map((o) => o.rings)).toEqual([
      [[[0, 0], [1, 0], [1, 1]], [[0.2, 0.2, 7], [0.4, 0.2, 7]]],
      [[[5, 5], [6, 5], [6, 6]], [[8, 8], [9, 8], [9, 9]]],
      [[[0, 0], [2, 2]]],
    ]);
    expect(out.map((o) => o.sign)).toEqual([1, -1, 0]);
    expect(regionOutlines({} as never)).toEqual([]);
  });

  it('a region rose or dropped by its net volume, else by its mean distance', () => {
    expect(regionSign({ sign: 1, volumeGained: 2, volumeLost: 3 })).toBe(1);
    expect(regionSign({ volumeGained: 2, volumeLost: 3 })).toBe(-1);
    expect(regionSign({ volumeLost: 3 })).toBe(-1);
    expect(regionSign({ meanDistance: 0.4 })).toBe(1);
    expect(regionSign({ name: 'x' })).toBe(0);
  });

  it('drapes on the top of the points: the highest in a cell, else the nearest filled cell in its row or column, else the fallback', () => {
    const g = new HeightGrid([0, 0], [100, 100], 10);
    expect(g.at(50, 50, -1)).toBe(-1);
    g.add(55, 55, 3); g.add(56, 57, 9); g.add(5, 55, 1);
    expect(g.at(51, 59, 0)).toBe(9);
    expect(g.at(75, 55, 0)).toBe(9); // two cells east of the filled one
    expect(g.at(15, 55, 0)).toBe(1);
    expect(g.at(-20, 500, 0)).toBe(1); // clamped to the corner cell; its column has (5, 55)
    expect(g.at(95, 5, 0)).toBe(0); // nothing in its row or column
  });
});

describe('the diverging ramp', () => {
  it('is symmetric about 0 by default, white in the middle, blue below and red above', () => {
    expect(defaultValueRange(-0.5, 3, 'diverging')).toEqual([-3, 3]);
    expect(defaultValueRange(-4, 1, 'diverging')).toEqual([-4, 4]);
    expect(defaultValueRange(-0.5, 3, 'viridis')).toEqual([-0.5, 3]);
    const [lo, mid, hi] = [rampColor('diverging', 0), rampColor('diverging', 0.5), rampColor('diverging', 1)];
    expect(lo[2]).toBeGreaterThan(lo[0] + 100);
    expect(Math.min(...mid)).toBeGreaterThan(240);
    expect(hi[0]).toBeGreaterThan(hi[2] + 100);
  });

  it('is chosen for signed attributes; classes, mask and regions travel in the URL', () => {
    expect(rampFor(-2, 3, 'turbo')).toBe('diverging');
    expect(rampFor(0, 3, 'turbo')).toBe('turbo');
    expect(rampFor(0, 3, 'diverging')).toBe('viridis');
    const v = { ...parseView(''), style: 'classification' as const, classAttr: 'classes.classification', mask: 'change.change_significant', regions: 'change' };
    const back = parseView(formatView(v));
    expect([back.classAttr, back.mask, back.regions]).toEqual(['classes.classification', 'change.change_significant', 'change']);
    expect(parseView('#style=rgb')).toMatchObject({ classAttr: 'classification', mask: null, regions: null });
  });
});

describe('change regions of a workspace scene', () => {
  const U32 = '+proj=utm +zone=32 +datum=WGS84 +units=m +no_defs', U33 = '+proj=utm +zone=33 +datum=WGS84 +units=m +no_defs';
  type V3 = [number, number, number];
  /** A square region (with z) around a dataset's centre, in its own CRS. */
  const square = (c: V3, r: number) => ({ type: 'FeatureCollection', features: [{ type: 'Feature', properties: { sign: 1 }, geometry: { type: 'Polygon', coordinates: [[[c[0] - r, c[1] - r, c[2]], [c[0] + r, c[1] - r, c[2]], [c[0] + r, c[1] + r, c[2]], [c[0] - r, c[1] + r, c[2]], [c[0] - r, c[1] - r, c[2]]]] } }] });
  let server: http.Server, base = '';
  const served = new Map<string, unknown>(), asked: string[] = [];
  beforeAll(async () => {
    server = http.createServer((req, res) => {
      asked.push(req.url!);
      const body = served.get(req.url!);
      res.writeHead(body ? 200 : 404, { 'content-type': 'application/json' }).end(JSON.stringify(body ?? { code: 'not_found' }));
    });
    await new Promise<void>((r) => server.listen(0, '127.0.0.1', r));
    base = `http://127.0.0.1:${(server.address() as AddressInfo).port}`;
    (globalThis as { location?: unknown }).location = { href: `${base}/` };
  });
  afterAll(() => { server.close(); delete (globalThis as { location?: unknown }).location; });

  /** What RegionsView reads of a scene dataset: its info (box, layers), visibility, loaded points (none: vertices carry z), placement. */
  function dataset(id: string, centre: V3, crs: { epsg: number }, layer: boolean, frame: { def: string; origin: V3 }) {
    const min: V3 = [centre[0] - 50, centre[1] - 50, centre[2] - 10], max: V3 = [centre[0] + 50, centre[1] + 50, centre[2] + 10];
    const origin = centre.map(Math.round) as V3;
    const info = { id, name: id, min, max, layers: layer ? [{ name: 'change', version: 'v1', attributes: [], pointCount: 0, nodeCount: 0, url: `/api/datasets/${id}/layers/change/nodes/{key}` }] : [] };
    if (layer) served.set(`/api/datasets/${id}/layers/change/regions`, square(centre, 10));
    const placement = placeDataset({ crs, origin, min, max }, frame);
    return { id, info, member: { visible: true }, cloud: { info, origin, settled: true, loadedCount: 1, nodes: new Map() }, placement } as unknown as SceneDataset;
  }

  it('outlines the layer of every dataset that has it, each placed as its dataset is (B reprojected from UTM 33N into the 32N frame)', async () => {
    const frameOrigin: V3 = [500050, 5400050, 400];
    const frame = { def: crsDefinition({ epsg: 32632 })!, origin: frameOrigin };
    const bIn32: V3 = [500400, 5400050, 410];
    const bIn33 = [...proj4(U32, U33).forward([bIn32[0], bIn32[1]]), 410] as V3;
    const a = dataset('a', [500050, 5400050, 400], { epsg: 32632 }, true, frame);
    const b = dataset('b', bIn33, { epsg: 32633 }, true, frame);
    const c = dataset('c', [500700, 5400050, 400], { epsg: 32632 }, false, frame);
    expect(b.placement.reprojected).toBe(true);
    let changed = 0;
    const view = new RegionsView(() => changed++);
    view.show('change', [a, b, c]);
    for (let i = 0; i < 100 && view.vertices < 16; i++) await new Promise((r) => setTimeout(r, 20));
    expect(view.stats()).toMatchObject({ layer: 'change@v1', regions: 2, vertices: 16, error: null, datasets: ['a', 'b'] });
    expect(asked.filter((u) => u.endsWith('/regions')).sort()).toEqual(['/api/datasets/a/layers/change/regions', '/api/datasets/b/layers/change/regions']);
    const drawn = view.group.children.map((g) => (g.children[0] as THREE.LineSegments).geometry.getAttribute('position').array as Float32Array);
    expect(drawn).toHaveLength(2);
    // A (the frame's CRS): its vertices shifted by the scene origin
    const ring = (q: V3) => [[q[0] - 10, q[1] - 10], [q[0] + 10, q[1] - 10], [q[0] + 10, q[1] + 10], [q[0] - 10, q[1] + 10]];
    for (const [k, [x, y]] of ring([500050, 5400050, 400]).entries()) {
      expect(drawn[0][6 * k]).toBeCloseTo(x - frameOrigin[0], 3); expect(drawn[0][6 * k + 1]).toBeCloseTo(y - frameOrigin[1], 3); expect(drawn[0][6 * k + 2]).toBeCloseTo(0, 3);
    }
    // B: where proj4 puts its 33N vertices in 32N (within the placement's bound), 350 m east of A, not 441 km off
    const to32 = proj4(U33, U32);
    for (const [k, [x, y]] of ring(bIn33).entries()) {
      const [X, Y] = to32.forward([x, y]);
      expect(Math.hypot(drawn[1][6 * k] - (X - frameOrigin[0]), drawn[1][6 * k + 1] - (Y - frameOrigin[1]))).toBeLessThan(b.placement.errorM + 1e-3);
      expect(drawn[1][6 * k + 2]).toBeCloseTo(10, 3);
    }
    expect(drawn[1][0]).toBeGreaterThan(300);
    // a hidden dataset's outlines hide with it; another layer name drops them all, and says none has it
    (b.member as { visible: boolean }).visible = false;
    view.follow();
    expect(view.group.children.map((g) => g.visible)).toEqual([true, false]);
    view.show('nothing', [a, b, c]);
    expect(view.stats()).toMatchObject({ layer: null, regions: 0, vertices: 0, error: 'no layer "nothing"' });
    expect(changed).toBeGreaterThan(0);
  });
});
