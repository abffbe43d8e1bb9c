/**
 * GET /api/datasets/:id/export on the real server: a generated scene with two layers exported whole and as
 * box / polygon / class subsets, as LAS and LAZ, read back with @vantage/las and compared point by point
 * (every attribute, every layer value) with the store's own points selected independently here; header
 * counts, bounds, scale/offset and CRS; a real file exported whole gives the source's points bit for bit;
 * rights (node-payload rules, share links in the URL), bad parameters, a client hanging up mid-download, and
 * laspy (lazrs) reading the LAZ where a Python with laspy is around.
 */
import { spawnSync } from 'node:child_process';
import fs from 'node:fs';
import http from 'node:http';
import os from 'node:os';
import path from 'node:path';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { createPointWriter, openPointFile, standardDimensions, type LasHeader } from '@vantage/las';
import type { PointChunk } from '@vantage/las/types';
import { ingest } from '@vantage/lod';
import { describeScene, generateScene } from '@vantage/scene';
import { createServer, type RunningServer, type VantageServer } from '@vantage/server';
import { DatasetExport } from '@vantage/export';
import type { DatasetMeta, LayerMeta, Store } from '@vantage/store';
import { sharedData } from './data.ts';
import { writeLayer } from './export-fixture.ts';
import { rawGet, type RawResponse } from './http.ts';

const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-export-'));
const storeDir = path.join(tmp, 'store');
const REAL = 'pdal/las_with_several_extra_byte_bloc.laz';
const POINTS = 60_000;
let vs: VantageServer, srv: RunningServer, store: Store, meta: DatasetMeta;
const tokens: Record<string, string> = {};
let viewLink = '', revokedLink = '';

// ------------------------------------------------------------------ HTTP
type Res = RawResponse;
function get(p: string, who?: string, headers: Record<string, string> = {}): Promise<Res> {
  return rawGet(srv.port, p, { ...headers, ...(who ? { authorization: `Bearer ${tokens[who]}` } : {}) });
}
async function api(method: string, p: string, who: string, json?: unknown): Promise<any> {
  const payload = json === undefined ? undefined : Buffer.from(JSON.stringify(json));
  return new Promise((resolve, reject) => {
    const req = http.request({
      host: '127.0.0.1', port: srv.port, path: p, method, agent: false,
      headers: { authorization: `Bearer ${tokens[who]}`, ...(payload ? { 'content-type': 'application/json', 'content-length': String(payload.length) } : {}) },
    }, (res) => {
      const chunks: Buffer[] = [];
      res.on('data', (c: Buffer) => chunks.push(c));
      res.on('end', () => resolve({ status: res.statusCode, body: JSON.parse(Buffer.concat(chunks).toString() || 'null') }));
    });
    req.on('error', reject);
    req.end(payload);
  });
}

// ------------------------------------------------------------------ points as comparable rows
/** One row per point: the integers, then every value in the order given (NaN as "NaN"). */
function rows(c: PointChunk, columns: ArrayLike<number | bigint>[], keep: (i: number) => boolean, out: string[]): void {
  for (let i = 0; i < c.count; i++) {
    if (!keep(i)) continue;
    let s = `${c.X[i]} ${c.Y[i]} ${c.Z[i]}`;
    for (const a of columns) s += ` ${String(a[i])}`;
    out.push(s);
  }
}

/** A node's layer columns as the store holds them (no-data where the layer does not cover the node). */
function layerCols(ds: string, layers: LayerMeta[], key: string): ArrayLike<number>[] {
  const out: ArrayLike<number>[] = [];
  for (const l of layers) {
    const cols = store.layerNode(ds, l.name, key)!;
    for (const a of l.attributes) out.push(cols.attributes[a.name] as ArrayLike<number>);
  }
  return out;
}

interface Filter { bbox?: number[]; polygon?: number[]; classes?: number[]; ranges?: [string, number, number][] }

