/**
 * The twin switch: a plan written for files (readers.las → … → writers.las) runs on a stored dataset when its
 * settings name the twin types' options (`--set read.dataset=ID --set read.store=DIR`, `--set write.layer=NAME
 * --set write.store=DIR`), and the layer then holds what the file run writes, classification included
 * (attributes the plan rewrote are results too).
 */
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import zlib from 'node:zlib';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { openPointFile, createPointWriter } from '@vantage/las';
import { ingest } from '@vantage/lod';
import { Store } from '@vantage/store';
import { decodeNode } from '@vantage/codec';
import { Engine, PlanError, applySettings, builtinRegistry, validatePlan } from '../src/index.ts';
import { rng } from '../../../tests/random.ts';

const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-twin-'));
const registry = builtinRegistry();
const OUTLIERS = JSON.parse(fs.readFileSync(path.join(import.meta.dirname, '../../../pipelines/outliers.json'), 'utf8'));

type RawNode = { id: string; type: string; options: Record<string, unknown> };
const nodesOf = (p: unknown) => (p as { nodes: RawNode[] }).nodes;
const planError = (f: () => unknown): PlanError => {
  try { f(); } catch (e) { if (e instanceof PlanError) return e; throw e; }
  throw new Error('no PlanError');
};

describe('applySettings with a registry: the twin switch', () => {
  it('read.dataset + read.store make node "read" a readers.dataset; write.layer + write.store make "write" a writers.attributes', () => {
    const p = applySettings(OUTLIERS, ['read.dataset=demo', 'read.store=/s', 'write.layer=sor', 'write.store=/s'], 'outliers.json', registry);
    const [read, sor, write] = nodesOf(p);
    expect(read).toMatchObject({ id: 'read', type: 'readers.dataset', options: { dataset: 'demo', store: '/s' } });
    expect(sor.type).toBe('filters.outliers');
    expect(write).toMatchObject({ id: 'write', type: 'writers.attributes', options: { layer: 'sor', store: '/s' } });
    expect(() => validatePlan(p, registry)).not.toThrow();
    // The plan file itself is untouched.
    expect(nodesOf(OUTLIERS)[0].type).toBe('readers.las');
  });

  it('options of the node\'s own type keep it; the switch goes both ways; without a registry nothing switches', () => {
    expect(nodesOf(applySettings(OUTLIERS, ['read.path=a.laz', 'write.path=b.las'], 'p', registry)).map((n) => n.type))
      .toEqual(['readers.las', 'filters.outliers', 'writers.las']);
    const onDataset = { nodes: [{ id: 'in', type: 'readers.dataset', options: { store: '/s', dataset: 'x', maxLevel: 3 } }, { id: 'out', type: 'writers.attributes', options: { layer: 'a' } }], connections: [{ from: 'in', to: 'out' }] };
    const back = nodesOf(applySettings(onDataset, ['in.path=a.laz', 'out.path=b.laz'], 'p', registry));
    // The plan's dataset options mean nothing to a file reader: they are dropped, not carried into it.
    expect(back).toEqual([{ id: 'in', type: 'readers.las', options: { path: 'a.laz' } }, { id: 'out', type: 'writers.las', options: { path: 'b.laz' } }]);
    expect(nodesOf(applySettings(OUTLIERS, ['read.dataset=demo'], 'p'))[0].type).toBe('readers.las');
  });

  it('the plan\'s options for the old type that the twin lacks are dropped (writers.las extraDims)', () => {
    const plan = structuredClone(OUTLIERS);
    nodesOf(plan)[2].options = { extraDims: 'none', compress: true };
    const w = nodesOf(applySettings(plan, ['write.layer=sor', 'write.store=/s'], 'p', registry))[2];
    expect(w).toEqual({ id: 'write', type: 'writers.attributes', options: { layer: 'sor', store: '/s' } });
  });

  it('settings for both types of one node are refused naming both; a switched node is validated as its new type', () => {
    const e = planError(() => applySettings(OUTLIERS, ['read.path=a.laz', 'read.dataset=demo'], 'outliers.json', registry));
    expect(e.issues).toEqual([{ path: 'nodes.read.options', message: 'read.path (readers.las) and read.dataset (readers.dataset) are options of two different node types: set the one or the other' }]);
    expect(e.message).toContain('outliers.json');
    // A dataset without a store: readers.dataset's own message, at its own field.
    const v = planError(() => validatePlan(applySettings(OUTLIERS, ['read.dataset=demo', 'write.path=o.las'], 'p', registry), registry, 'p'));
    expect(v.issues.map((i) => i.path)).toEqual(['nodes.read.options.store']);
    expect(v.issues[0].message).toMatch(/store/);
    // An option neither type has is the usual unknown-key error of the node's own type.
    const u = planError(() => validatePlan(applySettings(OUTLIERS, ['read.path=a.laz', 'read.nope=1', 'write.path=o.las'], 'p', registry), registry, 'p'));
    expect(u.issues).toHaveLength(1);
    expect(u.issues[0].path).toBe('nodes.read.options');
    expect(u.issues[0].message).toMatch(/nope/);
  });

  it('the node types declare their twins, and describe them', () => {
    expect(registry.describe('readers.las').twin).toBe('readers.dataset');
    expect(registry.describe('readers.dataset').twin).toBe('readers.las');
    expect(registry.describe('writers.las').twin).toBe('writers.attributes');
    expect(registry.describe('writers.attributes').twin).toBe('writers.las');
    expect(registry.describe('filters.outliers').twin).toBeUndefined();
  });
});

