/**
 * readers.dataset → filters → writers.attributes on a real dataset ingested into a temporary store:
 * the layer's values per node equal a recomputation from the node's own points; bbox subsets; failed and
 * stopped runs leave nothing; re-runs replace; bad plans give clear errors; the real filters.outliers.
 */
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import zlib from 'node:zlib';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { z } from 'zod';
import { decodeNode } from '@vantage/codec';
import { ingest } from '@vantage/lod';
import { Store, type DatasetMeta, type LayerMeta } from '@vantage/store';
import { Engine, PlanError, RunStoppedError, builtinRegistry, defineNode, type PointPackage, type RunSummary } from '../src/index.ts';
import { planDatasetRead } from '../src/nodes/dataset-selection.ts';
import { sharedData } from '../../../tests/data.ts';

const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-dataset-'));
const storeDir = path.join(tmp, 'store');
const sleep = (ms: number) => new Promise((r) => setTimeout(r, ms));

/** Test filter: heightClass = floor((z - base) / step) (u8), height = z - base (f32). Optionally slow or failing. */
const heightClass = defineNode({
  type: 'filters.heightclass', kind: 'filter', description: 'height classes from Z (test)', inputs: { in: 'points' }, outputs: { out: 'points' },
  requires: [], produces: ['heightClass', 'height'],
  options: z.object({ base: z.number(), step: z.number().positive(), delayMs: z.number().default(0), failAt: z.number().int().optional() }).strict(),
  create(o) {
    let scale: number[], offset: number[];
    return {
      open(i) {
        scale = i.in.scale; offset = i.in.offset;
        return { out: { ...i.in, dimensions: [...i.in.dimensions, { name: 'heightClass', type: 'u8' as const }, { name: 'height', type: 'f32' as const, description: 'height above base' }] } };
      },
      async run(io) {
        let k = 0;
        for await (const pkg of io.input()) {
          if (o.failAt !== undefined && ++k >= o.failAt) throw new Error('heightclass failed on purpose');
          if (o.delayMs) await sleep(o.delayMs);
          const hc = new Uint8Array(pkg.count), h = new Float32Array(pkg.count);
          for (let i = 0; i < pkg.count; i++) {
            const z = pkg.Z[i] * scale[2] + offset[2];
            h[i] = z - o.base;
            hc[i] = Math.min(254, Math.max(0, Math.floor((z - o.base) / o.step)));
          }
          pkg.attributes.heightClass = hc;
          pkg.attributes.height = h;
          await io.emit(pkg);
        }
      },
    };
  },
});

/** Test filters that break the writer's contract: drop every other point (count kept as an upper bound), reverse packages. */
const dropOdd = defineNode({
  type: 'filters.dropodd', kind: 'filter', description: 'drops odd points (test)', inputs: { in: 'points' }, outputs: { out: 'points' }, requires: [], produces: [],
  options: z.object({}).strict(),
  create() {
    return {
      open: (i) => ({ out: i.in }),
      async run(io) {
        let start = 0, seq = 0;
        for await (const p of io.input()) {
          const keep = Math.ceil(p.count / 2);
          const pick = <T extends { length: number; [i: number]: unknown }>(a: T): T => { const r = new (a.constructor as new (n: number) => T)(keep); for (let i = 0; i < keep; i++) r[i] = a[2 * i]; return r; };
          const attributes: PointPackage['attributes'] = {};
          for (const [k, a] of Object.entries(p.attributes)) attributes[k] = pick(a as never);
          await io.emit({ seq: seq++, start, count: keep, X: pick(p.X), Y: pick(p.Y), Z: pick(p.Z), attributes });
          start += keep;
        }
      },
    };
  },
});
const reverse = defineNode({
  type: 'filters.reverse', kind: 'filter', description: 'reverses each package (test)', inputs: { in: 'points' }, outputs: { out: 'points' }, requires: [], produces: [],
  options: z.object({}).strict(),
  create() {
    return {
      open: (i) => ({ out: i.in }),
      async run(io) {
        for await (const p of io.input()) {
          p.X.reverse(); p.Y.reverse(); p.Z.reverse();
          for (const a of Object.values(p.attributes)) a.reverse();
          await io.emit(p);
        }
      },
    };
  },
});
/** Collects attributes by stream index (to compare a real filter's output with the stored layer). */
const captured = new Map<string, Map<string, number[]>>();
const capture = defineNode({
  type: 'writers.capture', kind: 'writer', description: 'collects attributes by stream index (test)', inputs: { in: 'points' }, outputs: {}, requires: [], produces: [],
  options: z.object({ name: z.string(), attributes: z.array(z.string()) }).strict(),
  create(o) {
    return {
      open: () => ({}),
      async run(io) {
        const m = new Map(o.attributes.map((a) => [a, [] as number[]]));
        for await (const p of io.input()) for (const a of o.attributes) { const arr = m.get(a)!; const src = p.attributes[a]; for (let i = 0; i < p.count; i++) arr[p.start + i] = Number(src[i]); }
        captured.set(o.name, m);
      },
    };
  },
});

