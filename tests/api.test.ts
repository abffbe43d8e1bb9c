import { execFileSync } from 'node:child_process';
import fs from 'node:fs';
import http from 'node:http';
import os from 'node:os';
import path from 'node:path';
import zlib from 'node:zlib';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { decodeNode } from '@vantage/codec';
import { encodeRecords } from '@vantage/las';
import { ingest } from '@vantage/lod';
import { createServer, type RunningServer } from '@vantage/server';
import { Store, type DatasetMeta, type NodeRecord } from '@vantage/store';
import { REPO_ROOT, sharedData } from './data.ts';
import { json, rawGet, type RawResponse } from './http.ts';
import { sourceRecords } from './records.ts';

const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-api-'));
const storeDir = path.join(tmp, 'store');
const autzenFile = sharedData('pdal/autzen_trim.laz');
const sceneFile = path.join(tmp, 'scene.las');
const agent = new http.Agent({ keepAlive: true, maxSockets: 8 });
let server: RunningServer;
let port = 0;
let store: Store;

type Res = RawResponse;
const get = (p: string, headers: Record<string, string> = {}, method = 'GET', atPort = port): Promise<Res> => rawGet(atPort, p, headers, { method, agent });


const meta = (id: string): DatasetMeta => store.getDataset(id)!;
const version = (id: string): string => meta(id).dir.split('@')[1];
const nodeUrl = (id: string, key: string, v = version(id)): string => `/api/datasets/${id}/v/${v}/nodes/${key}`;

beforeAll(async () => {
  execFileSync(process.execPath, [path.join(REPO_ROOT, 'apps/cli/bin/vantage.js'), 'generate', '--points', '300k', '--seed', '7', '--out', sceneFile, '--json'],
    { stdio: ['ignore', 'ignore', 'inherit'] });
  // Small leaves and grids: deep trees with many nodes, so paging is exercised.
  await ingest(storeDir, [autzenFile], { id: 'autzen', maxLeafPoints: 4_000, gridSize: 32, workers: 2 });
  await ingest(storeDir, [sceneFile], { id: 'scene', maxLeafPoints: 10_000, gridSize: 32, workers: 2 });
  store = Store.open(storeDir, { create: false });
  const vs = createServer({ storeDir, webRoot: path.join(tmp, 'no-web-build') });
  // The tile API of public datasets (rights are tested in access.test.ts).
  for (const id of ['autzen', 'scene']) await vs.access.datasets.set(id, { public: true });
  server = await vs.listen(0, '127.0.0.1');
  port = Number(new URL(server.url).port);
});

afterAll(async () => {
  await server?.close();
  store?.close();
  agent.destroy();
  fs.rmSync(tmp, { recursive: true, force: true });
});

