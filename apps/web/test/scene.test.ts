/**
 * Several datasets in one scene, in Node (no browser, no three.js): one traversal and one point budget across
 * them (the largest errors win whichever dataset they are in), hidden datasets neither drawn nor loaded, one
 * memory account; and the placement of a dataset in another CRS (proj4 + a fitted affine, its error bound).
 */
import proj4 from 'proj4';
import { describe, expect, it } from 'vitest';
import { formatView, parseView, viewFromRenderConfig } from '../src/state.ts';
import type { DatasetInfo, HierarchyNode, HierarchyPage, Vec3 } from '../src/api.ts';
import {
  PointCloudCore, SceneCore, decodePickWindow, invertAffine, multiply, placeDataset, crsDefinition, transformPoint,
  type NodeRequest, type NodeResult, type PayloadLoader, type SharedLoading, type TileSource, type ViewInput, type LayerResult,
} from '../src/core/index.ts';

const SIZE = 64, POINTS = 100;

function info(id: string, x0: number): DatasetInfo {
  return {
    id, name: id, version: 'v1', pointCount: 0, depth: 1, min: [x0, 0, 0], max: [x0 + SIZE, SIZE, SIZE], scale: [0.01, 0.01, 0.01], offset: [0, 0, 0],
    cube: { min: [x0, 0, 0], size: [SIZE, SIZE, SIZE] }, gridSize: 128, dimensions: [], crs: { epsg: 32632 }, urls: { hierarchy: '/h', node: '/n/{key}' },
  };
}

/** Root and 8 children filling the cube of a dataset starting at x0. */
function octree(x0: number): HierarchyNode[] {
  const out: HierarchyNode[] = [{ key: 'r', numPoints: POINTS, min: [x0, 0, 0], max: [x0 + SIZE, SIZE, SIZE], spacing: 0.5, geometricError: 0.5, childMask: 0xff, byteSize: 1 }];
  const h = SIZE / 2;
  for (let d = 0; d < 8; d++) {
    const min: Vec3 = [x0 + (d & 4 ? h : 0), d & 2 ? h : 0, d & 1 ? h : 0];
    out.push({ key: `r${d}`, numPoints: POINTS, min, max: [min[0] + h, min[1] + h, min[2] + h], spacing: 0.25, geometricError: 0.25, childMask: 0, byteSize: 1 });
  }
  return out;
}

function source(id: string, nodes: HierarchyNode[]): TileSource {
  return {
    async hierarchy(key): Promise<HierarchyPage> { return { root: key, depth: 8, nodes: nodes.filter((n) => n.key.startsWith(key)), more: [] }; },
    nodeUrl: (key) => `${id}:${key}`, layerUrl: () => '', headers: () => ({}),
  };
}

class Loader implements PayloadLoader {
  private waiting: (() => void)[] = [];
  readonly urls: string[] = [];
  get hasRoom(): boolean { return true; }
  loadNode(req: NodeRequest): Promise<NodeResult> {
    this.urls.push(req.url);
    return new Promise((r) => this.waiting.push(() => r({ count: POINTS, positions: new Float32Array(POINTS * 3), rgb: new Uint8Array(POINTS * 3), attrs: {}, bytes: 1 })));
  }
  loadLayer(): Promise<LayerResult> { return Promise.resolve({ columns: null, bytes: 0 }); }
  async flush(): Promise<void> { const w = this.waiting; this.waiting = []; w.forEach((f) => f()); for (let i = 0; i < 5; i++) await Promise.resolve(); }
}

class Cloud extends PointCloudCore<{ visible: boolean }> {
  protected createContent() { return { visible: false }; }
  protected disposeContent() {}
  protected draw(visible: readonly { content?: { visible: boolean } }[], previous: readonly { content?: { visible: boolean } }[]) {
    for (const n of previous) if (n.content) n.content.visible = false;
    for (const n of visible) n.content!.visible = true;
  }
  protected setValues() {}
}