const registry = builtinRegistry();
for (const d of [heightClass, dropOdd, reverse, capture]) registry.register(d as never);
const engine = new Engine({ registry, threads: 2, memoryBudget: 512 * 2 ** 20, tmpRoot: tmp });

let meta: DatasetMeta;
const DS = 'autzen';

beforeAll(async () => {
  // Small leaves and grids: many nodes of very different sizes (packages split big nodes and share small ones).
  const r = await ingest(storeDir, [sharedData('pdal/autzen_trim.las')], { id: DS, maxLeafPoints: 4_000, gridSize: 32, workers: 2 });
  meta = r.dataset;
}, 120_000);

afterAll(async () => {
  await engine.close();
  fs.rmSync(tmp, { recursive: true, force: true });
});

function plan(opts: { read?: Record<string, unknown>; filters?: { type: string; options?: Record<string, unknown> }[]; write?: Record<string, unknown>; writeType?: string; maxPackagePoints?: number }) {
  const nodes = [
    { id: 'read', type: 'readers.dataset', options: { store: storeDir, dataset: DS, ...opts.read } },
    ...(opts.filters ?? []).map((f, i) => ({ id: `f${i}`, type: f.type, options: f.options ?? {} })),
    { id: 'write', type: opts.writeType ?? 'writers.attributes', options: { store: storeDir, layer: 'heights', ...opts.write } },
  ];
  return {
    settings: { maxPackagePoints: opts.maxPackagePoints ?? 3_000 },
    nodes,
    connections: nodes.slice(1).map((n, i) => ({ from: nodes[i].id, to: n.id })),
  };
}

const hcFilter = (step: number, extra: Record<string, unknown> = {}) => ({ type: 'filters.heightclass', options: { base: Math.floor(meta.min[2]), step, ...extra } });

function withStore<T>(f: (s: Store) => T): T {
  const s = Store.open(storeDir, { create: false });
  try { return f(s); } finally { s.close(); }
}

function decodeStoredNode(s: Store, key: string) {
  const n = s.node(DS, key)!;
  return decodeNode(new Uint8Array(zlib.brotliDecompressSync(s.readNodePayload(DS, n))));
}

/** Every node's layer columns against the values recomputed from the node's own points. */
function checkHeights(step: number, inside: (x: number, y: number) => boolean = () => true, maxLevel = Infinity): { withValue: number; nodesCovered: number } {
  const base = Math.floor(meta.min[2]);
  return withStore((s) => {
    let withValue = 0, nodesCovered = 0;
    for (const n of s.nodes(DS)) {
      if (!n.numPoints) continue;
      const c = decodeStoredNode(s, n.key);
      const l = s.layerNode(DS, 'heights', n.key)!;
      expect(l.count).toBe(n.numPoints);
      const hc = l.attributes.heightClass as Uint8Array, h = l.attributes.height as Float32Array;
      expect(hc).toBeInstanceOf(Uint8Array);
      expect(h).toBeInstanceOf(Float32Array);
      if (l.covered) nodesCovered++;
      let bad = 0;
      for (let i = 0; i < c.count; i++) {
        const x = c.X[i] * meta.scale[0] + meta.offset[0], y = c.Y[i] * meta.scale[1] + meta.offset[1], zr = c.Z[i] * meta.scale[2] + meta.offset[2];
        if (n.level <= maxLevel && inside(x, y)) {
          withValue++;
          if (hc[i] !== Math.min(254, Math.max(0, Math.floor((zr - base) / step))) || h[i] !== Math.fround(zr - base)) bad++;
        } else if (hc[i] !== 255 || !Number.isNaN(h[i])) bad++;
      }
      expect(bad, `wrong layer values in node ${n.key}`).toBe(0);
    }
    return { withValue, nodesCovered };
  });
}

function layerFolders(m: DatasetMeta): string[] {
  const d = path.join(storeDir, 'datasets', m.dir, 'layers');
  return fs.existsSync(d) ? fs.readdirSync(d).sort() : [];
}
const workFolders = () => fs.readdirSync(path.join(storeDir, 'tmp')).filter((n) => n.includes('-layer-'));