/** pnpoly, written here again: the test's own selection, not the package's. */
function inPolygon(x: number, y: number, p: number[]): boolean {
  let inside = false;
  const n = p.length / 2;
  for (let a = 0, b = n - 1; a < n; b = a++) {
    const xa = p[2 * a]!, ya = p[2 * a + 1]!, xb = p[2 * b]!, yb = p[2 * b + 1]!;
    if ((ya > y) !== (yb > y) && x < ((xb - xa) * (y - ya)) / (yb - ya) + xa) inside = !inside;
  }
  return inside;
}

/** The store's points (of dataset `ds`) that `f` selects, as rows, with the integer bounds. */
function expectedRows(ds: string, f: Filter): { rows: string[]; min: number[]; max: number[] } {
  const m = store.getDataset(ds)!;
  const layers = store.listLayers(ds);
  const std = standardDimensions(m.pointFormat).map((d) => d.name);
  const extra = m.dimensions.filter((d) => !std.includes(d.name)).map((d) => d.name);
  const out: string[] = [];
  const min = [Infinity, Infinity, Infinity], max = [-Infinity, -Infinity, -Infinity];
  for (const node of store.nodes(ds)) {
    if (!node.numPoints) continue;
    const c = store.readNodePoints(ds, node);
    const cols = [...[...std, ...extra].map((n) => c.attributes[n] as ArrayLike<number>), ...layerCols(ds, layers, node.key)];
    // Range columns: stored attributes by name, layer ones as <layer>.<attribute>, with their no-data value.
    const ranges = (f.ranges ?? []).map(([name, lo, hi]) => {
      const [l, a] = name.split('.');
      if (!a) return { v: c.attributes[name] as ArrayLike<number>, lo, hi, none: undefined as number | undefined };
      const lm = layers.find((x) => x.name === l)!.attributes.find((x) => x.name === a)!;
      return { v: store.layerNode(ds, l!, node.key)!.attributes[a] as ArrayLike<number>, lo, hi, none: lm.noData === 'NaN' ? undefined : lm.noData };
    });
    const keep = (i: number) => {
      if (ranges.some((r) => !(r.v[i]! >= r.lo && r.v[i]! <= r.hi) || r.v[i] === r.none)) return false;
      const x = c.X[i]! * m.scale[0] + m.offset[0], y = c.Y[i]! * m.scale[1] + m.offset[1], z = c.Z[i]! * m.scale[2] + m.offset[2];
      const b = f.bbox;
      if (b && (x < b[0]! || y < b[1]! || z < b[2]! || x > b[3]! || y > b[4]! || z > b[5]!)) return false;
      if (f.polygon && !inPolygon(x, y, f.polygon)) return false;
      if (f.classes && !f.classes.includes((c.attributes.classification as Uint8Array)[i]!)) return false;
      const v = [c.X[i]!, c.Y[i]!, c.Z[i]!];
      for (let k = 0; k < 3; k++) { min[k] = Math.min(min[k]!, v[k]!); max[k] = Math.max(max[k]!, v[k]!); }
      return true;
    };
    rows(c, cols, keep, out);
  }
  return { rows: out.sort(), min, max };
}

/** A LAS/LAZ file's points as rows: standard attributes of its format, then its extra bytes in order. */
async function fileRows(file: string): Promise<{ rows: string[]; header: LasHeader }> {
  const r = await openPointFile(file);
  const out: string[] = [];
  try {
    const std = standardDimensions(r.header.pointFormat).map((d) => d.name);
    const extra = r.header.dimensions.filter((d) => d.extra).map((d) => d.name);
    for await (const c of r.chunks({ maxPoints: 100_000 })) rows(c, [...std, ...extra].map((n) => c.attributes[n] as ArrayLike<number>), () => true, out);
    return { rows: out.sort(), header: r.header };
  } finally {
    await r.close();
  }
}