/** A camera in the scene frame at `eye`, a frustum that holds everything. */
function view(eye: Vec3): ViewInput {
  const s = 1 / 400;
  return { viewProjection: [s, 0, 0, 0, 0, s, 0, 0, 0, 0, s, 0, 0, 0, 0, 1], eye, near: 0.1, pixelsPerUnit: 1000 };
}

async function scene(gap = 0) {
  const loader = new Loader();
  const sc = new SceneCore<{ visible: boolean }>(loader);
  const frame = { def: crsDefinition({ epsg: 32632 }), origin: [32, 32, 32] as Vec3 };
  for (const [id, x0] of [['a', 0], ['b', SIZE + gap]] as const) {
    const i = info(id, x0);
    const c = new Cloud(i, source(id, octree(x0)), loader, undefined, sc.shared as SharedLoading<{ visible: boolean }>);
    sc.add(id, c, placeDataset({ crs: i.crs, origin: c.origin, min: i.min, max: i.max }, frame));
    await c.init();
  }
  const run = async (eye: Vec3, budget: number) => {
    for (let k = 0; k < 10; k++) { sc.update(view(eye), { pointBudget: budget, memoryBytes: 1e9, maxSSE: 1 }); await loader.flush(); }
  };
  return { sc, loader, run };
}

