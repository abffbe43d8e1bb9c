/**
 * The viewer core in Node, without a browser or three.js: a renderer of plain objects, a hierarchy and
 * payloads from memory, a loader that answers when the test says so, and a clock the test advances.
 */
import { describe, expect, it } from 'vitest';
import type { DatasetInfo, HierarchyNode, HierarchyPage, LayerInfo, Vec3 } from '../src/api.ts';
import {
  NO_DATA_VALUE, NodeCache, NodeState, OctreeNode, PointCloudCore, RETRIES, fillValues,
  type Budgets, type LayerRequest, type LayerResult, type NodeRequest, type NodeResult, type PayloadLoader, type TileSource, type ValueSource, type ViewInput,
} from '../src/core/index.ts';

const SIZE = 64;
const POINTS = 100;
const LAYER: LayerInfo = {
  name: 'sor', version: 'v1', pointCount: 0, nodeCount: 0, url: '/layers/sor/{key}',
  attributes: [{ name: 'outlier', type: 'u8', min: 0, max: 1, noData: 255 }],
};
const INFO: DatasetInfo = {
  id: 'demo', name: 'demo', version: 'v1', pointCount: 0, depth: 2, min: [0, 0, 0], max: [SIZE, SIZE, SIZE],
  scale: [0.01, 0.01, 0.01], offset: [0, 0, 0], cube: { min: [0, 0, 0], size: [SIZE, SIZE, SIZE] }, gridSize: 128,
  dimensions: [{ name: 'intensity', type: 'u16', min: 0, max: 65535 }], crs: {}, layers: [LAYER],
  urls: { hierarchy: '/h', node: '/n/{key}' },
};

/** A full octree of `depth` levels below the root, POINTS points per node, data filling each node's cube. */
function octree(depth: number): HierarchyNode[] {
  const out: HierarchyNode[] = [];
  const walk = (key: string, min: Vec3, size: number) => {
    const level = key.length - 1;
    const spacing = SIZE / 128 / 2 ** level;
    out.push({ key, numPoints: POINTS, min, max: [min[0] + size, min[1] + size, min[2] + size], spacing, geometricError: spacing, childMask: level < depth ? 0xff : 0, byteSize: 1 });
    if (level === depth) return;
    const h = size / 2;
    for (let d = 0; d < 8; d++) walk(key + d, [min[0] + (d & 4 ? h : 0), min[1] + (d & 2 ? h : 0), min[2] + (d & 1 ? h : 0)], h);
  };
  walk('r', [0, 0, 0], SIZE);
  return out;
}

/** Pages from memory: the page of `key` holds its subtree down to `pageDepth` levels below it. */
function source(nodes: HierarchyNode[], pageDepth = 8, fail: (key: string) => boolean = () => false): TileSource & { pages: string[] } {
  const pages: string[] = [];
  return {
    pages,
    async hierarchy(key): Promise<HierarchyPage> {
      pages.push(key);
      if (fail(key)) throw new Error('HTTP 503');
      const inPage = nodes.filter((n) => n.key.startsWith(key) && n.key.length - key.length <= pageDepth);
      const more = inPage.filter((n) => n.key.length - key.length === pageDepth && n.childMask).map((n) => n.key);
      return { root: key, depth: pageDepth, nodes: inPage, more };
    },
    nodeUrl: (key) => `node:${key}`,
    layerUrl: (layer, key) => `layer:${layer.name}/${key}`,
    headers: () => ({}),
  };
}

/** Answers loads when `flush` is called: a node's points, or an error for the keys `failNode` names. */
class FakeLoader implements PayloadLoader {
  private waiting: (() => void)[] = [];
  private nodes = 0;
  failNode: (key: string) => boolean = () => false;
  failLayer: (key: string) => boolean = () => false;
  constructor(readonly capacity = 4) {}
  get hasRoom(): boolean { return this.nodes < this.capacity; }
  loadNode(req: NodeRequest): Promise<NodeResult> {
    const key = req.url.slice('node:'.length);
    this.nodes++;
    return this.later(() => { this.nodes--; return this.failNode(key)
      ? { count: 0, positions: new Float32Array(0), rgb: new Uint8Array(0), attrs: {}, bytes: 0, error: `HTTP 503 for ${req.url}` }
      : { count: POINTS, positions: new Float32Array(POINTS * 3), rgb: new Uint8Array(POINTS * 3), attrs: { intensity: new Uint16Array(POINTS).fill(7) }, bytes: 1000 }; });
  }
  loadLayer(req: LayerRequest): Promise<LayerResult> {
    const key = req.url.slice(req.url.indexOf('/') + 1);
    return this.later(() => this.failLayer(key)
      ? { columns: null, bytes: 0, error: 'HTTP 503' }
      : { columns: { outlier: Uint8Array.from({ length: req.count }, (_, i) => (i % 2 ? 1 : 255)) }, bytes: req.count + 24 });
  }
  private later<T>(answer: () => T): Promise<T> { return new Promise((resolve) => this.waiting.push(() => resolve(answer()))); }
  /** Answers every load waiting, then lets the core react. */
  async flush(): Promise<void> {
    const w = this.waiting; this.waiting = [];
    for (const f of w) f();
    for (let i = 0; i < 5; i++) await Promise.resolve();
  }
}

