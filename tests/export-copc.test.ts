/**
 * `vantage export --format copc`: a generated scene with a layer, ingested, written as COPC through the CLI
 * and read back by @vantage/las (every point and attribute, layers as extra bytes, equal to the store's as
 * sorted multisets), its COPC structure checked (info VLR first, hierarchy entries = the store's nodes, each
 * chunk where the entry says), and read by laspy's CopcReader (lazrs) where a Python with laspy is around:
 * the whole file, a box query (exactly the points in the box) and every hierarchy entry's chunk decoded alone.
 */
import { spawnSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { createPointWriter, openPointFile, standardDimensions, type LasHeader } from '@vantage/las';
import type { PointChunk } from '@vantage/las/types';
import { ingest } from '@vantage/lod';
import { describeScene, generateScene } from '@vantage/scene';
import zlib from 'node:zlib';
import { Store, encodeLayerNode, type DatasetMeta, type LayerNodeRecord } from '@vantage/store';
import { copcKey } from '@vantage/export';
import { REPO_ROOT } from './data.ts';

const cli = path.join(REPO_ROOT, 'apps/cli/bin/vantage.js');
const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-copc-'));
const storeDir = path.join(tmp, 'store');
let store: Store, meta: DatasetMeta;

function vantage(...args: string[]): { code: number; stdout: string; stderr: string } {
  const r = spawnSync(process.execPath, [cli, ...args], { encoding: 'utf8', cwd: REPO_ROOT, maxBuffer: 1 << 26, timeout: 120_000, killSignal: 'SIGKILL' });
  return { code: r.status ?? -1, stdout: r.stdout, stderr: r.stderr };
}

/** The export as the CLI reports it (--json), failing on any warning or error. */
function exportJson(...args: string[]): { points: number; bytes: number; out: string } {
  const r = vantage('export', 'site', '--store', storeDir, ...args, '--json');
  expect(r.stderr, r.stderr).toBe('');
  expect(r.code).toBe(0);
  return JSON.parse(r.stdout);
}

/** A Python with laspy (CopcReader) and lazrs: $VANTAGE_LASPY_PYTHON, else the venv scripts use on this machine. */
function laspyPython(): string | null {
  for (const p of [process.env.VANTAGE_LASPY_PYTHON, '/tmp/venv/bin/python', 'python3']) {
    if (!p) continue;
    const r = spawnSync(p, ['-c', 'import laspy, lazrs; laspy.CopcReader'], { encoding: 'utf8' });
    if (r.status === 0) return p;
  }
  return null;
}

/** A layer with the given columns for the nodes down to `maxLevel` (deeper nodes: no values). */
function writeLayer(ds: string, name: string, attrs: { name: string; type: 'u16' | 'f32'; value: (i: number) => number }[], maxLevel: number): void {
  const m = store.getDataset(ds)!;
  const { version, workDir } = store.beginLayer(name);
  const fd = fs.openSync(path.join(workDir, 'layer.bin'), 'w');
  const recs: LayerNodeRecord[] = [];
  let at = 0, points = 0;
  for (const n of store.nodes(ds, { maxLevel }).filter((x) => x.numPoints > 0)) {
    const cols = Object.fromEntries(attrs.map((a) => {
      const arr = a.type === 'u16' ? new Uint16Array(n.numPoints) : new Float32Array(n.numPoints);
      for (let i = 0; i < n.numPoints; i++) arr[i] = a.value(i);
      return [a.name, arr];
    }));
    const br = zlib.brotliCompressSync(encodeLayerNode(n.numPoints, cols));
    fs.writeSync(fd, br, 0, br.length, at);
    recs.push({ key: n.key, numPoints: n.numPoints, byteOffset: at, byteSize: br.length });
    at += br.length; points += n.numPoints;
  }
  fs.closeSync(fd);
  store.publishLayer(workDir, {
    datasetId: ds, name, version, datasetDir: m.dir,
    attributes: attrs.map((a) => ({ name: a.name, type: a.type, noData: a.type === 'u16' ? 65535 : 'NaN', min: 0, max: 1e6 })),
    pointCount: points, nodeCount: recs.length, bytes: at, selection: { maxLevel }, runId: null, createdAt: new Date().toISOString(),
  }, recs);
}

/** A node's layer columns as the store holds them (no-data where the layer does not cover the node). */
function layerColumns(ds: string, key: string): ArrayLike<number>[] {
  const out: ArrayLike<number>[] = [];
  for (const l of store.listLayers(ds)) {
    const cols = store.layerNode(ds, l.name, key)!;
    for (const a of l.attributes) out.push(cols.attributes[a.name] as ArrayLike<number>);
  }
  return out;
}

interface Box { bbox?: number[]; classes?: number[] }

/** The store's points (standard attributes of the dataset's format, its other attributes, the layers' columns) as sorted rows. */
function storeRows(f: Box = {}): string[] {
  const m = meta;
  const std = standardDimensions(m.pointFormat).map((d) => d.name);
  const extra = m.dimensions.filter((d) => !std.includes(d.name)).map((d) => d.name);
  const out: string[] = [];
  for (const node of store.nodes('site')) {
    if (!node.numPoints) continue;
    const c = store.readNodePoints('site', node);
    const cols = [...[...std, ...extra].map((n) => c.attributes[n] as ArrayLike<number>), ...layerColumns('site', node.key)];
    for (let i = 0; i < c.count; i++) {
      const x = c.X[i]! * m.scale[0] + m.offset[0], y = c.Y[i]! * m.scale[1] + m.offset[1], z = c.Z[i]! * m.scale[2] + m.offset[2];
      const b = f.bbox;
      if (b && (x < b[0]! || y < b[1]! || z < b[2]! || x > b[3]! || y > b[4]! || z > b[5]!)) continue;
      if (f.classes && !f.classes.includes((c.attributes.classification as Uint8Array)[i]!)) continue;
      out.push(row(c, cols, i));
    }
  }
  return out.sort();
}

function row(c: Pick<PointChunk, 'X' | 'Y' | 'Z'>, cols: ArrayLike<number | bigint | null>[], i: number): string {
  let s = `${c.X[i]} ${c.Y[i]} ${c.Z[i]}`;
  for (const a of cols) s += ` ${a[i] === null ? 'NaN' : String(a[i])}`;
  return s;
}

/** A file's points as rows (standard attributes of its format, then its extra bytes in order), by @vantage/las. */
async function fileRows(file: string): Promise<{ rows: string[]; header: LasHeader }> {
  const r = await openPointFile(file);
  const out: string[] = [];
  try {
    const std = standardDimensions(r.header.pointFormat).map((d) => d.name);
    const extra = r.header.dimensions.filter((d) => d.extra).map((d) => d.name);
    for await (const c of r.chunks({ maxPoints: 100_000 })) {
      const cols = [...std, ...extra].map((n) => c.attributes[n] as ArrayLike<number>);
      for (let i = 0; i < c.count; i++) out.push(row(c, cols, i));
    }
    return { rows: out.sort(), header: r.header };
  } finally {
    await r.close();
  }
}

interface Entry { d: number; x: number; y: number; z: number; offset: number; byteSize: number; pointCount: number }

/** The hierarchy EVLR's entries (one page: this writer writes no sub-pages). */
function hierarchy(h: LasHeader): Entry[] {
  const v = h.evlrs.find((e) => e.userId === 'copc' && e.recordId === 1000)!;
  expect(v, 'hierarchy EVLR').toBeDefined();
  const dv = new DataView(v.data.buffer, v.data.byteOffset, v.data.byteLength);
  const out: Entry[] = [];
  for (let p = 0; p < v.data.byteLength; p += 32) {
    out.push({
      d: dv.getInt32(p, true), x: dv.getInt32(p + 4, true), y: dv.getInt32(p + 8, true), z: dv.getInt32(p + 12, true),
      offset: Number(dv.getBigUint64(p + 16, true)), byteSize: dv.getInt32(p + 24, true), pointCount: dv.getInt32(p + 28, true),
    });
  }
  return out;
}

beforeAll(async () => {
  const opts = { points: 60_000, seed: 11 };
  const sc = describeScene(opts);
  const scene = path.join(tmp, 'scene.las');
  const w = await createPointWriter(scene, { pointFormat: sc.pointFormat, version: '1.4', scale: sc.scale, offset: sc.offset, crs: { ...sc.crs, source: 'wkt' } });
  for (const c of generateScene(opts)) await w.writeChunk(c);
  await w.close();
  await ingest(storeDir, [scene], { id: 'site', maxLeafPoints: 8_000, workers: 1 });
  store = Store.open(storeDir, { create: false });
  // A layer covering the top two levels (deeper points: no-data, NaN in the float column).
  writeLayer('site', 'marks', [{ name: 'rank', type: 'u16', value: (i) => i }, { name: 'half', type: 'f32', value: (i) => i / 2 }], 1);
  meta = store.getDataset('site')!;
}, 240_000);

afterAll(() => {
  store?.close();
  fs.rmSync(tmp, { recursive: true, force: true });
});

// The scene: 82 m square from (500000, 5400000); box corners on the 1 mm grid, so that laspy's integer box
// test and the store's real one agree.
const BBOX = [500010, 5400015, -1000, 500050, 5400060, 1000];
const whole = path.join(tmp, 'site.copc.laz');

describe('vantage export --format copc', () => {
  it('writes COPC whose points are the store\'s, with the info VLR first and one chunk per stored node', async () => {
    const r = exportJson('--format', 'copc', '--out', whole);
    expect(r.points).toBe(meta.pointCount);
    const { rows, header } = await fileRows(whole);
    expect(rows.length).toBe(meta.pointCount);
    expect(rows).toEqual(storeRows());
    expect(header.copc).toBe(true);
    expect(header.vlrs[0]).toMatchObject({ userId: 'copc', recordId: 1 });
    expect(header.vlrs[0]!.data.byteLength).toBe(160);
    expect([header.versionMajor, header.versionMinor, header.pointFormat]).toEqual([1, 4, 7]);
    expect(header.laszip?.chunkSize).toBe(0xffffffff);
    expect(header.extraBytes.map((e) => e.name)).toEqual(['marks.rank', 'marks.half']);
    expect(header.scale).toEqual(meta.scale);
    expect(header.offset).toEqual(meta.offset);
    // Points by return and bounds from the store's points.
    const byReturn = new Array<number>(15).fill(0);
    const lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity];
    for (const n of store.nodes('site')) {
      if (!n.numPoints) continue;
      const c = store.readNodePoints('site', n);
      const rn = c.attributes.returnNumber as Uint8Array;
      for (let i = 0; i < c.count; i++) {
        byReturn[rn[i]! - 1]++;
        [c.X[i]!, c.Y[i]!, c.Z[i]!].forEach((v, k) => { const x = v * meta.scale[k]! + meta.offset[k]!; lo[k] = Math.min(lo[k]!, x); hi[k] = Math.max(hi[k]!, x); });
      }
    }
    expect(header.pointsByReturn).toEqual(byReturn);
    expect(header.min).toEqual(lo);
    expect(header.max).toEqual(hi);

    // COPC info: the store's cube, the hierarchy where it says.
    const info = new DataView(header.vlrs[0]!.data.buffer, header.vlrs[0]!.data.byteOffset, 160);
    const side = 2 ** meta.cubeBits * meta.scale[0];
    for (let k = 0; k < 3; k++) expect(info.getFloat64(8 * k, true)).toBeCloseTo(meta.cubeMin[k]! * meta.scale[k]! + meta.offset[k]! + side / 2, 9);
    expect(info.getFloat64(24, true)).toBe(side / 2);
    const entries = hierarchy(header);
    expect(Number(info.getBigUint64(48, true))).toBe(entries.length * 32);
    const fd = fs.openSync(whole, 'r');
    const at = Buffer.alloc(60);
    fs.readSync(fd, at, 0, 60, Number(info.getBigUint64(40, true)) - 60);
    fs.closeSync(fd);
    expect(at.toString('latin1', 2, 6)).toBe('copc');
    expect(at.readUInt16LE(18)).toBe(1000);

    // Every stored node with points is one entry with its point count; chunks tile the point data in order.
    const byKey = new Map(entries.map((e) => [`${e.d}-${e.x}-${e.y}-${e.z}`, e]));
    const nodes = store.nodes('site').filter((n) => n.numPoints > 0);
    for (const n of nodes) {
      const k = copcKey(n.key);
      expect(byKey.get(`${k.d}-${k.x}-${k.y}-${k.z}`)?.pointCount, n.key).toBe(n.numPoints);
    }
    const withPoints = entries.filter((e) => e.pointCount > 0).sort((a, b) => a.offset - b.offset);
    expect(withPoints.length).toBe(nodes.length);
    expect(withPoints.reduce((s, e) => s + e.pointCount, 0)).toBe(meta.pointCount);
    expect(withPoints[0]!.offset).toBe(header.offsetToPointData + 8);
    for (let i = 1; i < withPoints.length; i++) expect(withPoints[i]!.offset).toBe(withPoints[i - 1]!.offset + withPoints[i - 1]!.byteSize);
    // The tree is connected: every entry's parent is an entry.
    for (const e of entries) if (e.d > 0) expect(byKey.has(`${e.d - 1}-${e.x >> 1}-${e.y >> 1}-${e.z >> 1}`), `parent of ${e.d}-${e.x}-${e.y}-${e.z}`).toBe(true);
  }, 120_000);

  it('a --bbox / --classes subset as COPC, LAZ and LAS holds exactly the selected points', async () => {
    const filter = { bbox: BBOX, classes: [2, 6] };
    const expected = storeRows(filter);
    expect(expected.length).toBeGreaterThan(1000);
    expect(expected.length).toBeLessThan(meta.pointCount / 2);
    for (const format of ['copc', 'laz', 'las'] as const) {
      const out = path.join(tmp, `subset.${format === 'copc' ? 'copc.laz' : format}`);
      const r = exportJson('--format', format, '--bbox', BBOX.join(','), '--classes', '2,6', '--out', out);
      expect(r.points).toBe(expected.length);
      const { rows, header } = await fileRows(out);
      expect(rows, format).toEqual(expected);
      expect(header.copc).toBe(format === 'copc');
      expect(header.compressed).toBe(format !== 'las');
    }
    const boxOnly = path.join(tmp, 'box.las');
    exportJson('--format', 'las', '--bbox', BBOX.join(','), '--out', boxOnly);
    expect((await fileRows(boxOnly)).rows).toEqual(storeRows({ bbox: BBOX }));
  }, 120_000);

  it('bad input: one clear line, exit 1, no file left', () => {
    const bad = (args: string[], re: RegExp, out = path.join(tmp, 'bad.las')) => {
      const r = vantage('export', ...args, '--out', out);
      expect(r.code, r.stderr).toBe(1);
      expect(r.stderr).toMatch(re);
      expect(r.stderr.trim().split('\n')).toHaveLength(1);
      expect(r.stderr).not.toMatch(/\n\s+at |node_modules/);
      expect(fs.existsSync(out)).toBe(false);
    };
    bad(['nope', '--store', storeDir, '--format', 'las'], /no dataset "nope"/);
    bad(['site', '--store', storeDir, '--format', 'las', '--bbox', '1,2,3'], /--bbox: needs 6 numbers/);
    bad(['site', '--store', storeDir, '--format', 'las', '--bbox', '5,0,0,1,1,1'], /--bbox: minx 5 exceeds maxx 1/);
    bad(['site', '--store', storeDir, '--format', 'las', '--classes', '2,x'], /--classes: "x" is not a class value/);
    bad(['site', '--store', storeDir, '--format', 'e57'], /--format: "e57" is not one of copc, laz, las/);
    bad(['site', '--store', storeDir, '--format', 'las'], /--out: cannot write .*does not exist/, path.join(tmp, 'no-such-folder', 'x.las'));
    bad(['site', '--store', path.join(tmp, 'no-store'), '--format', 'las'], /No Vantage store/);
    // A name that does not fit the format: written, with a warning.
    const odd = path.join(tmp, 'odd.las');
    const r = vantage('export', 'site', '--store', storeDir, '--format', 'laz', '--classes', '6', '--out', odd);
    expect(r.code, r.stderr).toBe(0);
    expect(r.stderr).toMatch(/warning: --out odd\.las does not end in \.laz/);
    expect(fs.readFileSync(odd).subarray(0, 4).toString()).toBe('LASF');
  }, 120_000);
});

