/** Attribute layers in the store: codec, migration, publish / list / read / replace / delete, versions, cleanup. */
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import zlib from 'node:zlib';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { ingest } from '@vantage/lod';
import {
  Store, decodeLayerNode, encodeLayerNode, noDataFor, type DatasetMeta, type LayerMeta, type LayerNodeRecord,
} from '../src/index.ts';
import { CATALOG_MIGRATIONS } from '../src/schema.ts';
import { sharedData } from '../../../tests/data.ts';

const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-layers-'));
const storeDir = path.join(tmp, 'store');
const file = sharedData('laspy/simple1_4.las');
afterAll(() => fs.rmSync(tmp, { recursive: true, force: true }));

describe('vpl1 layer codec', () => {
  it('round-trips every column type, 8-byte aligned', () => {
    const n = 5;
    const cols = {
      a: Uint8Array.from([0, 1, 2, 3, 255]), b: Int8Array.from([-128, -1, 0, 1, 127]), c: Uint16Array.from([0, 1, 65535, 7, 9]),
      d: Int16Array.from([-32768, 0, 1, 2, 3]), e: Uint32Array.from([0, 1, 2 ** 32 - 1, 3, 4]), f: Int32Array.from([-(2 ** 31), 0, 1, 2, 3]),
      g: Float32Array.from([0.5, NaN, -1e30, 3, 4]), h: Float64Array.from([Math.PI, NaN, 1e300, -0, 4]),
    };
    const buf = encodeLayerNode(n, cols);
    const dv = new DataView(buf.buffer);
    expect(dv.getUint32(0, true)).toBe(0x314c5056);
    const d = decodeLayerNode(buf);
    expect(d.count).toBe(n);
    for (const [k, v] of Object.entries(cols)) {
      expect(d.attributes[k]).toBeInstanceOf(v.constructor);
      expect(Array.from(d.attributes[k] as ArrayLike<number>)).toEqual(Array.from(v));
    }
    // Column offsets are multiples of 8 (a decoder may view columns in place).
    let p = 12;
    for (let i = 0; i < 8; i++) { p += 1 + buf[p] + 1; expect(dv.getUint32(p, true) % 8).toBe(0); p += 8; }
    // Unaligned input decodes too.
    const shifted = new Uint8Array(buf.length + 3); shifted.set(buf, 3);
    expect(Array.from(decodeLayerNode(shifted.subarray(3)).attributes.h as Float64Array)).toEqual(Array.from(cols.h));
    expect(() => decodeLayerNode(new Uint8Array(16))).toThrow(/bad magic/);
    expect(() => encodeLayerNode(2, { x: new BigInt64Array(2) })).toThrow(/64-bit/);
    expect([noDataFor('u8'), noDataFor('i16'), noDataFor('u32'), noDataFor('i32')]).toEqual([255, -32768, 2 ** 32 - 1, -(2 ** 31)]);
    expect(noDataFor('f32')).toBeNaN();
  });
});

/** Writes a layer by hand: `value` (f32) = index in node, for every node with points. */
async function writeLayer(store: Store, meta: DatasetMeta, name: string, opts: { datasetDir?: string } = {}): Promise<LayerMeta> {
  const { version, workDir } = store.beginLayer(name);
  const fd = fs.openSync(path.join(workDir, 'layer.bin'), 'w');
  const recs: LayerNodeRecord[] = [];
  let at = 0, max = 0;
  for (const n of store.nodes(meta.id).filter((x) => x.numPoints > 0)) {
    const v = new Float32Array(n.numPoints).map((_, i) => i);
    max = Math.max(max, n.numPoints - 1);
    const br = zlib.brotliCompressSync(encodeLayerNode(n.numPoints, { value: v }));
    fs.writeSync(fd, br, 0, br.length, at);
    recs.push({ key: n.key, numPoints: n.numPoints, byteOffset: at, byteSize: br.length });
    at += br.length;
  }
  fs.closeSync(fd);
  const lm: LayerMeta = {
    datasetId: meta.id, name, version, datasetDir: opts.datasetDir ?? meta.dir,
    attributes: [{ name: 'value', type: 'f32', noData: 'NaN', min: 0, max }],
    pointCount: meta.pointCount, nodeCount: recs.length, bytes: at, selection: {}, runId: 'test', createdAt: new Date().toISOString(),
  };
  await store.publishLayer(workDir, lm, recs);
  return lm;
}