async function download(query: string, who = 'owner', ds = 'site'): Promise<{ file: string; res: Res }> {
  const res = await get(`/api/datasets/${ds}/export?${query}`, who);
  expect(res.status, res.body.toString().slice(0, 300)).toBe(200);
  const format = /format=laz/.test(query) ? 'laz' : 'las';
  const file = path.join(tmp, `dl-${Math.random().toString(36).slice(2)}.${format}`);
  fs.writeFileSync(file, res.body);
  return { file, res };
}

// ------------------------------------------------------------------ layers by hand

/** Open file descriptors of this process on files of one dataset (its nodes.bin, its layers). */
function datasetFds(ds: string): number {
  const dir = store.layout.dataset(store.getDataset(ds)!.dir);
  let n = 0;
  for (const fd of fs.readdirSync('/proc/self/fd')) {
    try { if (fs.readlinkSync(`/proc/self/fd/${fd}`).startsWith(dir)) n++; } catch { /* closed meanwhile */ }
  }
  return n;
}
async function until(cond: () => boolean, ms = 5_000): Promise<void> {
  const t0 = Date.now();
  while (!cond() && Date.now() - t0 < ms) await new Promise((r) => setTimeout(r, 20));
}

beforeAll(async () => {
  const opts = { points: POINTS, seed: 11 };
  const sc = describeScene(opts);
  const scene = path.join(tmp, 'scene.las');
  const w = await createPointWriter(scene, { pointFormat: sc.pointFormat, version: '1.4', scale: sc.scale, offset: sc.offset, crs: { ...sc.crs, source: 'wkt' } });
  for (const c of generateScene(opts)) await w.writeChunk(c);
  await w.close();
  await ingest(storeDir, [scene], { id: 'site', maxLeafPoints: 8_000, workers: 1 });
  await ingest(storeDir, [sharedData(REAL)], { id: 'real', workers: 1 });
  vs = createServer({ storeDir, webRoot: path.join(tmp, 'no-web'), pipelineDirs: [], pipelineThreads: 1 });
  srv = await vs.listen(0, '127.0.0.1');
  store = vs.store;
  meta = store.getDataset('site')!;
  // Two layers: one covering the top levels only (the rest no-data), one with names longer than 32 bytes
  // whose first 32 bytes are equal (the second gets "~2").
  await writeLayer(store, 'site', 'marks', [{ name: 'rank', type: 'u16', value: (i) => i }, { name: 'half', type: 'f32', value: (i) => i / 2 }], 1);
  await writeLayer(store, 'site', 'change-detection', [
    { name: 'distance_to_reference_a', type: 'f32', value: (i, k) => k.length + i / 8 },
    { name: 'distance_to_reference_b', type: 'i32', value: (i) => -i },
  ], 30);
  const a = vs.access;
  for (const name of ['owner', 'viewer', 'stranger']) {
    const u = await a.users.create({ username: name, password: `${name} password 42`, role: 'user' });
    tokens[name] = (await a.users.createToken(u.id, 'test')).token;
    if (name === 'owner') { await a.datasets.set('site', { owner: u.id, public: false }); await a.datasets.set('real', { owner: u.id, public: false }); }
    if (name === 'viewer') await a.datasets.grant('site', u.id, 'view', null);
  }
  const ws = await api('POST', '/api/workspaces', 'owner', { name: 'export', datasets: ['site'] });
  viewLink = (await api('POST', `/api/workspaces/${ws.body.id}/links`, 'owner', { scope: 'view', expiresInDays: 1 })).body.token;
  const r = await api('POST', `/api/workspaces/${ws.body.id}/links`, 'owner', { scope: 'view', expiresInDays: 1 });
  revokedLink = r.body.token;
  expect((await api('DELETE', `/api/workspaces/${ws.body.id}/links/${r.body.id}`, 'owner')).status).toBe(200);
}, 240_000);

afterAll(async () => {
  await srv?.close();
  fs.rmSync(tmp, { recursive: true, force: true });
});