/** A clock of the test's own: timers run when `advance` passes their time. */
class Clock {
  now = 0;
  readonly delays: number[] = [];
  private timers: { at: number; f: () => void }[] = [];
  readonly timer = (f: () => void, ms: number) => { this.delays.push(ms); this.timers.push({ at: this.now + ms, f }); };
  advance(ms: number): void {
    this.now += ms;
    const due = this.timers.filter((t) => t.at <= this.now);
    this.timers = this.timers.filter((t) => t.at > this.now);
    for (const t of due) t.f();
  }
}

interface Content { key: string; visible: boolean; values?: Float32Array; disposed?: boolean }

/** The renderer: plain objects that record what the core asked of them. */
class TestCloud extends PointCloudCore<Content> {
  readonly disposed: string[] = [];
  readonly valueCalls: { key: string; source: ValueSource | null }[] = [];
  protected createContent(n: OctreeNode<Content>): Content { return { key: n.key, visible: false }; }
  protected disposeContent(n: OctreeNode<Content>, c: Content): void { c.disposed = true; this.disposed.push(n.key); }
  protected draw(visible: readonly OctreeNode<Content>[], previous: readonly OctreeNode<Content>[]): void {
    for (const n of previous) if (n.content) n.content.visible = false;
    for (const n of visible) n.content!.visible = true;
  }
  protected setValues(n: OctreeNode<Content>, source: ValueSource | null): void {
    this.valueCalls.push({ key: n.key, source });
    const c = n.content!;
    if (!source) return;
    if (!c.values) { c.values = new Float32Array(n.data!.count); this.cache.charge(n, c.values.byteLength); }
    fillValues(c.values, source);
  }
  visibleContent(): string[] { return [...this.nodes.values()].filter((n) => n.content?.visible).map((n) => n.key).sort(); }
}

/** Eye in the cloud's local frame (origin at the data centre); a frustum that holds the whole cloud. */
function view(eye: Vec3): ViewInput {
  const s = 1 / 200;
  return { viewProjection: [s, 0, 0, 0, 0, s, 0, 0, 0, 0, s, 0, 0, 0, 0, 1], eye, near: 0.1, pixelsPerUnit: 1000 };
}
const BIG: Budgets = { pointBudget: 1e9, memoryBytes: 1e9, maxSSE: 1 };

async function open(opts: { nodes?: HierarchyNode[]; src?: ReturnType<typeof source>; loader?: FakeLoader } = {}) {
  const clock = new Clock();
  const loader = opts.loader ?? new FakeLoader();
  const src = opts.src ?? source(opts.nodes ?? octree(2));
  const cloud = new TestCloud(INFO, src, loader, clock.timer);
  let changes = 0;
  cloud.onChange = () => { changes++; };
  await cloud.init();
  /** Frames until nothing more happens (at most 50). */
  const run = async (eye: Vec3, b: Budgets) => {
    for (let i = 0; i < 50; i++) {
      const before = changes;
      cloud.update(view(eye), b);
      await loader.flush();
      if (changes === before && cloud.settled) return;
    }
  };
  return { cloud, loader, clock, src, run };
}