const PY = laspyPython();

describe.skipIf(!PY)('laspy reads the COPC', () => {
  it('CopcReader: the whole file and a box query give the store\'s points; every entry\'s chunk decodes alone to its count', async () => {
    const script = `
import json, sys, laspy, lazrs, numpy as np
from laspy.copc import Bounds
def cols(p):
    out = []
    for name in p.point_format.dimension_names:
        a = np.asarray(p[name])
        if a.dtype == np.bool_: a = a.astype(np.uint8)
        if a.dtype.kind == 'f':
            out.append([None if v != v else v for v in a.tolist()])
        else:
            out.append(a.tolist())
    return out
with laspy.CopcReader.open(sys.argv[1]) as r:
    whole = r.query()
    box = r.query(Bounds(mins=np.array([${BBOX.slice(0, 3).join(',')}], dtype=float), maxs=np.array([${BBOX.slice(3).join(',')}], dtype=float)))
    entries = r.root_page.entries
    info = r.copc_info
    root = Bounds(mins=info.center - info.halfsize, maxs=info.center + info.halfsize)
    nodes = []
    with open(sys.argv[1], 'rb') as f:
        for key, e in entries.items():
            if e.point_count <= 0: continue
            f.seek(e.offset)
            data = f.read(e.byte_size)
            pts = np.zeros(e.point_count * r.header.point_format.size, dtype=np.uint8)
            lazrs.decompress_points_with_chunk_table(data, r.laszip_vlr.record_data, pts, [(e.point_count, e.byte_size)], r.decompression_selection)
            rec = laspy.PackedPointRecord.from_buffer(pts, r.header.point_format)
            b = key.bounds(root)
            x = rec.X * r.header.scales[0] + r.header.offsets[0]
            y = rec.Y * r.header.scales[1] + r.header.offsets[1]
            z = rec.Z * r.header.scales[2] + r.header.offsets[2]
            eps = 1e-6
            inside = bool(((x >= b.mins[0] - eps) & (x <= b.maxs[0] + eps) & (y >= b.mins[1] - eps) & (y <= b.maxs[1] + eps) & (z >= b.mins[2] - eps) & (z <= b.maxs[2] + eps)).all())
            nodes.append({'key': [key.level, key.x, key.y, key.z], 'count': e.point_count, 'sums': [int(rec.X.astype(np.int64).sum()), int(rec.Y.astype(np.int64).sum()), int(rec.Z.astype(np.int64).sum())], 'inside': inside})
json.dump({'whole': cols(whole), 'box': cols(box), 'nodes': nodes, 'names': list(whole.point_format.dimension_names)}, sys.stdout)
`;
    if (!fs.existsSync(whole)) exportJson('--format', 'copc', '--out', whole); // run alone (-t)
    const r = spawnSync(PY!, ['-c', script, whole], { encoding: 'utf8', maxBuffer: 1 << 28, timeout: 120_000 });
    expect(r.status, r.stderr).toBe(0);
    const res = JSON.parse(r.stdout) as { whole: (number | null)[][]; box: (number | null)[][]; nodes: { key: number[]; count: number; sums: number[]; inside: boolean }[]; names: string[] };
    expect(res.names.slice(-2)).toEqual(['marks.rank', 'marks.half']);
    const asRows = (cs: (number | null)[][]): string[] => {
      const c = { X: cs[0]!, Y: cs[1]!, Z: cs[2]! } as unknown as PointChunk;
      return Array.from({ length: cs[0]!.length }, (_, i) => row(c, cs.slice(3), i)).sort();
    };
    expect(asRows(res.whole)).toEqual(storeRows());
    expect(asRows(res.box)).toEqual(storeRows({ bbox: BBOX }));
    // Each entry's chunk, decoded alone with the entry's count, is exactly its stored node (count, coordinate sums).
    const stored = new Map(store.nodes('site').filter((n) => n.numPoints > 0).map((n) => {
      const k = copcKey(n.key), c = store.readNodePoints('site', n);
      const sum = (a: Int32Array) => a.reduce((s, v) => s + v, 0);
      return [`${k.d}-${k.x}-${k.y}-${k.z}`, { count: n.numPoints, sums: [sum(c.X), sum(c.Y), sum(c.Z)] }];
    }));
    expect(res.nodes.length).toBe(stored.size);
    for (const n of res.nodes) {
      expect({ count: n.count, sums: n.sums }, n.key.join('-')).toEqual(stored.get(n.key.join('-')));
      expect(n.inside, `points of ${n.key.join('-')} lie in its cube`).toBe(true);
    }
  }, 180_000);
});