describe('outliers.json on a file and, switched, on the stored dataset of that file', () => {
  const file = path.join(tmp, 'scene.las');
  const storeDir = path.join(tmp, 'store');
  const engine = new Engine({ registry, threads: 2, memoryBudget: 256 * 2 ** 20, tmpRoot: tmp });
  afterAll(async () => { await engine.close(); fs.rmSync(tmp, { recursive: true, force: true }); });

  beforeAll(async () => {
    // 40,000 points: a rough ground of 200 × 200 points (cm grid, class 2) and a few isolated points far above it.
    const r = rng(3), n = 40_000;
    const X = new Int32Array(n), Y = new Int32Array(n), Z = new Int32Array(n), classification = new Uint8Array(n).fill(2);
    for (let i = 0; i < n; i++) {
      X[i] = (i % 200) * 50 + Math.floor(r() * 20); Y[i] = Math.floor(i / 200) * 50 + Math.floor(r() * 20); Z[i] = Math.floor(r() * 30);
      if (i % 997 === 0) Z[i] += 3_000 + Math.floor(r() * 2_000);
    }
    const w = await createPointWriter(file, { pointFormat: 6, version: '1.4', scale: [0.01, 0.01, 0.01], offset: [500_000, 5_400_000, 0] });
    await w.writeChunk({ count: n, X, Y, Z, attributes: { classification } });
    await w.close();
    await ingest(storeDir, [file], { id: 'scene', maxLeafPoints: 5_000, workers: 1 });
  }, 120_000);

  it('the layer holds the classification the file run writes, point for point (matched by position)', async () => {
    const out = path.join(tmp, 'out.las');
    await engine.start(applySettings(OUTLIERS, [`read.path=${file}`, `write.path=${out}`], 'outliers.json', registry)).done;
    const summary = await engine.start(applySettings(OUTLIERS, ['read.dataset=scene', `read.store=${storeDir}`, 'write.layer=sor', `write.store=${storeDir}`], 'outliers.json', registry)).done;
    expect(summary.results.write).toMatchObject({ layer: 'sor' });

    // The file's classes by integer position.
    const byPos = new Map<string, number>();
    const r = await openPointFile(out);
    for await (const c of r.chunks({ maxPoints: 100_000 })) for (let i = 0; i < c.count; i++) byPos.set(`${c.X[i]},${c.Y[i]},${c.Z[i]}`, c.attributes.classification[i]);
    await r.close();

    const store = Store.open(storeDir, { create: false });
    try {
      const layer = store.getLayer('scene', 'sor')!;
      // classification is the dataset's own attribute, but the plan rewrote it: it is stored, and it is all that is.
      expect(layer.attributes.map((a) => a.name)).toEqual(['classification']);
      let compared = 0, noise = 0;
      for (const n of store.nodes('scene')) {
        if (!n.numPoints) continue;
        const c = decodeNode(new Uint8Array(zlib.brotliDecompressSync(store.readNodePayload('scene', n))));
        const cls = store.layerNode('scene', 'sor', n.key)!.attributes.classification!;
        for (let i = 0; i < c.count; i++) {
          expect(cls[i]).toBe(byPos.get(`${c.X[i]},${c.Y[i]},${c.Z[i]}`));
          compared++;
          if (cls[i] === 7) noise++;
        }
      }
      expect(compared).toBe(40_000);
      expect(noise).toBeGreaterThan(0);
    } finally {
      store.close();
    }
  }, 120_000);
});