describe('layers in the store', () => {
  let meta: DatasetMeta;
  beforeAll(async () => {
    meta = (await ingest(storeDir, [file], { id: 'simple', maxLeafPoints: 1_000, gridSize: 16, workers: 1 })).dataset;
  });

  it('migrates a store made before layers existed', () => {
    const s = Store.open(storeDir);
    // As a version-1 file is: no layer tables, nor what later versions added.
    s.db.exec('DROP TABLE layer_nodes; DROP TABLE layers; DROP TABLE catalog_state; ALTER TABLE ingest_jobs DROP COLUMN host;');
    s.db.pragma('user_version = 1');
    s.close();
    const s2 = Store.open(storeDir, { create: false });
    try {
      expect(s2.db.pragma('user_version', { simple: true })).toBe(CATALOG_MIGRATIONS.length);
      expect(s2.getDataset('simple')!.pointCount).toBe(meta.pointCount);
      expect(s2.listLayers('simple')).toEqual([]);
    } finally { s2.close(); }
  });

  it('publishes, lists, reads, replaces and deletes layers', async () => {
    const s = Store.open(storeDir, { create: false });
    try {
      const a = await writeLayer(s, meta, 'alpha');
      await writeLayer(s, meta, 'beta');
      expect(s.listLayers('simple').map((l) => l.name)).toEqual(['alpha', 'beta']);
      expect(s.listLayers('nope')).toEqual([]);
      const leaf = s.nodes('simple').filter((n) => n.numPoints > 0).at(-1)!;
      const ln = s.layerNode('simple', 'alpha', leaf.key)!;
      expect(ln.covered).toBe(true);
      expect(Array.from(ln.attributes.value as Float32Array)).toEqual(Array.from({ length: leaf.numPoints }, (_, i) => i));
      expect(s.layerNode('simple', 'alpha', 'r7777777')).toBeUndefined();
      expect(() => s.layerNode('simple', 'gamma', 'r')).toThrow(/No layer "gamma"/);
      // Replacing: new version, old folder gone after the commit.
      const a2 = await writeLayer(s, meta, 'alpha');
      expect(a2.version).not.toBe(a.version);
      expect(s.getLayer('simple', 'alpha')!.version).toBe(a2.version);
      expect(fs.existsSync(s.layerDir(a))).toBe(false);
      expect(fs.existsSync(path.join(s.layerDir(a2), 'layer.bin'))).toBe(true);
      expect(await s.deleteLayer('simple', 'beta')).toBe(true);
      expect(await s.deleteLayer('simple', 'beta')).toBe(false);
      expect(s.listLayers('simple').map((l) => l.name)).toEqual(['alpha']);
      expect(s.db.prepare("SELECT count(*) AS n FROM layer_nodes WHERE layer = 'beta'").get()).toEqual({ n: 0 });
      expect(() => s.beginLayer('Bad')).toThrow(/Invalid layer name/);
    } finally { s.close(); }
  });

  it('refuses a layer computed on another version, leaving nothing', async () => {
    const s = Store.open(storeDir, { create: false });
    try {
      await expect(writeLayer(s, meta, 'stale', { datasetDir: 'simple@1-old-version' })).rejects.toThrow(/re-ingested/);
      expect(s.getLayer('simple', 'stale')).toBeUndefined();
      expect(fs.readdirSync(path.join(storeDir, 'datasets', meta.dir, 'layers')).filter((n) => n.startsWith('stale'))).toEqual([]);
    } finally { s.close(); }
  });

  it('cleanup removes layer folders no row points at (dead writers), keeps live ones', () => {
    const dir = path.join(storeDir, 'datasets', meta.dir, 'layers');
    fs.mkdirSync(path.join(dir, 'orphan@999999-abc-def'), { recursive: true });
    fs.mkdirSync(path.join(dir, `live@${process.pid}-abc-def`), { recursive: true });
    Store.open(storeDir, { create: false }).close();
    expect(fs.existsSync(path.join(dir, 'orphan@999999-abc-def'))).toBe(false);
    expect(fs.existsSync(path.join(dir, `live@${process.pid}-abc-def`))).toBe(true);
    fs.rmSync(path.join(dir, `live@${process.pid}-abc-def`), { recursive: true });
  });

  it('layers die with their dataset version: a re-ingest drops them with the old folder', async () => {
    const before = Store.open(storeDir, { create: false });
    const alpha = before.getLayer('simple', 'alpha')!;
    const oldDir = before.layerDir(alpha);
    before.close();
    const r = await ingest(storeDir, [file], { id: 'simple', maxLeafPoints: 1_000, gridSize: 16, workers: 1 });
    expect(r.dataset.dir).not.toBe(meta.dir);
    const s = Store.open(storeDir, { create: false });
    try {
      expect(s.listLayers('simple')).toEqual([]);
      expect(s.getLayer('simple', 'alpha')).toBeUndefined();
      expect(fs.existsSync(oldDir)).toBe(false);
      expect(s.db.prepare('SELECT count(*) AS n FROM layer_nodes').get()).toEqual({ n: 0 });
      await writeLayer(s, r.dataset, 'alpha');
      await s.deleteDataset('simple');
      expect(s.db.prepare('SELECT count(*) AS n FROM layers').get()).toEqual({ n: 0 });
    } finally { s.close(); }
  });
});
