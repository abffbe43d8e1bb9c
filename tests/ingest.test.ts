import { createHash } from 'node:crypto';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import zlib from 'node:zlib';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { encodeRecords, type LasHeader } from '@vantage/las';
import { decodeNode, ingest, keyOrigin } from '@vantage/lod';
import { Store, type DatasetMeta } from '@vantage/store';
import { sharedData } from './data.ts';
import { sourceRecords } from './records.ts';

const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-ingest-'));
afterAll(() => fs.rmSync(tmp, { recursive: true, force: true }));


/** Checks the tree invariants and returns every stored point as a record. */
function checkStore(store: Store, meta: DatasetMeta, header: LasHeader): string[] {
  const nodes = store.nodes(meta.id);
  expect(nodes.length).toBe(meta.nodeCount);
  const keys = new Set(nodes.map((n) => n.key));
  expect(keys.has('r')).toBe(true);
  const layout = { cubeMin: meta.cubeMin, cubeBits: meta.cubeBits } as Parameters<typeof keyOrigin>[0];
  const all: string[] = [];
  let total = 0;
  for (const n of nodes) {
    // Parent exists and announces this child; child mask matches the children present.
    if (n.key !== 'r') {
      const parent = store.node(meta.id, n.key.slice(0, -1));
      expect(parent, `parent of ${n.key}`).toBeDefined();
      expect(parent!.childMask & (1 << Number(n.key.at(-1)))).not.toBe(0);
    }
    for (let o = 0; o < 8; o++) expect(keys.has(n.key + o)).toBe(!!(n.childMask & (1 << o)));
    expect(n.level).toBe(n.key.length - 1);
    if (!n.numPoints) continue;
    const chunk = decodeNode(zlib.brotliDecompressSync(store.readNodePayload(meta.id, n)));
    expect(chunk.count).toBe(n.numPoints);
    total += chunk.count;
    const origin = keyOrigin(layout, n.key);
    const side = 2 ** (meta.cubeBits - n.level);
    let outsideCube = 0, outsideBounds = 0;
    const axes = [chunk.X, chunk.Y, chunk.Z];
    for (let i = 0; i < chunk.count; i++) {
      for (let a = 0; a < 3; a++) {
        const v = axes[a][i];
        if (v < origin[a] || v >= origin[a] + side) outsideCube++;
        const real = v * meta.scale[a] + meta.offset[a];
        if (real < n.min[a] - 1e-9 || real > n.max[a] + 1e-9) outsideBounds++;
      }
    }
    expect(outsideCube, `points outside the cube of ${n.key}`).toBe(0);
    expect(outsideBounds, `points outside the bounds of ${n.key}`).toBe(0);
    // Inner nodes hold a grid subsample: at most one point per grid cell.
    if (n.childMask) expect(chunk.count).toBeLessThanOrEqual(meta.gridSize ** 3);
    const rec = encodeRecords(header, chunk);
    const rl = header.recordLength;
    for (let i = 0; i < chunk.count; i++) all.push(Buffer.from(rec.subarray(i * rl, (i + 1) * rl)).toString('hex'));
  }
  expect(total).toBe(meta.pointCount);
  return all.sort();
}

describe('LOD ingest on real data', () => {
  const cases = [
    { file: 'pdal/autzen_trim.las', points: 110_000, maxLeafPoints: 4_000, gridSize: 32 },
    // A small budget forces many chunks, splitting of cells and merges of the upper levels.
    { file: 'pdal/las_with_several_extra_byte_bloc.laz', points: 697_721, maxLeafPoints: 20_000, gridSize: 64, memory: 24 * 2 ** 20 },
    { file: 'laspy/simple1_4.las', points: 22_600, maxLeafPoints: 1_000, gridSize: 16 },
    { file: 'pdal/lone-star.copc.laz', points: 518_862, maxLeafPoints: 30_000, gridSize: 128 },
  ];
  for (const c of cases) {
    it(`${c.file}: every point in exactly one node, inside its node, attributes intact`, async () => {
      const storeDir = path.join(tmp, `real-${path.basename(c.file)}`);
      const res = await ingest(storeDir, [sharedData(c.file)], { maxLeafPoints: c.maxLeafPoints, gridSize: c.gridSize, workers: 2, memory: c.memory });
      expect(res.dataset.pointCount).toBe(c.points);
      expect(res.dataset.depth).toBeGreaterThan(1);
      const src = await sourceRecords(sharedData(c.file));
      const store = Store.open(storeDir, { create: false });
      try {
        const stored = checkStore(store, store.getDataset(res.dataset.id)!, src.header);
        expect(stored.length).toBe(src.records.length);
        expect(stored).toEqual(src.records); // the same multiset of full records: nothing lost, duplicated or altered
      } finally {
        store.close();
      }
    });
  }

  it('gives the same nodes, byte for byte, with one worker or two (parts read in parallel, chunks finishing in any order)', async () => {
    const file = sharedData('pdal/las_with_several_extra_byte_bloc.laz');
    const opts = { maxLeafPoints: 20_000, gridSize: 64, memory: 24 * 2 ** 20 };
    const runs = [];
    for (const workers of [1, 2]) {
      const storeDir = path.join(tmp, `determinism-${workers}`);
      await ingest(storeDir, [file], { ...opts, workers });
      const store = Store.open(storeDir, { create: false });
      try {
        const ds = store.listDatasets()[0];
        runs.push(store.nodes(ds.id).map((n) => ({ key: n.key, points: n.numPoints, payload: n.numPoints ? createHash('sha256').update(store.readNodePayload(ds.id, n)).digest('hex') : null })));
      } finally {
        store.close();
      }
    }
    expect(runs[0].length).toBeGreaterThan(20);
    expect(runs[1]).toEqual(runs[0]);
  });

  it('keeps extra-byte dimensions and their ranges in the dataset metadata', async () => {
    const storeDir = path.join(tmp, 'real-las_with_several_extra_byte_bloc.laz');
    const store = Store.open(storeDir, { create: false });
    const meta = store.listDatasets()[0];
    store.close();
    const names = meta.dimensions.filter((d) => d.extra).map((d) => d.name);
    expect(names).toEqual(['Deviation', 'confidence']);
    const cls = meta.dimensions.find((d) => d.name === 'classification')!;
    expect([cls.min, cls.max]).toEqual([1, 65]);
    expect(meta.crs.epsg).toBe(2154);
    expect(meta.frame).toBe('wgs84');
  });
});