// The scene: 82 m square from (500000, 5400000).
const BBOX = [500010, 5400015, -1000, 500050, 5400060, 1000];
const POLY = [500005, 5400005, 500070, 5400020, 500040, 5400075, 500012, 5400050];
const CASES: { name: string; query: string; filter: Filter }[] = [
  { name: 'whole', query: '', filter: {} },
  { name: 'bbox', query: `&bbox=${BBOX.join(',')}`, filter: { bbox: BBOX } },
  { name: 'polygon', query: `&polygon=${POLY.join(',')}`, filter: { polygon: POLY } },
  { name: 'classes', query: '&classes=6,2', filter: { classes: [2, 6] } },
  { name: 'attribute and layer ranges', query: '&range=intensity:20000:26000;marks.half:0:2000', filter: { ranges: [['intensity', 20000, 26000], ['marks.half', 0, 2000]] } },
  { name: 'bbox + polygon + classes', query: `&bbox=${BBOX.join(',')}&polygon=${POLY.join(',')}&classes=2`, filter: { bbox: BBOX, polygon: POLY, classes: [2] } },
];

describe('export of a stored dataset', () => {
  for (const format of ['las', 'laz'] as const) {
    for (const c of CASES) {
      it(`${format}, ${c.name}: the store's points, every attribute and layer value, exactly`, async () => {
        const want = expectedRows('site', c.filter);
        expect(want.rows.length).toBeGreaterThan(c.name === 'whole' ? POINTS - 1 : 100);
        if (c.name !== 'whole') expect(want.rows.length).toBeLessThan(POINTS);
        const { file, res } = await download(`format=${format}${c.query}`);
        expect(res.headers['content-disposition']).toBe(`attachment; filename="site.${format}"`);
        expect(res.headers['x-vantage-points']).toBe(String(want.rows.length));
        if (format === 'las') expect(Number(res.headers['content-length'])).toBe(res.body.length);
        const got = await fileRows(file);
        const h = got.header;
        expect(h.versionMinor).toBe(4);
        expect(h.pointFormat).toBe(meta.pointFormat);
        expect(h.pointCount).toBe(want.rows.length);
        expect(h.scale).toEqual(meta.scale);
        expect(h.offset).toEqual(meta.offset);
        for (let k = 0; k < 3; k++) {
          expect(h.min[k]).toBe(want.min[k]! * meta.scale[k]! + meta.offset[k]!);
          expect(h.max[k]).toBe(want.max[k]! * meta.scale[k]! + meta.offset[k]!);
        }
        expect(h.crs.wkt).toBe(meta.crs.wkt);
        expect(h.extraBytes.map((d) => d.name)).toEqual(['change-detection.distance_to_ref', 'change-detection.distance_to_r~2', 'marks.rank', 'marks.half']);
        expect(h.extraBytes.map((d) => d.noData)).toEqual([NaN, -0x80000000, 65535, NaN]);
        expect(got.rows.length).toBe(want.rows.length);
        // Sorted rows: the same multiset of points, each with the same values in every column.
        for (let i = 0; i < want.rows.length; i++) if (got.rows[i] !== want.rows[i]) expect(got.rows[i]).toBe(want.rows[i]);
      }, 60_000);
    }
  }

  it('writeFile (one pass, header written last) makes the file the download streams: LAS byte for byte; LAZ but for where the chunk table offset is', async () => {
    for (const format of ['las', 'laz'] as const) {
      const { file } = await download(`format=${format}&polygon=${POLY.join(',')}`);
      const streamed = fs.readFileSync(file);
      const out = path.join(tmp, `written.${format}`);
      const ex = await DatasetExport.open(store, 'site', { format, filter: { polygon: POLY } });
      let h: LasHeader;
      try { h = await ex.writeFile(out); } finally { await ex.close(); }
      const written = fs.readFileSync(out);
      if (format === 'las') {
        expect(written.equals(streamed)).toBe(true);
        continue;
      }
      // The file has the offset in place; the stream has -1 there and the offset as its last 8 bytes.
      const at = h.offsetToPointData;
      const patched = Buffer.from(written);
      patched.writeBigInt64LE(-1n, at);
      expect(Buffer.concat([patched, written.subarray(at, at + 8)]).equals(streamed)).toBe(true);
    }
  });

  it('HEAD answers the headers (count included) without a body', async () => {
    const r = await new Promise<http.IncomingMessage & { bytes: number }>((resolve, reject) => {
      const req = http.request({ host: '127.0.0.1', port: srv.port, method: 'HEAD', path: '/api/datasets/site/export?format=laz&classes=6', headers: { authorization: `Bearer ${tokens.owner}` }, agent: false }, (res) => {
        let bytes = 0;
        res.on('data', (c: Buffer) => { bytes += c.length; });
        res.on('end', () => resolve(Object.assign(res, { bytes })));
      });
      req.on('error', reject);
      req.end();
    });
    expect(r.statusCode).toBe(200);
    expect(r.bytes).toBe(0);
    expect(Number(r.headers['x-vantage-points'])).toBe(expectedRows('site', { classes: [6] }).rows.length);
    expect(r.headers['content-disposition']).toBe('attachment; filename="site.laz"');
  });

  it('an empty selection is a valid file of 0 points', async () => {
    const { file } = await download('format=laz&bbox=0,0,0,1,1,1');
    const got = await fileRows(file);
    expect(got.header.pointCount).toBe(0);
    expect(got.rows).toEqual([]);
  });

  it('a real file ingested and exported whole gives the source\'s points, coordinates bit for bit', async () => {
    // Per point a 53-bit hash of its real coordinates (as float64 bits) and every attribute: sorted, the two
    // files must give the same list (a multiset compare that holds 700 k points in 11 MB).
    const f64 = new Float64Array(1), u32 = new Uint32Array(f64.buffer);
    const hashes = async (file: string, names: string[]): Promise<Float64Array> => {
      const r = await openPointFile(file);
      const { scale, offset } = r.header;
      const out = new Float64Array(r.header.pointCount);
      let n = 0;
      for await (const c of r.chunks({ maxPoints: 100_000 })) {
        const cols = names.map((nm) => c.attributes[nm] as ArrayLike<number | bigint>);
        for (let i = 0; i < c.count; i++) {
          let h1 = 0x811c9dc5, h2 = 0x9747b28c;
          const mix = (v: number) => {
            f64[0] = v;
            h1 = Math.imul(h1 ^ u32[0]!, 16777619); h1 = Math.imul(h1 ^ u32[1]!, 16777619);
            h2 = Math.imul(h2 ^ u32[1]!, 0x85ebca6b); h2 = Math.imul(h2 ^ u32[0]!, 0xc2b2ae35) ^ (h2 >>> 13);
          };
          mix(c.X[i]! * scale[0]! + offset[0]!); mix(c.Y[i]! * scale[1]! + offset[1]!); mix(c.Z[i]! * scale[2]! + offset[2]!);
          for (const a of cols) mix(Number(a[i]));
          out[n++] = (h1 >>> 0) * 2 ** 21 + (h2 >>> 11);
        }
      }
      await r.close();
      expect(n).toBe(out.length);
      return out.sort();
    };
    const src = await openPointFile(sharedData(REAL));
    const names = src.header.dimensions.map((d) => d.name);
    const described = (h: LasHeader) => h.dimensions.filter((d) => d.extra).map((d) => [d.name, d.type, d.scale, d.offset, d.noData, d.description]);
    const srcDims = described(src.header);
    const gpsTimeType = src.header.globalEncoding & 1;
    expect(gpsTimeType).toBe(1); // adjusted standard GPS time
    expect(srcDims.length).toBeGreaterThan(1);
    await src.close();
    const want = await hashes(sharedData(REAL), names);
    const { file } = await download('format=laz', 'owner', 'real');
    const out = await openPointFile(file);
    expect(out.header.pointCount).toBe(want.length);
    expect(out.header.dimensions.map((d) => d.name)).toEqual(names);
    // Extra bytes keep type, scale, offset, no-data and description.
    expect(described(out.header)).toEqual(srcDims);
    // The GPS time type (the store keeps the times, not the flag: inferred from their range).
    expect(out.header.globalEncoding & 1).toBe(gpsTimeType);
    await out.close();
    const got = await hashes(file, names);
    expect(got.length).toBe(want.length);
    const first = got.findIndex((h, i) => h !== want[i]);
    expect(first, 'the first point (in hash order) that differs').toBe(-1);
    // The LAS export holds the very records of the LAZ one.
    const las = (await download('format=las', 'owner', 'real')).file;
    const records = async (f: string) => {
      const r = await openPointFile(f);
      const parts: Buffer[] = [];
      for await (const b of r.records()) parts.push(Buffer.from(b.data));
      await r.close();
      return Buffer.concat(parts);
    };
    expect((await records(las)).equals(await records(file))).toBe(true);
  }, 120_000);
});