describe('viewer core: a scene of several datasets', () => {
  it('shares one point budget across datasets: the nearer dataset refines, the farther one keeps its root', async () => {
    const { sc, run } = await scene(200);
    // eye beside dataset a: its children's errors exceed b's, so the 1 + 8 + 1 node budget goes to a
    await run([-20, 32, 32], 10 * POINTS);
    const [a, b] = sc.members.map((m) => m.cloud);
    expect(a.drawnKeys().sort()).toEqual(['r', 'r0', 'r1', 'r2', 'r3', 'r4', 'r5', 'r6', 'r7']);
    expect(b.drawnKeys()).toEqual(['r']);
    expect(sc.lastStats.pointsDrawn).toBe(10 * POINTS);
    // flown to b: the same budget now refines b (and a keeps its root)
    await run([SIZE + 200 + SIZE + 20, 32, 32], 10 * POINTS);
    expect(b.drawnKeys().length).toBe(9);
    expect(a.drawnKeys()).toEqual(['r']);
    // one memory account for both
    expect(sc.memoryBytes).toBe(a.memoryBytes);
    expect(sc.memoryBytes).toBeGreaterThan(0);
    expect(sc.settled).toBe(true);
  });

  it('a hidden dataset is neither drawn nor loaded', async () => {
    const { sc, loader, run } = await scene();
    sc.members[1].visible = false;
    await run([32, 32, 200], 1e9);
    expect(sc.members[1].cloud.drawnKeys()).toEqual([]);
    expect(loader.urls.filter((u) => u.startsWith('b:'))).toEqual([]);
    sc.members[1].visible = true;
    await run([32, 32, 200], 1e9);
    expect(sc.members[1].cloud.drawnKeys()).toContain('r');
  });

  it('places a dataset of another CRS by reprojection: the affine agrees with proj4 within its stated bound', () => {
    const u32 = '+proj=utm +zone=32 +datum=WGS84 +units=m +no_defs', u33 = '+proj=utm +zone=33 +datum=WGS84 +units=m +no_defs';
    const to33 = proj4(u32, u33);
    const [x0, y0] = to33.forward([500200, 5400000]), [x1, y1] = to33.forward([500500, 5400300]);
    const min: Vec3 = [Math.min(x0, x1), Math.min(y0, y1), 300], max: Vec3 = [Math.max(x0, x1), Math.max(y0, y1), 400];
    const origin = [0, 1, 2].map((i) => Math.round((min[i] + max[i]) / 2)) as Vec3;
    const frameOrigin: Vec3 = [500000, 5400000, 350];
    const p = placeDataset({ crs: { epsg: 32633 }, origin, min, max }, { def: crsDefinition({ epsg: 32632 }), origin: frameOrigin });
    expect(p.reprojected).toBe(true);
    expect(p.note).toBeNull();
    expect(p.errorM).toBeLessThan(0.005); // 300 m, 6° out of zone
    // any point of the box: matrix (local → scene) vs exact proj4, within the bound
    const back = proj4(u33, u32);
    for (const [fx, fy] of [[0.1, 0.9], [0.5, 0.5], [0.77, 0.2]]) {
      const q: Vec3 = [min[0] + fx * (max[0] - min[0]), min[1] + fy * (max[1] - min[1]), 350];
      const s = transformPoint(p.matrix, [q[0] - origin[0], q[1] - origin[1], q[2] - origin[2]]);
      const e = back.forward([q[0], q[1]]);
      expect(Math.hypot(s[0] + frameOrigin[0] - e[0], s[1] + frameOrigin[1] - e[1])).toBeLessThanOrEqual(p.errorM + 1e-6);
      expect(p.toFrame(q).slice(0, 2).map((v, i) => v - e[i]).every((d) => Math.abs(d) < 1e-6)).toBe(true);
    }
    // the inverse and products used to carry the camera into the dataset's frame
    const id = multiply(p.matrix, invertAffine(p.matrix));
    id.forEach((v, i) => expect(v).toBeCloseTo([1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1][i], 9));
    // without a CRS: placed at its own coordinates, and said so
    const none = placeDataset({ crs: {}, origin, min, max }, { def: crsDefinition({ epsg: 32632 }), origin: frameOrigin });
    expect(none.reprojected).toBe(false);
    expect(none.note).toMatch(/no CRS/);
    expect(none.matrix.slice(12, 15)).toEqual([origin[0] - frameOrigin[0], origin[1] - frameOrigin[1], origin[2] - frameOrigin[2]]);
  });

  it('reads the id window: the hit nearest the centre, then the nearest to the camera; nothing drawn is null', () => {
    const w = 5, h = 5, px = new Uint32Array(w * h * 4);
    const f2u = (f: number) => { const d = new DataView(new ArrayBuffer(4)); d.setFloat32(0, f); return d.getUint32(0); };
    const put = (x: number, y: number, slot: number, index: number, depth: number) => { const o = (y * w + x) * 4; px.set([slot + 1, index, f2u(depth), 0], o); };
    expect(decodePickWindow(px, w, h)).toBeNull();
    put(0, 0, 3, 77, 0.1); // a corner, nearest the camera
    expect(decodePickWindow(px, w, h)).toMatchObject({ slot: 3, index: 77 });
    put(2, 3, 1, 5, 0.9); // one pixel above the centre (GL rows run bottom-up)
    put(1, 2, 2, 6, 0.5); // one pixel left of it: as near, nearer the camera
    expect(decodePickWindow(px, w, h)).toMatchObject({ slot: 2, index: 6, dx: -1, dy: 0 });
    put(2, 2, 0, 4_000_000_000, 0.99); // the centre wins whatever its depth; indices use all 32 bits
    expect(decodePickWindow(px, w, h)).toMatchObject({ slot: 0, index: 4_000_000_000, dx: 0, dy: 0 });
  });
});

describe('per-dataset styles in the link', () => {
  it('dstyle= keeps each dataset\'s colour style, point size and attribute; the render configuration\'s datasets set them', () => {
    const v = { ...parseView('#ws=w1'), dsStyles: { 'scene-b': { style: 'elevation' as const, size: 3 }, 'scene-c': { size: 0.5 }, d9: { style: 'attribute' as const, attribute: 'change.change_distance' } } };
    const hash = formatView(v);
    expect(hash).toContain('dstyle=scene-b:elevation:3,scene-c:-:0.5,d9:attribute:-:change.change_distance');
    expect(parseView(hash).dsStyles).toEqual(v.dsStyles);
    // unknown styles and bad sizes are left out, not guessed
    expect(parseView('#dstyle=a:plaid:-1,b:intensity:x,c').dsStyles).toEqual({ b: { style: 'intensity' } });
    expect(parseView('#style=rgb').dsStyles).toEqual({});
    const rc = viewFromRenderConfig(parseView(''), { datasets: { 'scene-b': { style: 'classification', pointSize: 2 }, bad: 3 } });
    expect(rc.dsStyles).toEqual({ 'scene-b': { style: 'classification', size: 2 } });
  });
});
