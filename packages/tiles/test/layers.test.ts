/** The layer part of the tile API: dataset metadata lists layers; layer node columns, caching, errors. */
import express from 'express';
import fs from 'node:fs';
import http from 'node:http';
import type { AddressInfo } from 'node:net';
import os from 'node:os';
import path from 'node:path';
import zlib from 'node:zlib';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { ingest } from '@vantage/lod';
import { Store, decodeLayerNode, encodeLayerNode, type DatasetMeta, type LayerMeta, type LayerNodeRecord } from '@vantage/store';
import { createTileRouter } from '../src/index.ts';
import { sharedData } from '../../../tests/data.ts';

const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-tiles-layers-'));
const storeDir = path.join(tmp, 'store');
let store: Store, server: http.Server, port = 0, meta: DatasetMeta;
let router: ReturnType<typeof createTileRouter>;

interface Res { status: number; headers: http.IncomingHttpHeaders; body: Buffer }
function get(p: string, headers: Record<string, string> = {}, method = 'GET'): Promise<Res> {
  return new Promise((resolve, reject) => {
    const req = http.request({ host: '127.0.0.1', port, path: p, method, headers }, (res) => {
      const chunks: Buffer[] = [];
      res.on('data', (c: Buffer) => chunks.push(c));
      res.on('end', () => resolve({ status: res.statusCode!, headers: res.headers, body: Buffer.concat(chunks) }));
      res.on('error', reject);
    });
    req.on('error', reject);
    req.end();
  });
}
const json = (r: Res): any => JSON.parse(r.body.toString('utf8'));

function expectApiError(r: Res, status: number, code: string): any {
  expect(r.status, r.body.toString()).toBe(status);
  expect(r.headers['content-type']).toMatch(/^application\/json/);
  expect(r.headers['cache-control']).toBe('no-store');
  const text = r.body.toString('utf8');
  expect(text).not.toContain(tmp);
  expect(text).not.toMatch(/\n\s+at /);
  const e = JSON.parse(text).error;
  expect(e.code).toBe(code);
  return e;
}

/** A layer by hand: `rank` (u16) = index in node and `half` (f32) = index / 2, for nodes down to `maxLevel`. */
async function writeLayer(name: string, maxLevel: number): Promise<LayerMeta> {
  const { version, workDir } = store.beginLayer(name);
  const fd = fs.openSync(path.join(workDir, 'layer.bin'), 'w');
  const recs: LayerNodeRecord[] = [];
  let at = 0, points = 0, max = 0;
  for (const n of store.nodes(meta.id, { maxLevel }).filter((x) => x.numPoints > 0)) {
    const rank = new Uint16Array(n.numPoints).map((_, i) => i), half = new Float32Array(n.numPoints).map((_, i) => i / 2);
    const br = zlib.brotliCompressSync(encodeLayerNode(n.numPoints, { rank, half }));
    fs.writeSync(fd, br, 0, br.length, at);
    recs.push({ key: n.key, numPoints: n.numPoints, byteOffset: at, byteSize: br.length });
    at += br.length; points += n.numPoints; max = Math.max(max, n.numPoints - 1);
  }
  fs.closeSync(fd);
  const lm: LayerMeta = {
    datasetId: meta.id, name, version, datasetDir: meta.dir,
    attributes: [{ name: 'rank', type: 'u16', noData: 65535, min: 0, max }, { name: 'half', type: 'f32', noData: 'NaN', min: 0, max: max / 2, description: 'rank / 2' }],
    pointCount: points, nodeCount: recs.length, bytes: at, selection: { maxLevel }, runId: 'run-test', provenance: { by: 'test' }, createdAt: new Date().toISOString(),
  };
  await store.publishLayer(workDir, lm, recs);
  return lm;
}

beforeAll(async () => {
  meta = (await ingest(storeDir, [sharedData('laspy/simple1_4.las')], { id: 'simple', maxLeafPoints: 1_000, gridSize: 16, workers: 1 })).dataset;
  store = Store.open(storeDir, { create: false });
  router = createTileRouter(store);
  const app = express();
  app.use(router);
  server = http.createServer(app);
  await new Promise<void>((r) => server.listen(0, '127.0.0.1', r));
  port = (server.address() as AddressInfo).port;
});

afterAll(async () => {
  await new Promise((r) => server?.close(r));
  router?.close();
  store?.close();
  fs.rmSync(tmp, { recursive: true, force: true });
});