describe('export rights and parameters', () => {
  it('follows the node payloads\' rights: invisible datasets are 404 for anonymous callers and strangers', async () => {
    for (const who of [undefined, 'stranger']) {
      const r = await get('/api/datasets/site/export?format=laz', who);
      expect(r.status).toBe(404);
      expect(JSON.parse(r.body.toString()).error.code).toBe('dataset_not_found');
      expect(r.status).toBe((await get(`/api/datasets/site/v/${meta.dir.split('@')[1]}/nodes/r`, who)).status);
    }
    expect((await get('/api/datasets/site/export?format=las&classes=6', 'viewer')).status).toBe(200);
  });

  it('a share link token in the URL (a download link cannot send headers) works as the header does; a revoked one does not', async () => {
    const ok = await get(`/api/datasets/site/export?format=las&classes=6&share=${viewLink}`);
    expect(ok.status).toBe(200);
    expect(ok.body.length).toBeGreaterThan(375);
    expect((await get(`/api/datasets/site/export?format=las&classes=6&share=${revokedLink}`)).status).toBe(404);
    expect((await get('/api/datasets/site/export?format=las&share=vl_nonsense')).status).toBe(404);
    // The link's workspace does not hold "real": the token gives nothing there.
    expect((await get(`/api/datasets/real/export?format=las&share=${viewLink}`)).status).toBe(404);
  });

  it('answers bad parameters with a 400 naming the field and the problem (and keeps no file open)', async () => {
    await new Promise((r) => setTimeout(r, 300)); // earlier downloads close their files just after their last byte
    const fdsBefore = datasetFds('site');
    const cases: [string, RegExp][] = [
      ['format=zip', /format: format must be "las" or "laz"/],
      ['', /format/],
      ['format=las&bbox=1,2,3,4,5', /bbox: needs 6 numbers minx,miny,minz,maxx,maxy,maxz, got 5/],
      ['format=las&bbox=1,2,3,0,5,6', /bbox: minx 1 exceeds maxx 0/],
      ['format=las&bbox=1,2,x,4,5,6', /bbox: value 3 \("x"\) is not a finite number/],
      ['format=las&polygon=1,2,3,4', /polygon: needs at least 3 vertices x1,y1,x2,y2,x3,y3, got 2/],
      ['format=las&polygon=1,2,3,4,5', /polygon: needs x,y pairs/],
      ['format=las&classes=2,300', /classes: "300" is not a class value/],
      ['format=las&range=intensity', /range: "intensity" is not attribute:min:max/],
      ['format=las&range=intensity:5:1', /range: the min 5 of intensity exceeds its max 1/],
      ['format=las&range=nope:1:2', /^invalid query: range: dataset "site" has no attribute "nope" \(attributes: intensity, .*marks\.rank/],
    ];
    for (const [q, msg] of cases) {
      const r = await get(`/api/datasets/site/export?${q}`, 'owner');
      expect(r.status, q).toBe(400);
      const e = JSON.parse(r.body.toString()).error;
      expect(e.code).toBe('bad_request');
      expect(e.message, q).toMatch(msg);
      expect(e.message).not.toMatch(/\n\s+at /);
    }
    expect(datasetFds('site')).toBe(fdsBefore);
  });

  it('a client hanging up mid-download, or reading slowly, stops the export and frees its files', async () => {
    // Nothing else reads "real" now (earlier downloads close their files just after their last byte).
    await until(() => datasetFds('real') === 0);
    expect(datasetFds('real')).toBe(0);
    // A LAS of the real dataset (~40 MB): far more than the socket buffers hold.
    const req = http.request({ host: '127.0.0.1', port: srv.port, path: '/api/datasets/real/export?format=las', headers: { authorization: `Bearer ${tokens.owner}` }, agent: false });
    const res = await new Promise<http.IncomingMessage>((resolve, reject) => { req.on('response', resolve); req.on('error', reject); req.end(); });
    expect(res.statusCode).toBe(200);
    const total = Number(res.headers['content-length']);
    await new Promise<void>((resolve) => res.once('data', () => resolve()));
    res.pause();
    // Backpressure: with the reader paused the server waits for the socket (its export still open), it does not buffer the rest.
    await new Promise((r) => setTimeout(r, 300));
    expect(datasetFds('real')).toBeGreaterThan(0);
    expect(res.readableLength).toBeLessThan(total / 2);
    req.destroy();
    await until(() => datasetFds('real') === 0);
    expect(datasetFds('real')).toBe(0);
    // The server is fine afterwards.
    expect((await get('/api/datasets/site/export?format=las&classes=6', 'owner')).status).toBe(200);
  });
});

/** A Python with laspy and lazrs: $VANTAGE_LASPY_PYTHON, else the venv scripts use on this machine. */
function laspyPython(): string | null {
  for (const p of [process.env.VANTAGE_LASPY_PYTHON, '/tmp/venv/bin/python', 'python3']) {
    if (!p) continue;
    const r = spawnSync(p, ['-c', 'import laspy, lazrs'], { encoding: 'utf8' });
    if (r.status === 0) return p;
  }
  return null;
}
const PY = laspyPython();

describe.skipIf(!PY)('laspy reads the export', () => {
  it('laspy (lazrs) reads the LAZ: the same points and extra bytes as our reader', async () => {
    const { file } = await download(`format=laz&bbox=${BBOX.join(',')}`);
    const script = `
import json, sys, laspy, numpy as np
l = laspy.read(sys.argv[1])
eb = list(l.point_format.extra_dimension_names)
print(json.dumps({ "count": int(l.header.point_count), "n": len(l.points), "extra": eb,
  "X": int(np.sum(l.X.astype(np.int64))), "cls": int(np.sum(l.classification.astype(np.int64))),
  "rank": int(np.sum(l[eb[2]][l[eb[2]] != 65535].astype(np.int64))),
  "distb": int(np.sum(l[eb[1]].astype(np.int64))) }))`;
    const r = spawnSync(PY!, ['-c', script, file], { encoding: 'utf8' });
    expect(r.status, r.stderr).toBe(0);
    const py = JSON.parse(r.stdout);
    const ours = await openPointFile(file);
    let X = 0, cls = 0, rank = 0, distb = 0, n = 0;
    const names = ours.header.dimensions.filter((d) => d.extra).map((d) => d.name);
    for await (const c of ours.chunks({ maxPoints: 100_000 })) {
      const rk = c.attributes[names[2]!] as Uint16Array, db = c.attributes[names[1]!] as Int32Array;
      for (let i = 0; i < c.count; i++, n++) {
        X += c.X[i]!; cls += (c.attributes.classification as Uint8Array)[i]!; distb += db[i]!;
        if (rk[i] !== 65535) rank += rk[i]!;
      }
    }
    await ours.close();
    expect(py).toEqual({ count: n, n, extra: ['change-detection.distance_to_ref', 'change-detection.distance_to_r~2', 'marks.rank', 'marks.half'], X, cls, rank, distb });
  }, 60_000);
});