describe('viewer core: traversal', () => {
  it('loads and draws in screen-space-error order and stops at the point budget', async () => {
    const { cloud, run } = await open({ nodes: octree(1) });
    // Eye off the cube's (−x, −y, −z) corner: child 0 is 8 m away, 2 (y+) 21.5 m, 1 (z+) 31 m, 3 36.9 m, 4 40 m…
    await run([-40, -20, -30], { pointBudget: 5 * POINTS, memoryBytes: 1e9, maxSSE: 1 });
    expect(cloud.requested).toEqual(['r', 'r0', 'r2', 'r1', 'r3']);
    expect(cloud.drawnKeys()).toEqual(['r', 'r0', 'r2', 'r1', 'r3']);
    expect(cloud.visibleContent()).toEqual(['r', 'r0', 'r1', 'r2', 'r3']);
    expect(cloud.lastStats).toEqual({ pointsDrawn: 5 * POINTS, nodesDrawn: 5, maxLevelDrawn: 1, wanted: 0 });
    expect(cloud.settled).toBe(true);
    // The SSE limit: from far away the root alone is fine enough; the others are hidden, not unloaded.
    await run([-40000, 0, 0], BIG);
    expect(cloud.drawnKeys()).toEqual(['r']);
    expect(cloud.visibleContent()).toEqual(['r']);
    expect(cloud.loadedCount).toBe(5);
  });

  it('refines where the error on screen exceeds the max SSE, nearest first', async () => {
    const { cloud, run } = await open();
    // max SSE 20 px: the root (62 px) and child 0 (31 px) refine, the farther children (≤ 12 px) do not.
    await run([-40, -20, -30], { pointBudget: 1e9, memoryBytes: 1e9, maxSSE: 20 });
    const near = ['0', '2', '1', '3', '4', '6', '5', '7'];
    expect(cloud.requested).toEqual(['r', ...near.map((d) => `r${d}`), ...near.map((d) => `r0${d}`)]);
    expect(cloud.drawnKeys().sort()).toEqual(['r', ...near.map((d) => `r${d}`), ...near.map((d) => `r0${d}`)].sort());
    expect(cloud.lastStats.maxLevelDrawn).toBe(2);
  });

  it('fetches a deeper hierarchy page when the traversal reaches it', async () => {
    const { cloud, src, run } = await open({ src: source(octree(2), 1) });
    expect(src.pages).toEqual(['r']);
    await run([-40, -20, -30], { pointBudget: 3 * POINTS, memoryBytes: 1e9, maxSSE: 1 });
    expect(src.pages).toEqual(['r', 'r0', 'r2']); // r0 and r2 are drawn and refine; each page is fetched once
    expect(cloud.nodes.has('r00')).toBe(true);
    expect(cloud.drawnKeys()).toEqual(['r', 'r0', 'r00']);
  });
});