describe('layers in the tile API', () => {
  let layer: LayerMeta;
  const version = () => meta.dir.split('@')[1];
  const url = (l: { version: string; name: string }, key: string) => `/api/datasets/simple/v/${l.version}/layers/${l.name}/nodes/${key}`;

  it('GET /api/datasets/:id lists the layers; the ETag changes with them', async () => {
    const r0 = await get('/api/datasets/simple');
    expect(json(r0).layers).toEqual([]);
    expect(r0.headers.etag).toBe(`"${version()}-meta"`);
    layer = await writeLayer('ranks', 1);
    const r1 = await get('/api/datasets/simple', { 'if-none-match': r0.headers.etag! });
    expect(r1.status).toBe(200);
    expect(r1.headers.etag).not.toBe(r0.headers.etag);
    expect(r1.headers.etag).toMatch(new RegExp(`^"${version()}-meta-l[0-9a-f]{12}"$`));
    expect(json(r1).layers).toEqual([{
      name: 'ranks', version: layer.version,
      attributes: [
        { name: 'rank', type: 'u16', min: 0, max: layer.attributes[0].max, noData: 65535 },
        { name: 'half', type: 'f32', min: 0, max: layer.attributes[1].max, noData: 'NaN', description: 'rank / 2' },
      ],
      pointCount: layer.pointCount, nodeCount: layer.nodeCount, bytes: layer.bytes, selection: { maxLevel: 1 }, createdAt: layer.createdAt,
      runId: 'run-test', provenance: { by: 'test' },
      url: `/api/datasets/simple/v/${layer.version}/layers/ranks/nodes/{key}`,
    }]);
    expect((await get('/api/datasets/simple', { 'if-none-match': r1.headers.etag! })).status).toBe(304);
  });

  it('serves a node\'s columns as vpl1: br as stored, gzip, identity; ETag and immutable caching', async () => {
    const node = store.nodes('simple', { maxLevel: 1 }).find((n) => n.numPoints > 0)!;
    const br = await get(url(layer, node.key), { 'accept-encoding': 'gzip, deflate, br' });
    expect(br.status).toBe(200);
    expect(br.headers['content-type']).toBe('application/vnd.vantage.vpl1');
    expect(br.headers['content-encoding']).toBe('br');
    expect(br.headers['cache-control']).toBe('public, max-age=31536000, immutable');
    expect(br.headers.vary).toBe('Accept-Encoding');
    expect(br.headers.etag).toBe(`"${layer.version}-ranks-${node.key}"`);
    const raw = zlib.brotliDecompressSync(br.body);
    const d = decodeLayerNode(raw);
    expect(d.count).toBe(node.numPoints);
    expect(Array.from(d.attributes.rank as Uint16Array)).toEqual(Array.from({ length: node.numPoints }, (_, i) => i));
    // The viewer's workers read the same bytes in place (the same decoder, @vantage/codec).
    const w = decodeLayerNode(new Uint8Array(raw.buffer.slice(raw.byteOffset, raw.byteOffset + raw.byteLength)), { view: true });
    expect(w.attributes.half).toBeInstanceOf(Float32Array);
    expect(Array.from(w.attributes.half)).toEqual(Array.from(d.attributes.half as Float32Array));
    const gz = await get(url(layer, node.key), { 'accept-encoding': 'gzip' });
    expect(gz.headers['content-encoding']).toBe('gzip');
    expect(zlib.gunzipSync(gz.body).equals(raw)).toBe(true);
    for (let i = 0; i < 2; i++) { // second time from the transcode cache
      const id = await get(url(layer, node.key));
      expect(id.headers['content-encoding']).toBeUndefined();
      expect(id.body.equals(raw)).toBe(true);
    }
    const nm = await get(url(layer, node.key), { 'if-none-match': `W/${br.headers.etag}` });
    expect(nm.status).toBe(304);
    expect(nm.body.length).toBe(0);
    const head = await get(url(layer, node.key), { 'accept-encoding': 'br' }, 'HEAD');
    expect(head.status).toBe(200);
    expect(head.body.length).toBe(0);
  });

  it('answers 204 for nodes the layer holds nothing for', async () => {
    const deep = store.nodes('simple').find((n) => n.level > 1 && n.numPoints > 0)!;
    const r = await get(url(layer, deep.key));
    expect(r.status).toBe(204);
    expect(r.body.length).toBe(0);
    expect(r.headers.etag).toBe(`"${layer.version}-ranks-${deep.key}"`);
  });

  it('validates parameters and answers JSON errors', async () => {
    const key = 'r';
    expectApiError(await get(`/api/datasets/simple/v/${layer.version}/layers/nope/nodes/r`), 404, 'layer_not_found');
    expectApiError(await get(`/api/datasets/other/v/${layer.version}/layers/ranks/nodes/r`), 404, 'dataset_not_found');
    expectApiError(await get(`/api/datasets/simple/v/${layer.version}/layers/ranks/nodes/r7777777`), 404, 'node_not_found');
    const stale = expectApiError(await get(`/api/datasets/simple/v/${version()}/layers/ranks/nodes/${key}`), 404, 'stale_version');
    expect(stale.current).toBe(layer.version);
    for (const bad of ['Ranks', '..', '%2e%2e', '%2Fetc', 'a%00b', '-x']) {
      expectApiError(await get(`/api/datasets/simple/v/${layer.version}/layers/${bad}/nodes/r`), 400, 'bad_request');
    }
    expectApiError(await get(`/api/datasets/simple/v/${layer.version}/layers/ranks/nodes/x9`), 400, 'bad_request');
    expectApiError(await get(`/api/datasets/simple/v/${layer.version}/layers/ranks/nodes/%E0%A4%A`), 400, 'bad_request');
  });

  it('a replaced layer: old URLs are stale, the new version serves the new columns', async () => {
    const old = layer;
    layer = await writeLayer('ranks', 0);
    expect(layer.version).not.toBe(old.version);
    const e = expectApiError(await get(url(old, 'r')), 404, 'stale_version');
    expect(e.current).toBe(layer.version);
    expect((await get(url(layer, 'r'))).status).toBe(200);
    const child = store.nodes('simple', { maxLevel: 1 }).find((n) => n.level === 1 && n.numPoints > 0)!;
    expect((await get(url(layer, child.key))).status).toBe(204);
    await store.deleteLayer('simple', 'ranks');
    expectApiError(await get(url(layer, 'r')), 404, 'layer_not_found');
    expect(json(await get('/api/datasets/simple')).layers).toEqual([]);
  });
});