async function runToEnd(p: unknown): Promise<RunSummary> {
  return engine.start(p).done;
}

describe('readers.dataset → filter → writers.attributes', () => {
  let first: LayerMeta;

  it('stores a layer whose values per node match a recomputation from the node\'s own points', async () => {
    const summary = await runToEnd(plan({ filters: [hcFilter(5)], write: { provenance: { process: 'heights-5m' } } }));
    expect(summary.state).toBe('succeeded');
    expect(summary.results.read).toMatchObject({ dataset: DS, points: meta.pointCount });
    expect(summary.results.write).toMatchObject({ layer: 'heights', points: meta.pointCount, attributes: ['heightClass', 'height'] });
    const layers = withStore((s) => s.listLayers(DS));
    expect(layers.map((l) => l.name)).toEqual(['heights']);
    first = layers[0];
    expect(first.datasetDir).toBe(meta.dir);
    expect(first.pointCount).toBe(meta.pointCount);
    // The plan as it ran (options with their defaults) plus what the caller added.
    const prov = first.provenance as { process: string; plan: { nodes: { id: string; type: string; options: Record<string, unknown> }[] } };
    expect(prov.process).toBe('heights-5m');
    expect(prov.plan.nodes.map((n) => n.type)).toEqual(['readers.dataset', 'filters.heightclass', 'writers.attributes']);
    expect(prov.plan.nodes[1].options).toMatchObject({ base: expect.any(Number), step: 5, delayMs: 0 });
    expect(first.runId).toMatch(/^run-/);
    expect(first.attributes.map((a) => [a.name, a.type, a.noData])).toEqual([['heightClass', 'u8', 255], ['height', 'f32', 'NaN']]);
    const hc = first.attributes[0], h = first.attributes[1];
    expect(hc.min).toBe(0);
    expect(h.min).toBeCloseTo(meta.min[2] - Math.floor(meta.min[2]), 2);
    expect(h.max).toBeCloseTo(meta.max[2] - Math.floor(meta.min[2]), 2);
    expect(hc.max).toBe(Math.floor(h.max! / 5));
    expect(h.description).toBe('height above base');
    const { withValue, nodesCovered } = checkHeights(5);
    expect(withValue).toBe(meta.pointCount);
    expect(nodesCovered).toBe(withStore((s) => s.nodes(DS).filter((n) => n.numPoints > 0).length));
    expect(layerFolders(meta)).toEqual([`heights@${first.version}`]);
    expect(workFolders()).toEqual([]);
  });

  it('a re-run of the same layer name replaces it atomically and removes the old files', async () => {
    await runToEnd(plan({ filters: [hcFilter(2)] }));
    const layers = withStore((s) => s.listLayers(DS));
    expect(layers).toHaveLength(1);
    expect(layers[0].version).not.toBe(first.version);
    checkHeights(2);
    expect(layerFolders(meta)).toEqual([`heights@${layers[0].version}`]);
    first = layers[0];
  });

  it('a stopped run leaves the existing layer as it was and no files behind', async () => {
    const run = engine.start(plan({ filters: [hcFilter(7, { delayMs: 20 })] }));
    while (!(run.progress().nodes.find((n) => n.id === 'write')!.packagesIn >= 3)) await sleep(10);
    run.stop();
    await expect(run.done).rejects.toBeInstanceOf(RunStoppedError);
    expect(run.state).toBe('stopped');
    expect(withStore((s) => s.listLayers(DS)).map((l) => l.version)).toEqual([first.version]);
    checkHeights(2);
    expect(layerFolders(meta)).toEqual([`heights@${first.version}`]);
    expect(workFolders()).toEqual([]);
  });

  it('a stopped or failed run of a new layer leaves no layer', async () => {
    const run = engine.start(plan({ filters: [hcFilter(7, { delayMs: 20 })], write: { layer: 'stopped' } }));
    while (!(run.progress().nodes.find((n) => n.id === 'write')!.packagesIn >= 2)) await sleep(10);
    run.stop();
    await expect(run.done).rejects.toBeInstanceOf(RunStoppedError);
    await expect(runToEnd(plan({ filters: [hcFilter(7, { failAt: 5 })], write: { layer: 'failed' } }))).rejects.toThrow(/failed on purpose/);
    expect(withStore((s) => s.listLayers(DS)).map((l) => l.name)).toEqual(['heights']);
    expect(withStore((s) => s.getLayer(DS, 'stopped'))).toBeUndefined();
    expect(layerFolders(meta)).toEqual([`heights@${first.version}`]);
    expect(workFolders()).toEqual([]);
  });

  it('a bbox subset: only points inside get values, the others no-data; the count is exact', async () => {
    const cx = (meta.min[0] + meta.max[0]) / 2, cy = (meta.min[1] + meta.max[1]) / 2;
    const w = (meta.max[0] - meta.min[0]) / 5, hgt = (meta.max[1] - meta.min[1]) / 4;
    const bbox = [cx - w, cy - hgt, cx + w, cy + hgt];
    const inside = (x: number, y: number) => x >= bbox[0] && x <= bbox[2] && y >= bbox[1] && y <= bbox[3];
    const summary = await runToEnd(plan({ read: { bbox }, filters: [hcFilter(2)] }));
    const layer = withStore((s) => s.getLayer(DS, 'heights'))!;
    expect(layer.selection).toEqual({ bbox });
    const { withValue, nodesCovered } = checkHeights(2, inside);
    expect(withValue).toBeGreaterThan(1_000);
    expect(withValue).toBeLessThan(meta.pointCount / 2);
    expect(layer.pointCount).toBe(withValue);
    expect(summary.results.read.points).toBe(withValue);
    expect(layer.nodeCount).toBe(nodesCovered);
    expect(nodesCovered).toBeLessThan(withStore((s) => s.nodes(DS).filter((n) => n.numPoints > 0).length));
    // The mapping is reconstructible from options + catalog alone.
    const planned = withStore((s) => {
      const r = s.openNodeReader(meta);
      try { return planDatasetRead(meta, s.nodes(DS), { bbox: bbox as [number, number, number, number] }, (n) => r.points(n)); } finally { r.close(); }
    });
    expect(planned.pointCount).toBe(withValue);
    expect(withStore((s) => s.layerNodeRecords(layer).map((n) => n.key).sort())).toEqual(planned.nodes.map((n) => n.record.key).sort());
    // The reader's estimate (what a server weighs before running the plan) is that exact count.
    expect(await builtinRegistry().estimatePoints('readers.dataset', { store: storeDir, dataset: DS, bbox })).toBe(withValue);
    expect(await builtinRegistry().estimatePoints('readers.dataset', { store: storeDir, dataset: DS })).toBe(meta.pointCount);
  });

  it('maxLevel reads only the upper levels', async () => {
    await runToEnd(plan({ read: { maxLevel: 2 }, filters: [hcFilter(3)] }));
    const layer = withStore((s) => s.getLayer(DS, 'heights'))!;
    expect(layer.selection).toEqual({ maxLevel: 2 });
    const { withValue } = checkHeights(3, undefined, 2);
    expect(layer.pointCount).toBe(withValue);
    expect(withValue).toBeLessThan(meta.pointCount);
  });

  it('bad options and inputs give clear errors', async () => {
    await expect(runToEnd(plan({ read: { dataset: 'nope' }, filters: [hcFilter(2)] }))).rejects.toThrow(/no dataset "nope" in store .*datasets: autzen/);
    await expect(runToEnd(plan({ read: { store: path.join(tmp, 'no-store') }, filters: [hcFilter(2)] }))).rejects.toThrow(/No Vantage store/);
    const bad = (() => { try { engine.start(plan({ filters: [hcFilter(2)], write: { layer: 'Bad Name' } })); } catch (e) { return e; } })();
    expect(bad).toBeInstanceOf(PlanError);
    expect((bad as PlanError).issues[0]).toMatchObject({ path: 'nodes.write.options.layer', message: expect.stringMatching(/layer name is a lowercase letter/) });
    const noStore = (() => { try { engine.start(plan({ write: { store: undefined } })); } catch (e) { return e as PlanError; } })();
    expect(noStore!.issues[0]).toMatchObject({ path: 'nodes.write.options.store', message: expect.stringMatching(/store is required/) });
    const badBox = (() => { try { engine.start(plan({ read: { bbox: [10, 0, 0, 10] } })); } catch (e) { return e as PlanError; } })();
    expect(badBox!.issues[0].message).toMatch(/min <= max/);
    // Input not from a dataset: a LAS file.
    const fromFile = {
      settings: {},
      nodes: [
        { id: 'read', type: 'readers.las', options: { path: sharedData('pdal/autzen_trim.las') } },
        { id: 'f', type: 'filters.heightclass', options: { base: 0, step: 1 } },
        { id: 'write', type: 'writers.attributes', options: { store: storeDir, layer: 'x' } },
      ],
      connections: [{ from: 'read', to: 'f' }, { from: 'f', to: 'write' }],
    };
    await expect(runToEnd(fromFile)).rejects.toThrow(/must come from readers\.dataset .* comes from the file .*autzen_trim\.las/);
    // Filters that drop or reorder points are caught.
    await expect(runToEnd(plan({ filters: [hcFilter(2), { type: 'filters.dropodd' }], write: { layer: 'x' } }))).rejects.toThrow(/drops, adds/);
    await expect(runToEnd(plan({ filters: [hcFilter(2), { type: 'filters.reverse' }], write: { layer: 'x' } }))).rejects.toThrow(/arrive in another order/);
    // Nothing to store; unknown attributes; a bbox with no points.
    await expect(runToEnd(plan({}))).rejects.toThrow(/nothing to store/);
    await expect(runToEnd(plan({ filters: [hcFilter(2)], write: { attributes: ['bogus'] } }))).rejects.toThrow(/attribute "bogus" is not on the input/);
    await expect(runToEnd(plan({ read: { bbox: [0, 0, 1, 1] }, filters: [hcFilter(2)] }))).rejects.toThrow(/selects no points/);
    expect(withStore((s) => s.listLayers(DS)).map((l) => l.name)).toEqual(['heights']);
    expect(workFolders()).toEqual([]);
  });

  it('stores chosen attributes, also ones the dataset has (a rewritten classification)', async () => {
    await runToEnd(plan({ filters: [hcFilter(2)], write: { layer: 'cls', attributes: ['classification', 'heightClass'] } }));
    const layer = withStore((s) => s.getLayer(DS, 'cls'))!;
    expect(layer.attributes.map((a) => a.name)).toEqual(['classification', 'heightClass']);
    withStore((s) => {
      const n = s.nodes(DS).find((x) => x.numPoints > 0)!;
      const c = decodeStoredNode(s, n.key);
      expect(Array.from(s.layerNode(DS, 'cls', n.key)!.attributes.classification)).toEqual(Array.from(c.attributes.classification));
    });
    // The store's writes are async (a storage backend uploads/removes objects): outside withStore's sync callback.
    const s = Store.open(storeDir, { create: false });
    try {
      expect(await s.deleteLayer(DS, 'cls')).toBe(true);
      expect(s.getLayer(DS, 'cls')).toBeUndefined();
    } finally { await s.close(); }
    expect(layerFolders(meta)).toEqual([`heights@${withStore((s) => s.getLayer(DS, 'heights'))!.version}`]);
  });

  it('filters.outliers (statistical, flag + distances) between them: the layer holds its per-point results', async () => {
    const nodes = [
      { id: 'read', type: 'readers.dataset', options: { store: storeDir, dataset: DS } },
      { id: 'sor', type: 'filters.outliers', options: { method: 'statistical', k: 8, multiplier: 2, action: 'flag', distances: true } },
      { id: 'write', type: 'writers.attributes', options: { store: storeDir, layer: 'sor' } },
      { id: 'cap', type: 'writers.capture', options: { name: 'sor', attributes: ['outlier', 'meanDistance'] } },
    ];
    const summary = await runToEnd({ settings: { maxPackagePoints: 3_000 }, nodes, connections: [{ from: 'read', to: 'sor' }, { from: 'sor', to: 'write' }, { from: 'sor', to: 'cap' }] });
    const layer = withStore((s) => s.getLayer(DS, 'sor'))!;
    expect(layer.attributes.map((a) => [a.name, a.type])).toEqual([['outlier', 'u8'], ['meanDistance', 'f32']]);
    const cap = captured.get('sor')!;
    // Walk the stream order (options + catalog) and compare with what the filter emitted.
    const planned = withStore((s) => planDatasetRead(meta, s.nodes(DS), {}, () => { throw new Error('no bbox, no reads'); }));
    let idx = 0, outliers = 0;
    withStore((s) => {
      for (const n of planned.nodes) {
        const l = s.layerNode(DS, 'sor', n.record.key)!;
        const o = l.attributes.outlier as Uint8Array, d = l.attributes.meanDistance as Float32Array;
        for (let i = 0; i < n.count; i++, idx++) {
          expect(o[i]).toBe(cap.get('outlier')![idx]);
          expect(d[i]).toBe(cap.get('meanDistance')![idx]);
          outliers += o[i];
        }
      }
    });
    expect(idx).toBe(meta.pointCount);
    expect(outliers).toBe((summary.results.sor as { outliers: number }).outliers);
    expect(outliers).toBeGreaterThan(0);
  });
});