describe('viewer core: memory', () => {
  it('evicts the nodes drawn longest ago, never one drawn this frame, until the budget holds', () => {
    const cache = new NodeCache();
    const frame = { cube: INFO.cube, origin: [32, 32, 32] as Vec3 };
    const nodes = octree(1).map((h) => new OctreeNode<null>(h, undefined, frame));
    const drawnAt = [9, 3, 7, 1, 9, 5, 2, 8, 4]; // r, r0…r7
    nodes.forEach((n, i) => { n.state = NodeState.Loaded; n.lastVisible = drawnAt[i]; cache.charge(n, 100); });
    const unloaded: string[] = [];
    const unload = (n: OctreeNode<null>) => { unloaded.push(n.key); n.state = NodeState.None; cache.release(n); };
    cache.evict(nodes, 9, 1000, unload);
    expect(unloaded).toEqual([]); // 900 bytes fit
    cache.evict(nodes, 9, 450, unload);
    expect(unloaded).toEqual(['r2', 'r5', 'r0', 'r7', 'r4']); // drawn at 1, 2, 3, 4, 5
    expect(cache.bytes).toBe(400);
    cache.evict(nodes, 9, 0, unload); // r and r3 were drawn this frame: kept, over budget or not
    expect(unloaded.slice(5)).toEqual(['r1', 'r6']);
    expect(cache.bytes).toBe(200);
  });

  it('counts what nodes and their value buffers hold and unloads the least recently drawn past the budget', async () => {
    const { cloud, run } = await open({ nodes: octree(1) });
    const perNode = POINTS * 3 * 4 + POINTS * 3 + POINTS * 2; // positions, rgb, intensity
    const near: Vec3 = [-40, -20, -30], far: Vec3 = [40, 20, 30];
    await run(near, { pointBudget: 5 * POINTS, memoryBytes: 1e9, maxSSE: 1 });
    expect(cloud.memoryBytes).toBe(5 * perNode);
    cloud.setValue('intensity');
    const withValues = perNode + POINTS * 4;
    expect(cloud.memoryBytes).toBe(5 * withValues);
    await run(near, { pointBudget: 3 * POINTS, memoryBytes: 1e9, maxSSE: 1 }); // r1 and r3 drawn longer ago now
    expect(cloud.visibleContent()).toEqual(['r', 'r0', 'r2']);
    // The other corner under a budget 1.5 nodes short: r1 and r3 go (drawn longest ago), then it fits; r0 and
    // r2 go to make room for r7 (estimated at 4000 bytes); r5 does not fit beside r and r7, which are drawn.
    await run(far, { pointBudget: 5 * POINTS, memoryBytes: 3.5 * withValues, maxSSE: 1 });
    expect(cloud.disposed).toEqual(['r1', 'r3', 'r0', 'r2']);
    expect(cloud.drawnKeys()).toEqual(['r', 'r7']);
    expect(cloud.memoryBytes).toBe(2 * withValues);
    expect(cloud.nodes.get('r1')!.state).toBe(NodeState.None);
    // More memory: the far corner loads; going back, the evicted nodes are requested anew.
    await run(far, { pointBudget: 5 * POINTS, memoryBytes: 1e9, maxSSE: 1 });
    expect(cloud.drawnKeys()).toEqual(['r', 'r7', 'r5', 'r6', 'r4']); // the mirror image of the near order
    await run(near, { pointBudget: 5 * POINTS, memoryBytes: 1e9, maxSSE: 1 });
    expect(cloud.requested.filter((k) => k === 'r1' || k === 'r3')).toEqual(['r1', 'r3', 'r1', 'r3']);
    expect(cloud.nodes.get('r1')!.content!.values![0]).toBe(7);
  });

  it('stops requesting at the memory budget; flown elsewhere, drops what is out of sight for the new area', async () => {
    const { cloud, run } = await open({ nodes: octree(1), loader: new FakeLoader(1) });
    // A node is estimated at 40 bytes a point before it loads (4000 here) and holds 1700 once loaded: the sixth
    // (r4) would not fit. Eviction past the budget alone never runs here (8500 < 12000).
    const b = { pointBudget: 6 * POINTS, memoryBytes: 12000, maxSSE: 1 };
    await run([-40, -20, -30], b);
    expect(cloud.requested).toEqual(['r', 'r0', 'r2', 'r1', 'r3']);
    expect(cloud.memoryBytes).toBe(8500);
    expect(cloud.queue.memoryBlocked).toBe(true);
    expect(cloud.settled).toBe(true);
    // Fly to the other corner: r7, r5, r6 and r4 are wanted, r and r3 drawn. The near nodes out of sight go,
    // one per new node, until nothing but what is drawn is left to evict.
    await run([40, 20, 30], b);
    expect(cloud.requested.slice(5)).toEqual(['r7', 'r5', 'r6']);
    expect(cloud.disposed.slice().sort()).toEqual(['r0', 'r1', 'r2']); // drawn in the same frames: any order
    expect(cloud.drawnKeys()).toEqual(['r', 'r7', 'r5', 'r6', 'r3']);
    expect(cloud.memoryBytes).toBe(8500);
    expect(cloud.queue.memoryBlocked).toBe(true); // r4: the budget is spent on what is drawn
    expect(cloud.settled).toBe(true);
  });

  it('makes room for a wanted node from what is not drawn, deepest first, never what is drawn or just arrived', () => {
    const cache = new NodeCache();
    const frame = { cube: INFO.cube, origin: [32, 32, 32] as Vec3 };
    const nodes = octree(2).filter((h) => h.key.length <= 2 || h.key.startsWith('r0')).map((h) => new OctreeNode<null>(h, undefined, frame));
    const at = (k: string) => nodes.find((n) => n.key === k)!;
    for (const n of nodes) { n.state = NodeState.Loaded; n.lastVisible = 4; cache.charge(n, 100); }
    for (const k of ['r', 'r1', 'r2']) at(k).lastVisible = 5; // drawn this frame
    at('r3').lastVisible = -1; at('r3').loadedFrame = 5; // arrived after this frame's traversal, not drawn yet
    const unloaded: string[] = [];
    const unload = (n: OctreeNode<null>) => { unloaded.push(n.key); n.state = NodeState.None; cache.release(n); };
    expect(cache.evict(nodes, 5, 1800 - 400, unload)).toBe(true); // 400 more to fit in 1800
    expect(unloaded).toEqual(['r00', 'r01', 'r02']); // r0's children before r0
    expect(cache.evict(nodes, 5, 1800 - 1500, unload)).toBe(false); // only r, r1, r2 and r3 are left
    expect(unloaded.slice(3)).toEqual(['r03', 'r04', 'r05', 'r06', 'r07', 'r0', 'r4', 'r5', 'r6', 'r7']);
    expect(cache.bytes).toBe(400);
  });
});