function expectApiError(r: Res, status: number, code?: string): void {
  expect(r.status, r.body.toString()).toBe(status);
  expect(r.headers['content-type']).toMatch(/^application\/json/);
  const text = r.body.toString('utf8');
  const e = JSON.parse(text).error;
  expect(typeof e.code).toBe('string');
  expect(typeof e.message).toBe('string');
  if (code) expect(e.code).toBe(code);
  expect(text).not.toMatch(/\n\s+at |\bat [A-Za-z.]+ \(/); // no stack trace
  expect(text).not.toContain(tmp); // no file system path
  expect(text).not.toContain(REPO_ROOT);
}

describe('datasets', () => {
  it('lists the datasets with their current version', async () => {
    const r = await get('/api/datasets');
    expect(r.status).toBe(200);
    expect(r.headers['x-content-type-options']).toBe('nosniff');
    expect(r.headers['x-frame-options']).toBe('DENY');
    expect(r.headers['content-security-policy']).toMatch(/default-src 'self'/);
    const list = json(r).datasets;
    expect(list.map((d: any) => d.id).sort()).toEqual(['autzen', 'scene']);
    for (const d of list) {
      const m = meta(d.id);
      expect(d).toEqual({
        id: m.id, name: m.name, pointCount: m.pointCount, nodeCount: m.nodeCount, depth: m.depth, bytes: m.bytes,
        min: m.min, max: m.max, crs: { ...m.crs, name: m.crs.epsg ? `EPSG:${m.crs.epsg}` : expect.any(String) }, frame: m.frame, footprint: m.footprint, version: version(m.id),
        // The library's fields: no owner (nobody uploaded these), public (no access control), the extent's area, the ingest's thumbnail.
        owner: null, ownerName: null, public: true, points: m.pointCount, areaM2: expect.any(Number), createdAt: m.createdAt,
        thumbnail: `/api/datasets/${m.id}/thumbnail?v=${version(m.id)}`,
      });
      expect(d.frame).toBe('wgs84');
    }
    expect(list.find((d: any) => d.id === 'autzen').pointCount).toBe(110_000);
    expect(list.find((d: any) => d.id === 'scene').pointCount).toBe(300_000);
  });

  it('gives one dataset with its cube, dimensions and URL templates', async () => {
    const r = await get('/api/datasets/scene');
    expect(r.status).toBe(200);
    const d = json(r);
    const m = meta('scene');
    expect(d.id).toBe('scene');
    expect(d.version).toBe(version('scene'));
    expect(d.codec).toBe('vpc2+br');
    expect(d.gridSize).toBe(32);
    expect(d.scale).toEqual(m.scale);
    expect(d.offset).toEqual(m.offset);
    for (let a = 0; a < 3; a++) {
      expect(d.cube.min[a]).toBeCloseTo(m.cubeMin[a] * m.scale[a] + m.offset[a], 9);
      expect(d.cube.size[a]).toBeCloseTo(2 ** m.cubeBits * m.scale[a], 9);
      // The cube holds every point.
      expect(d.cube.min[a]).toBeLessThanOrEqual(m.min[a]);
      expect(d.cube.min[a] + d.cube.size[a]).toBeGreaterThanOrEqual(m.max[a]);
    }
    expect(d.urls).toEqual({ hierarchy: '/api/datasets/scene/hierarchy', node: `/api/datasets/scene/v/${version('scene')}/nodes/{key}` });
    const cls = d.dimensions.find((x: any) => x.name === 'classification');
    expect(cls.type).toBe('u8');
    expect(typeof cls.min).toBe('number');
    expect(d.crs.epsg).toBe(32632);
    expect(d.frame).toBe('wgs84');
    expectApiError(await get('/api/datasets/nope'), 404, 'dataset_not_found');
    expectApiError(await get('/api/datasets/NotAnId'), 400, 'bad_request');
    expectApiError(await get(`/api/datasets/${'a'.repeat(65)}`), 400, 'bad_request');
  });
});

describe('hierarchy', () => {
  it('pages: depth-1 pages from the root, then below each "more" key, cover exactly the stored nodes', async () => {
    for (const id of ['autzen', 'scene']) {
      const all = store.nodes(id);
      expect(all.length).toBeGreaterThan(20);
      const byKey = new Map(all.map((n) => [n.key, n]));
      const seen = new Map<string, any>();
      const queue = ['r'];
      let pages = 0;
      while (queue.length) {
        const root = queue.shift()!;
        const r = await get(`/api/datasets/${id}/hierarchy?root=${root}&depth=1`);
        expect(r.status).toBe(200);
        pages++;
        const page = json(r);
        expect(page.root).toBe(root);
        expect(page.depth).toBe(1);
        expect(page.nodes[0].key).toBe(root);
        for (const n of page.nodes) {
          expect(n.key.startsWith(root)).toBe(true);
          expect(n.key.length - root.length).toBeLessThanOrEqual(1);
          seen.set(n.key, n);
        }
        // "more" = keys at the lower edge of the page that have children the page does not hold.
        const edge = page.nodes.filter((n: any) => n.key.length === root.length + 1 && n.childMask);
        expect(page.more.sort()).toEqual(edge.map((n: any) => n.key).sort());
        queue.push(...page.more);
      }
      expect(pages).toBeGreaterThan(2);
      expect([...seen.keys()].sort()).toEqual([...byKey.keys()].sort());
      for (const [k, n] of seen) {
        const s = byKey.get(k)!;
        expect(n).toEqual({ key: s.key, numPoints: s.numPoints, min: s.min, max: s.max, spacing: s.spacing, geometricError: s.geometricError, childMask: s.childMask, byteSize: s.byteSize });
      }
    }
  });

  it('defaults to depth 4, caches with an ETag and validates its parameters', async () => {
    const r = await get('/api/datasets/scene/hierarchy');
    expect(r.status).toBe(200);
    const page = json(r);
    expect(page.root).toBe('r');
    expect(page.depth).toBe(4);
    expect(page.nodes.map((n: any) => n.key).sort()).toEqual(store.nodes('scene', { maxLevel: 4 }).map((n) => n.key).sort());
    expect(page.more).toEqual(store.nodes('scene', { maxLevel: 4 }).filter((n) => n.level === 4 && n.childMask).map((n) => n.key));
    expect(r.headers.etag).toMatch(/^"[a-z0-9-]+"$/);
    expect(r.headers['cache-control']).toMatch(/max-age=\d+/);
    const again = await get('/api/datasets/scene/hierarchy', { 'if-none-match': r.headers.etag! });
    expect(again.status).toBe(304);
    expect(again.body.length).toBe(0);
    expectApiError(await get('/api/datasets/scene/hierarchy?depth=9'), 400, 'bad_request');
    expectApiError(await get('/api/datasets/scene/hierarchy?depth=0'), 400, 'bad_request');
    expectApiError(await get('/api/datasets/scene/hierarchy?depth=2.5'), 400, 'bad_request');
    expectApiError(await get('/api/datasets/scene/hierarchy?root=x'), 400, 'bad_request');
    expectApiError(await get('/api/datasets/scene/hierarchy?root=r&root=r0'), 400, 'bad_request');
    expectApiError(await get(`/api/datasets/scene/hierarchy?root=r${'7'.repeat(29)}`), 404, 'node_not_found');
    expectApiError(await get('/api/datasets/nope/hierarchy'), 404, 'dataset_not_found');
  });
});

describe('node payloads', () => {
  for (const [id, file] of [['autzen', autzenFile], ['scene', sceneFile]] as const) {
    it(`${id}: br payloads decode to exactly the ingested points`, async () => {
      const src = await sourceRecords(file);
      const rl = src.header.recordLength;
      const got: string[] = [];
      const nodes = store.nodes(id);
      await Promise.all(nodes.map(async (n) => {
        const r = await get(nodeUrl(id, n.key), { 'accept-encoding': 'br' });
        if (n.numPoints === 0) {
          expect(r.status).toBe(204);
          expect(r.body.length).toBe(0);
          return;
        }
        expect(r.status).toBe(200);
        expect(r.headers['content-encoding']).toBe('br');
        expect(r.headers['content-type']).toBe('application/vnd.vantage.vpc2');
        expect(Number(r.headers['content-length'])).toBe(n.byteSize);
        const chunk = decodeNode(zlib.brotliDecompressSync(r.body));
        expect(chunk.count).toBe(n.numPoints);
        const rec = encodeRecords(src.header, chunk);
        for (let i = 0; i < chunk.count; i++) got.push(Buffer.from(rec.subarray(i * rl, (i + 1) * rl)).toString('hex'));
      }));
      expect(got.length).toBe(src.records.length);
      expect(got.sort()).toEqual(src.records);
    });
  }

  it('gzip and identity negotiation give the same bytes; caching headers; 304', async () => {
    const nodes = store.nodes('scene').filter((n) => n.numPoints > 0).slice(0, 6);
    for (const n of nodes) {
      const url = nodeUrl('scene', n.key);
      const br = await get(url, { 'accept-encoding': 'gzip, deflate, br, zstd' });
      expect(br.headers['content-encoding']).toBe('br');
      const raw = zlib.brotliDecompressSync(br.body);
      const gz = await get(url, { 'accept-encoding': 'gzip, deflate' });
      expect(gz.status).toBe(200);
      expect(gz.headers['content-encoding']).toBe('gzip');
      expect(zlib.gunzipSync(gz.body).equals(raw)).toBe(true);
      const noBr = await get(url, { 'accept-encoding': 'br;q=0, gzip' });
      expect(noBr.headers['content-encoding']).toBe('gzip');
      for (const h of [{}, { 'accept-encoding': 'identity' }, { 'accept-encoding': 'deflate' }] as Record<string, string>[]) {
        const id = await get(url, h);
        expect(id.status).toBe(200);
        expect(id.headers['content-encoding']).toBeUndefined();
        expect(id.body.equals(raw)).toBe(true);
      }
      for (const r of [br, gz]) {
        expect(r.headers.etag).toBe(`"${version('scene')}-${n.key}"`);
        expect(r.headers['cache-control']).toBe('public, max-age=31536000, immutable');
        expect(r.headers.vary).toBe('Accept-Encoding');
        expect(r.headers['content-type']).toBe('application/vnd.vantage.vpc2');
      }
      for (const inm of [br.headers.etag!, `W/${br.headers.etag}`, `"other", ${br.headers.etag}`, '*']) {
        const nm = await get(url, { 'accept-encoding': 'br', 'if-none-match': inm });
        expect(nm.status).toBe(304);
        expect(nm.body.length).toBe(0);
        expect(nm.headers.etag).toBe(br.headers.etag);
      }
      expect((await get(url, { 'accept-encoding': 'br', 'if-none-match': '"nope"' })).status).toBe(200);
    }
    const head = await get(nodeUrl('scene', 'r'), { 'accept-encoding': 'br' }, 'HEAD');
    expect(head.status).toBe(200);
    expect(head.body.length).toBe(0);
    expect(Number(head.headers['content-length'])).toBe(store.node('scene', 'r')!.byteSize);
  });

  it('rejects bad ids, keys and versions with JSON errors', async () => {
    const v = version('scene');
    expectApiError(await get(`/api/datasets/scene/v/${v}/nodes/r9`), 400, 'bad_request');
    expectApiError(await get(`/api/datasets/scene/v/${v}/nodes/x0`), 400, 'bad_request');
    expectApiError(await get(`/api/datasets/scene/v/${v}/nodes/r${'0'.repeat(31)}`), 400, 'bad_request');
    expectApiError(await get(`/api/datasets/scene/v/${v}/nodes/r${'0'.repeat(5000)}`), 400, 'bad_request');
    expectApiError(await get(`/api/datasets/scene/v/${v}/nodes/r${'7'.repeat(30)}`), 404, 'node_not_found');
    expectApiError(await get(`/api/datasets/nope/v/${v}/nodes/r`), 404, 'dataset_not_found');
    expectApiError(await get('/api/datasets/scene/v/BAD_VERSION/nodes/r'), 400, 'bad_request');
    const stale = await get('/api/datasets/scene/v/1-abc-def/nodes/r');
    expectApiError(stale, 404, 'stale_version');
    expect(json(stale).error.current).toBe(v);
    expectApiError(await get('/api/nope'), 404, 'not_found');
    expectApiError(await get('/api/datasets/scene/nodes/r'), 404, 'not_found');
    expectApiError(await get('/api/datasets', {}, 'POST'), 404, 'not_found');
  });

  it('path traversal attempts never reach a file', async () => {
    const v = version('scene');
    const attempts = [
      `/api/datasets/scene/v/${v}/nodes/..%2F..%2F..%2Fcatalog.sqlite`,
      `/api/datasets/scene/v/${v}/nodes/..%2f..%2fnodes.bin`,
      `/api/datasets/scene/v/${v}/nodes/r%2F..%2F..%2F..%2Fcatalog.sqlite`,
      `/api/datasets/scene/v/${v}/nodes/%2Fetc%2Fpasswd`,
      `/api/datasets/scene/v/${v}/nodes/r%00`,
      `/api/datasets/scene/v/${v}/nodes/r%2e%2e`,
      `/api/datasets/scene/v/..%2F..%2F/nodes/r`,
      `/api/datasets/scene/v/${v}%2F..%2F..%2Fcatalog.sqlite/nodes/r`,
      '/api/datasets/..%2F..%2Fcatalog.sqlite',
      '/api/datasets/%2Fetc%2Fpasswd/hierarchy',
      '/api/datasets/scene%2F..%2F..%2Fetc/hierarchy',
      `/api/datasets/scene/v/${v}/nodes/../../../../catalog.sqlite`,
      '/api/datasets/scene/../../../catalog.sqlite',
      '/api/datasets//etc/passwd',
      `/api/datasets/scene/v/${v}/nodes/${encodeURIComponent(path.join(storeDir, 'catalog.sqlite'))}`,
      `/api/datasets/scene/v/${v}/nodes/%E0%A4%A`,
      `/api/datasets/scene/hierarchy?root=..%2F..%2Fcatalog.sqlite`,
      `/api/datasets/scene/hierarchy?root=${encodeURIComponent('/etc/passwd')}`,
    ];
    for (const a of attempts) {
      const r = await get(a, { 'accept-encoding': 'br' });
      expect([400, 404], `${a} → ${r.status}`).toContain(r.status);
      expectApiError(r, r.status);
      expect(r.body.toString('latin1')).not.toMatch(/SQLite format|root:x:0/);
    }
    // Outside /api: the static handler refuses too, and nothing leaks.
    for (const a of ['/../../etc/passwd', '/..%2F..%2Fetc%2Fpasswd', '/%2e%2e/%2e%2e/etc/passwd', `/${encodeURIComponent(path.join(storeDir, 'catalog.sqlite'))}`]) {
      const r = await get(a);
      expect(r.status, a).toBeGreaterThanOrEqual(400);
      expect(r.status, a).toBeLessThan(500);
      expect(r.body.toString('latin1')).not.toMatch(/SQLite format|root:x:0/);
      expect(r.body.toString('latin1')).not.toMatch(/\n\s+at /);
    }
  });
});

describe('cross-dataset query', () => {
  it('finds the nodes of both datasets in a box over both, none far away', async () => {
    const r = await get('/api/query?frame=wgs84&bbox=-180,-90,180,90');
    expect(r.status).toBe(200);
    const ds = json(r).datasets;
    expect(ds.map((d: any) => d.id).sort()).toEqual(['autzen', 'scene']);
    for (const d of ds) {
      expect(d.version).toBe(version(d.id));
      // The whole of each dataset is inside the box: every node comes back.
      expect(d.nodes.map((n: any) => n.key).sort()).toEqual(store.nodes(d.id).map((n: NodeRecord) => n.key).sort());
      expect(Object.keys(d.nodes[0]).sort()).toEqual(['byteSize', 'childMask', 'geometricError', 'key', 'max', 'min', 'numPoints', 'spacing']);
    }
    // A box from Oregon to Germany, capped at level 1.
    const a = meta('autzen').footprint, s = meta('scene').footprint;
    const both = json(await get(`/api/query?frame=wgs84&bbox=${Math.min(a[0], s[0])},${Math.min(a[1], s[1])},${Math.max(a[2], s[2])},${Math.max(a[3], s[3])}&maxLevel=1`));
    expect(both.datasets.map((d: any) => d.id).sort()).toEqual(['autzen', 'scene']);
    for (const d of both.datasets) expect(d.nodes.every((n: any) => n.key.length <= 2)).toBe(true);
    // Far away (the Gulf of Guinea), and a local-frame box: nothing.
    expect(json(await get('/api/query?frame=wgs84&bbox=0,0,1,1')).datasets).toEqual([]);
    expect(json(await get('/api/query?frame=local&bbox=-1e9,-1e9,1e9,1e9')).datasets).toEqual([]);
  });

  it('transforms a small lon/lat box into the dataset CRS: only nodes near it', async () => {
    const m = meta('scene');
    const fp = m.footprint;
    // The south-west eighth of the scene's footprint.
    const box = [fp[0], fp[1], fp[0] + (fp[2] - fp[0]) / 8, fp[1] + (fp[3] - fp[1]) / 8];
    const r = json(await get(`/api/query?frame=wgs84&bbox=${box.join(',')}`));
    expect(r.datasets.map((d: any) => d.id)).toEqual(['scene']);
    const keys = r.datasets[0].nodes.map((n: any) => n.key);
    expect(keys).toContain('r');
    expect(keys.length).toBeLessThan(m.nodeCount);
    // Nodes entirely in the north-east quarter of the dataset are not returned.
    const midX = (m.min[0] + m.max[0]) / 2, midY = (m.min[1] + m.max[1]) / 2;
    for (const n of r.datasets[0].nodes) expect(n.min[0] < midX || n.min[1] < midY).toBe(true);
    // The points of the south-west corner are all in returned nodes (no node was missed).
    const leaves = store.nodes('scene').filter((n) => n.max[0] <= m.min[0] + (m.max[0] - m.min[0]) / 20 && n.max[1] <= m.min[1] + (m.max[1] - m.min[1]) / 20);
    for (const n of leaves) expect(keys).toContain(n.key);
    // minGeometricError stops refining below nodes that are fine enough.
    const ge = json(await get(`/api/query?frame=wgs84&bbox=${box.join(',')}&minGeometricError=1000000`));
    expect(ge.datasets[0].nodes.map((n: any) => n.key).every((k: string) => k.length <= 2)).toBe(true);
  });

  it('validates the query', async () => {
    for (const q of [
      '', 'frame=wgs84', 'bbox=0,0,1,1', 'frame=mars&bbox=0,0,1,1', 'frame=wgs84&bbox=0,0,1', 'frame=wgs84&bbox=0,0,1,1,2',
      'frame=wgs84&bbox=0,0,a,1', 'frame=wgs84&bbox=0,0,Infinity,1', 'frame=wgs84&bbox=0,0,NaN,1', 'frame=wgs84&bbox=1,0,0,1',
      'frame=wgs84&bbox=0,1,1,0', 'frame=wgs84&bbox=0,,1,1', 'frame=wgs84&bbox=-200,0,1,1', 'frame=wgs84&bbox=0,0,1,1&maxLevel=-1',
      'frame=wgs84&bbox=0,0,1,1&maxLevel=31', 'frame=wgs84&bbox=0,0,1,1&maxLevel=x', 'frame=wgs84&bbox=0,0,1,1&minGeometricError=-1',
      'frame=wgs84&bbox=0,0,1,1&minGeometricError=abc', 'frame=wgs84&bbox=0,0,1,1&bbox=0,0,1,1',
    ]) {
      expectApiError(await get(`/api/query?${q}`), 400, 'bad_request');
    }
  });
});

describe('server', () => {
  it('answers / with a page listing the datasets while the viewer is not built', async () => {
    const r = await get('/', { accept: 'text/html' });
    expect(r.status).toBe(200);
    expect(r.headers['content-type']).toMatch(/text\/html/);
    const html = r.body.toString();
    expect(html).toMatch(/not built/);
    expect(html).toContain('autzen');
    expect(html).toContain('scene');
    expect(r.headers['x-frame-options']).toBe('DENY');
    expect(r.headers['content-security-policy']).toMatch(/worker-src 'self' blob:/);
    expect(r.headers['content-security-policy']).toMatch(/img-src 'self' data:/);
  });

  it('serves the web build from webRoot when there is one', async () => {
    const web = path.join(tmp, 'web');
    fs.mkdirSync(path.join(web, 'assets'), { recursive: true });
    fs.writeFileSync(path.join(web, 'index.html'), '<!doctype html><title>viewer</title>');
    fs.writeFileSync(path.join(web, 'assets', 'app-abc123.js'), 'console.log(1)');
    const s = await createServer({ storeDir, webRoot: web }).listen(0, '127.0.0.1');
    try {
      const idx = await fetch(`${s.url}/`);
      expect(await idx.text()).toContain('viewer');
      const js = await fetch(`${s.url}/assets/app-abc123.js`);
      expect(js.headers.get('content-type')).toMatch(/javascript/);
      expect(js.headers.get('cache-control')).toMatch(/immutable/);
      const route = await fetch(`${s.url}/some/client/route`, { headers: { accept: 'text/html' } });
      expect(await route.text()).toContain('viewer');
      const api = await fetch(`${s.url}/api/unknown`);
      expect(api.status).toBe(404);
      expect((await api.json()).error.code).toBe('not_found');
    } finally {
      await s.close();
    }
  });
});

describe('security headers', () => {
  it('are on every kind of response: node payloads (fast path), JSON, errors, event streams, processes, static files', async () => {
    const web = path.join(tmp, 'web-headers');
    fs.mkdirSync(path.join(web, 'assets'), { recursive: true });
    fs.writeFileSync(path.join(web, 'index.html'), '<!doctype html><title>viewer</title>');
    fs.writeFileSync(path.join(web, 'assets', 'app-def456.js'), 'console.log(2)');
    const s = await createServer({ storeDir, webRoot: web }).listen(0, '127.0.0.1');
    try {
      const v = version('scene');
      const n = store.nodes('scene').find((x) => x.numPoints > 0)!;
      const node = nodeUrl('scene', n.key);
      // [server, method, path, request headers, expected status]: one of each class of response.
      const cases: [number, string, string, Record<string, string>, number][] = [
        [port, 'GET', node, { 'accept-encoding': 'br' }, 200],
        [port, 'GET', node, { 'accept-encoding': 'gzip' }, 200],
        [port, 'GET', node, {}, 200],
        [port, 'GET', node, { 'if-none-match': `"${v}-${n.key}"` }, 304],
        [port, 'HEAD', node, { 'accept-encoding': 'br' }, 200],
        [port, 'GET', `/api/datasets/scene/v/${v}/nodes/r9`, {}, 400],
        [port, 'GET', `/api/datasets/scene/v/${v}/nodes/%E0%A4%A`, {}, 400],
        [port, 'GET', `/api/datasets/nope/v/${v}/nodes/r`, {}, 404],
        [port, 'GET', '/api/datasets/scene/v/1-abc-def/nodes/r', {}, 404],
        [port, 'GET', '/api/datasets', {}, 200],
        [port, 'GET', '/api/datasets/scene', {}, 200],
        [port, 'GET', '/api/datasets/scene/hierarchy?depth=1', {}, 200],
        [port, 'GET', '/api/query?frame=wgs84&bbox=-180,-90,180,90', {}, 200],
        [port, 'GET', '/api/datasets/nope', {}, 404],
        [port, 'GET', '/api/nope', {}, 404],
        [port, 'GET', '/api/auth/me', {}, 200],
        [port, 'GET', '/api/tokens', {}, 401],
        [port, 'POST', '/api/workspaces', {}, 401],
        [port, 'GET', '/api/openapi.json', {}, 200],
        [port, 'GET', '/api/workspaces/wnope/events', {}, 404],
        [port, 'GET', '/processes', {}, 200],
        [port, 'GET', '/conformance', {}, 200],
        [port, 'GET', '/jobs/nope', {}, 404],
        [port, 'PATCH', '/processes', {}, 405],
        [port, 'GET', '/', { accept: 'text/html' }, 200],
        [port, 'GET', '/missing.js', {}, 404],
        [s.port, 'GET', '/', { accept: 'text/html' }, 200],
        [s.port, 'GET', '/assets/app-def456.js', {}, 200],
        [s.port, 'GET', '/some/client/route', { accept: 'text/html' }, 200],
        [s.port, 'GET', '/nothing.png', {}, 404],
      ];
      const missing: string[] = [];
      for (const [at, method, p, headers, status] of cases) {
        const r = await get(p, headers, method, at);
        expect(r.status, `${method} ${p}`).toBe(status);
        const want: Record<string, string | RegExp> = {
          'x-content-type-options': 'nosniff', 'x-frame-options': 'DENY', 'referrer-policy': 'no-referrer',
          'content-security-policy': /^default-src 'self'; .*frame-ancestors 'none'$/,
        };
        for (const [h, w] of Object.entries(want)) {
          const got = r.headers[h];
          if (typeof got !== 'string' || (typeof w === 'string' ? got !== w : !w.test(got))) missing.push(`${method} ${p} (${r.status}): ${h} = ${got}`);
        }
      }
      expect(missing).toEqual([]);
    } finally {
      await s.close();
    }
  });
});

// Last: these change the catalog under the running server.
describe('versions', () => {
  it('a node without points of its own answers 204 with the caching headers', async () => {
    // Ingest writes such rows for inner nodes whose points all went to their parent (byteSize 0); these
    // small trees happen to have none, so add one by hand.
    const key = 'r7777777';
    store.db.prepare(`INSERT INTO nodes (dataset_id, key, level, num_points, byte_offset, byte_size, minx, miny, minz, maxx, maxy, maxz, spacing, geometric_error, child_mask)
      VALUES ('scene', ?, 7, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1, 1, 0)`).run(key);
    try {
      const r = await get(nodeUrl('scene', key), { 'accept-encoding': 'br' });
      expect(r.status).toBe(204);
      expect(r.body.length).toBe(0);
      expect(r.headers.etag).toBe(`"${version('scene')}-${key}"`);
      expect(r.headers['cache-control']).toBe('public, max-age=31536000, immutable');
    } finally {
      store.db.prepare("DELETE FROM nodes WHERE dataset_id = 'scene' AND key = ?").run(key);
    }
  });

  it('a re-ingested dataset gets a new version; the old node URLs answer stale_version', async () => {
    const old = version('autzen');
    const oldUrl = nodeUrl('autzen', 'r', old);
    expect((await get(oldUrl, { 'accept-encoding': 'br' })).status).toBe(200);
    await ingest(storeDir, [autzenFile], { id: 'autzen', maxLeafPoints: 8_000, gridSize: 32, workers: 2 });
    const fresh = version('autzen');
    expect(fresh).not.toBe(old);
    const r = await get(oldUrl, { 'accept-encoding': 'br' });
    expectApiError(r, 404, 'stale_version');
    expect(json(r).error.current).toBe(fresh);
    const d = json(await get('/api/datasets/autzen'));
    expect(d.version).toBe(fresh);
    expect(json(await get('/api/datasets')).datasets.find((x: any) => x.id === 'autzen').version).toBe(fresh);
    const n = await get(nodeUrl('autzen', 'r', fresh), { 'accept-encoding': 'br' });
    expect(n.status).toBe(200);
    expect(n.body.equals(store.readNodePayload('autzen', store.node('autzen', 'r')!))).toBe(true);
    const h = json(await get('/api/datasets/autzen/hierarchy?depth=8'));
    expect(h.version).toBe(fresh);
    expect(h.nodes.length).toBe(store.nodes('autzen').length);
  });
});