describe('store', () => {
  let storeDir: string;
  beforeAll(async () => {
    storeDir = path.join(tmp, 'multi');
    await ingest(storeDir, [sharedData('pdal/mvk-thin.las')], { id: 'mvk' });
    await ingest(storeDir, [sharedData('isprs/samp11-utm.laz')], { id: 'samp11' });
    await ingest(storeDir, [sharedData('pdal/autzen-thin.las')], { id: 'nocrs' });
  });

  it('joins datasets under one quadtree; adding one leaves the others untouched', async () => {
    const store = Store.open(storeDir, { create: false });
    const before = Object.fromEntries(store.listDatasets().map((d) => [d.id, JSON.stringify(store.nodes(d.id))]));
    const files = Object.fromEntries(store.listDatasets().map((d) => [d.id, fs.readFileSync(store.nodesFile(d.id))]));
    store.close();
    await ingest(storeDir, [sharedData('isprs/samp12-utm.laz')], { id: 'samp12' });
    const s2 = Store.open(storeDir, { create: false });
    try {
      for (const id of Object.keys(before)) {
        expect(JSON.stringify(s2.nodes(id))).toBe(before[id]);
        expect(fs.readFileSync(s2.nodesFile(id)).equals(files[id])).toBe(true);
      }
      const mvk = s2.getDataset('mvk')!;
      expect(mvk.frame).toBe('wgs84');
      expect(s2.getDataset('nocrs')!.frame).toBe('local');
      // A query over the whole world finds every georeferenced dataset; a box over Germany only the ISPRS ones.
      expect(s2.queryDatasets('wgs84', [-180, -90, 180, 90]).map((d) => d.id).sort()).toEqual(['mvk', 'samp11', 'samp12']);
      const s11 = s2.getDataset('samp11')!;
      const hits = s2.queryDatasets('wgs84', s11.footprint).map((d) => d.id).sort();
      expect(hits).toContain('samp11');
      expect(hits).not.toContain('mvk');
      expect(s2.queryDatasets('wgs84', [0, 0, 1, 1])).toEqual([]);
      expect(s2.queryDatasets('local', [-1e9, -1e9, 1e9, 1e9]).map((d) => d.id)).toEqual(['nocrs']);
      // Node query inside one dataset: a box around its centre gets the root and the nodes meeting the box.
      const mid = [0, 1, 2].map((a) => (s11.min[a] + s11.max[a]) / 2);
      const nodes = s2.queryNodes('samp11', { min: [mid[0] - 1, mid[1] - 1, s11.min[2]], max: [mid[0] + 1, mid[1] + 1, s11.max[2]] });
      expect(nodes.some((n) => n.key === 'r')).toBe(true);
    } finally {
      s2.close();
    }
  });

  it('a killed ingest leaves the store as it was and can be rerun', async () => {
    const store = Store.open(storeDir, { create: false });
    const before = store.listDatasets().map((d) => d.id).sort();
    // Simulate a dead ingest: a work folder and a half-built dataset folder of a process that no longer exists.
    fs.mkdirSync(path.join(storeDir, 'tmp', '999999-abc-ingest-x', 'spill'), { recursive: true });
    fs.mkdirSync(path.join(storeDir, 'datasets', 'x@999999-abc-def'), { recursive: true });
    store.db.prepare("INSERT INTO ingest_jobs (id, dataset_id, inputs, state, started_at) VALUES ('999999-abc-def', 'x', '[]', 'running', 'now')").run();
    store.close();
    const s2 = Store.open(storeDir, { create: false });
    try {
      expect(fs.existsSync(path.join(storeDir, 'tmp', '999999-abc-ingest-x'))).toBe(false);
      expect(fs.existsSync(path.join(storeDir, 'datasets', 'x@999999-abc-def'))).toBe(false);
      expect((s2.db.prepare("SELECT state FROM ingest_jobs WHERE id = '999999-abc-def'").get() as { state: string }).state).toBe('failed');
      expect(s2.listDatasets().map((d) => d.id).sort()).toEqual(before);
    } finally {
      s2.close();
    }
    // A failing ingest (bad input) changes nothing either.
    const bad = path.join(tmp, 'bad.las');
    fs.writeFileSync(bad, Buffer.from('LASF but not really a LAS file at all'));
    await expect(ingest(storeDir, [bad], { id: 'mvk' })).rejects.toThrow(/bad\.las/);
    const s3 = Store.open(storeDir, { create: false });
    expect(s3.getDataset('mvk')!.pointCount).toBe(6_280);
    s3.close();
    // Re-ingesting an id replaces it atomically.
    const r = await ingest(storeDir, [sharedData('pdal/mvk-thin.las')], { id: 'mvk' });
    expect(r.dataset.pointCount).toBe(6_280);
  });
});