describe('viewer core: retries', () => {
  it('a node that keeps failing is tried again after 1, 2 and 4 s, then left out; one that heals is drawn', async () => {
    const loader = new FakeLoader();
    let r0Failures = 0;
    loader.failNode = (k) => k === 'r3' || (k === 'r0' && ++r0Failures <= 2);
    const { cloud, clock, run } = await open({ nodes: octree(1), loader });
    const eye: Vec3 = [-40, -20, -30], b = { pointBudget: 5 * POINTS, memoryBytes: 1e9, maxSSE: 1 };
    await run(eye, b);
    expect(cloud.settled).toBe(false); // retries are due
    for (const wait of [1000, 2000, 4000, 8000]) { clock.advance(wait); await run(eye, b); }
    expect(clock.delays).toEqual([1000, 1000, 2000, 2000, 4000]); // r0, r3, r0, r3, r3
    expect(cloud.requested.filter((k) => k === 'r0')).toHaveLength(3);
    expect(cloud.requested.filter((k) => k === 'r3')).toHaveLength(1 + RETRIES);
    expect(cloud.nodes.get('r3')!.state).toBe(NodeState.Failed);
    expect(cloud.drawnKeys()).toEqual(['r', 'r0', 'r2', 'r1']);
    expect(cloud.settled).toBe(true);
  });

  it('a hierarchy page that keeps failing is retried on the same schedule, then its node is a leaf', async () => {
    const src = source(octree(2), 1, (k) => k === 'r0');
    const { cloud, clock, run } = await open({ src });
    const eye: Vec3 = [-40, -20, -30], b = { pointBudget: 3 * POINTS, memoryBytes: 1e9, maxSSE: 1 };
    await run(eye, b);
    for (const wait of [1000, 2000, 4000, 8000]) { clock.advance(wait); await run(eye, b); }
    expect(src.pages.filter((k) => k === 'r0')).toHaveLength(1 + RETRIES);
    expect(src.pages.filter((k) => k !== 'r0')).toEqual(['r', 'r2']);
    expect(clock.delays).toEqual([1000, 2000, 4000]);
    expect(cloud.nodes.get('r0')!.hierarchyPending).toBe(false);
    expect(cloud.drawnKeys()).toEqual(['r', 'r0', 'r2']); // r0 drawn as a leaf, the budget goes to r2
    expect(cloud.settled).toBe(true);
  });

  it('layer columns come through the loader once per node; failures are retried, then drawn as no data', async () => {
    const loader = new FakeLoader(1);
    loader.failLayer = (k) => k === 'r';
    const { cloud, clock, run } = await open({ nodes: octree(1), loader });
    const eye: Vec3 = [-40, -20, -30], b = { pointBudget: 3 * POINTS, memoryBytes: 1e9, maxSSE: 1 };
    await run(eye, b);
    cloud.setValue('sor.outlier');
    // All three at once, and node loads still have their room: layers do not hold back refinement.
    expect(cloud.layerRequested).toEqual(['sor/r', 'sor/r0', 'sor/r2']);
    expect(loader.hasRoom).toBe(true);
    await run(eye, b);
    for (const wait of [1000, 2000, 4000, 8000]) { clock.advance(wait); await run(eye, b); }
    expect(clock.delays).toEqual([1000, 2000, 4000]);
    expect(cloud.layerRequested.filter((k) => k === 'sor/r')).toHaveLength(1 + RETRIES);
    expect(cloud.layerRequested.filter((k) => k !== 'sor/r').sort()).toEqual(['sor/r0', 'sor/r2']);
    expect(cloud.requested).toEqual(['r', 'r0', 'r2']); // no geometry refetched for a layer
    const r0 = cloud.nodes.get('r0')!.content!.values!, root = cloud.nodes.get('r')!.content!.values!;
    const noData = Math.fround(NO_DATA_VALUE);
    expect([r0[0], r0[1]]).toEqual([noData, 1]); // 255 is the layer's no-data value
    expect(root.every((v) => v === noData)).toBe(true);
    expect(cloud.settled).toBe(true);
    // Another attribute and back: the columns are kept, nothing is fetched again.
    cloud.setValue('intensity');
    expect(cloud.nodes.get('r0')!.content!.values![0]).toBe(7);
    cloud.setValue('sor.outlier');
    await run(eye, b);
    expect(cloud.layerRequested).toHaveLength(3 + RETRIES);
  });
});
