/**
 * `vantage export --format copc`: the shared scene (export-fixture.ts) written as COPC through the CLI and
 * read back by @vantage/las (every point and attribute, the layer as extra bytes, equal to the store's as
 * sorted multisets), its COPC structure checked (info VLR first, hierarchy entries = the store's nodes, each
 * chunk where the entry says), and read by laspy's CopcReader (lazrs) where a Python with laspy is around:
 * the whole file, a box query (exactly the points in the box) and every hierarchy entry's chunk decoded alone.
 */
import { spawnSync } from 'node:child_process';
import fs from 'node:fs';
import path from 'node:path';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import type { LasHeader } from '@vantage/las';
import type { PointChunk } from '@vantage/las/types';
import { copcCube, copcKey } from '@vantage/export';
import { BBOX, dropScene, exportJson, fileRows, laspyPython, meta, prepareScene, row, store, storeRows, tmp } from './export-fixture.ts';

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

let whole = '';
beforeAll(async () => {
  await prepareScene('vantage-copc-');
  whole = path.join(tmp, 'site.copc.laz');
}, 240_000);
afterAll(dropScene);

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
    // What the specification's reader notes check in the first 549 bytes.
    const head = fs.readFileSync(whole).subarray(0, 549);
    expect(head.toString('latin1', 0, 4)).toBe('LASF');
    expect(head.toString('latin1', 377, 381)).toBe('copc');
    expect([head[393], head[394], head[104]! & 0x3f, head.readUInt16LE(105)]).toEqual([1, 0, 7, header.recordLength]);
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
});

describe('COPC needs a cubic grid', () => {
  it('a dataset whose scale differs between axes is refused with a message naming it and what to do', () => {
    const m = { id: 'odd', scale: [0.01, 0.01, 0.001] as [number, number, number], offset: [0, 0, 0] as [number, number, number], cubeMin: [0, 0, 0] as [number, number, number], cubeBits: 10 };
    expect(() => copcCube(m)).toThrow(/dataset "odd".*scale 0.01, 0.01, 0.001 differs between axes.*export it as LAZ instead/);
    expect(copcCube({ ...m, scale: [0.5, 0.5, 0.5], cubeMin: [-4, 0, 2] })).toEqual({ center: [254, 256, 257], halfsize: 256 });
  });
});

const PY = laspyPython();

describe.skipIf(!PY)('laspy reads the COPC', () => {
  it('CopcReader: the whole file and a box query give the store\'s points; every entry\'s chunk alone is its stored node', async () => {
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
