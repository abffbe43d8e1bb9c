/**
 * The tile API with payloads in object storage (cluster mode): one dataset version (and a layer) published into
 * a real SeaweedFS bucket, served by a store that has no local copy of it, must answer every payload, thumbnail
 * and layer request with the same status, bytes and caching headers (ETags included) as the embedded store
 * serving the same version from its folder. Hits of the in-memory cache must not reach the bucket again.
 */
import express from 'express';
import fs from 'node:fs';
import http from 'node:http';
import type { AddressInfo } from 'node:net';
import os from 'node:os';
import path from 'node:path';
import zlib from 'node:zlib';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { startSeaweedfs, type SeaweedfsService } from '@vantage/cluster';
import { ingest } from '@vantage/lod';
import type { CachedBlobStore } from '@vantage/storage';
import { Store, encodeLayerNode, type DatasetMeta, type LayerMeta, type LayerNodeRecord, type NodeRecord } from '@vantage/store';
import { createTileRouter, type TileRouter } from '../src/index.ts';
import { sharedData } from '../../../tests/data.ts';
import { rawGet, type RawResponse } from '../../../tests/http.ts';

const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-tiles-storage-'));
let sw: SeaweedfsService;
let local: Store, publisher: Store, remote: Store;
let meta: DatasetMeta, layer: LayerMeta;
const servers: { server: http.Server; router: TileRouter; port: number }[] = [];

type Res = RawResponse;
const get = (port: number, p: string, headers: Record<string, string> = {}): Promise<Res> => rawGet(port, p, headers);

/** A server as apps/server runs it: the node fast path ahead of express. */
async function serve(store: Store): Promise<number> {
  const router = createTileRouter(store);
  const app = express();
  app.use(router);
  const server = http.createServer((req, res) => { if (!router.fastNode(req, res)) app(req, res); });
  await new Promise<void>((r) => server.listen(0, '127.0.0.1', r));
  const port = (server.address() as AddressInfo).port;
  servers.push({ server, router, port });
  return port;
}

/** A layer by hand (as in layers.test.ts): `rank` = index of the point in its node, for nodes down to level 2. */
async function writeLayer(store: Store, ds: DatasetMeta): Promise<{ layer: LayerMeta; recs: LayerNodeRecord[] }> {
  const { version, workDir } = store.beginLayer('ranks');
  const fd = fs.openSync(path.join(workDir, 'layer.bin'), 'w');
  const recs: LayerNodeRecord[] = [];
  let at = 0, points = 0, max = 0;
  for (const n of store.nodes(ds.id, { maxLevel: 2 }).filter((x) => x.numPoints > 0)) {
    const br = zlib.brotliCompressSync(encodeLayerNode(n.numPoints, { rank: new Uint16Array(n.numPoints).map((_, i) => i) }));
    fs.writeSync(fd, br, 0, br.length, at);
    recs.push({ key: n.key, numPoints: n.numPoints, byteOffset: at, byteSize: br.length });
    at += br.length; points += n.numPoints; max = Math.max(max, n.numPoints - 1);
  }
  fs.closeSync(fd);
  const lm: LayerMeta = {
    datasetId: ds.id, name: 'ranks', version, datasetDir: ds.dir, attributes: [{ name: 'rank', type: 'u16', noData: 65535, min: 0, max }],
    pointCount: points, nodeCount: recs.length, bytes: at, selection: { maxLevel: 2 }, runId: 'run-storage', provenance: { by: 'test' }, createdAt: new Date().toISOString(),
  };
  const copy = path.join(tmp, 'layer-copy');
  fs.cpSync(workDir, copy, { recursive: true });
  await store.publishLayer(workDir, lm, recs);
  return { layer: lm, recs };
}

let localPort = 0, remotePort = 0;
beforeAll(async () => {
  sw = await startSeaweedfs({ dir: path.join(tmp, 'seaweedfs') });
  Object.assign(process.env, sw.env);
  const storage = sw.storageUrl('tiles-test', 'cluster');
  meta = (await ingest(path.join(tmp, 'local'), [sharedData('laspy/simple1_4.las')], { id: 'simple', maxLeafPoints: 1_000, gridSize: 16, workers: 1 })).dataset;
  local = Store.open(path.join(tmp, 'local'), { create: false });
  // The same version (same folder name, so the same ETags) published into the bucket by a storage-mode store.
  const built = path.join(tmp, 'built');
  fs.cpSync(local.layout.dataset(meta.dir), built, { recursive: true });
  publisher = await Store.connect(path.join(tmp, 'publisher'), { storage });
  await publisher.publishDataset(built, meta, local.nodes(meta.id));
  // The same layer in both: built once, its folder copied before the local publication moves it.
  const { layer: lm, recs } = await writeLayer(local, meta);
  layer = lm;
  await publisher.publishLayer(path.join(tmp, 'layer-copy'), lm, recs);
  // The serving store: another folder (no local copy of anything), the publisher's catalog, the bucket.
  remote = await Store.connect(path.join(tmp, 'server'), { storage, db: path.join(tmp, 'publisher', 'catalog.sqlite') });
  expect(fs.existsSync(remote.layout.dataset(meta.dir))).toBe(false);
  localPort = await serve(local);
  remotePort = await serve(remote);
}, 120_000);

afterAll(async () => {
  for (const s of servers) {
    await new Promise((r) => s.server.close(r));
    s.router.close();
  }
  await Promise.all([local?.close(), publisher?.close(), remote?.close()]);
  await sw?.stop();
  fs.rmSync(tmp, { recursive: true, force: true });
});

const HEADERS = ['content-type', 'content-encoding', 'content-length', 'etag', 'cache-control', 'vary'] as const;
async function expectSame(p: string, headers: Record<string, string> = {}): Promise<Res> {
  const [a, b] = await Promise.all([get(localPort, p, headers), get(remotePort, p, headers)]);
  expect(b.status, `${p}: ${b.body.toString().slice(0, 200)}`).toBe(a.status);
  for (const h of HEADERS) expect(b.headers[h], `${p} ${h}`).toBe(a.headers[h]);
  expect(b.body.equals(a.body), `${p}: body`).toBe(true);
  return b;
}

const version = () => meta.dir.slice(meta.dir.indexOf('@') + 1);
const cache = () => (remote.storage as CachedBlobStore).stats();

describe('tile API on object storage (SeaweedFS)', () => {
  it('serves every node payload as the local store does, in each coding, then from memory', async () => {
    expect(remote.storage?.kind).toBe('s3');
    const nodes: NodeRecord[] = local.nodes(meta.id, {});
    expect(nodes.length).toBeGreaterThan(5);
    const url = (n: NodeRecord) => `/api/datasets/simple/v/${version()}/nodes/${n.key}`;
    for (const n of nodes) {
      const r = await expectSame(url(n), { 'accept-encoding': 'br, gzip' });
      if (n.byteSize > 0) expect(r.headers['content-encoding'], `${r.status} ${r.body.toString().slice(0, 300)}`).toBe('br');
    }
    const some = nodes.filter((n) => n.byteSize > 0).slice(0, 4);
    for (const n of some) {
      await expectSame(url(n), { 'accept-encoding': 'gzip' });
      await expectSame(url(n));
      const r = await expectSame(url(n), { 'if-none-match': `"${version()}-${n.key}"` });
      expect(r.status).toBe(304);
    }
    const fetched = cache().misses;
    expect(fetched).toBeGreaterThan(0);
    for (const n of nodes) await expectSame(url(n), { 'accept-encoding': 'br' });
    expect(cache().misses).toBe(fetched); // the second pass came from memory, not from the bucket
  });

  it('answers the same errors: a missing node, a stale version', async () => {
    await expectSame(`/api/datasets/simple/v/${version()}/nodes/9-0-0-0-0`);
    const key = local.nodes(meta.id, {})[0].key;
    const r = await expectSame(`/api/datasets/simple/v/zzzz/nodes/${key}`);
    expect(r.status).toBe(404);
    expect(JSON.parse(r.body.toString()).error.code).toBe('stale_version');
  });

  it('serves the thumbnail with the same ETag and bytes', async () => {
    expect(meta.thumbnail).toBeTruthy();
    const r = await expectSame('/api/datasets/simple/thumbnail');
    expect(r.status).toBe(200);
    expect(r.headers['content-type']).toBe('image/webp');
    expect((await expectSame('/api/datasets/simple/thumbnail', { 'if-none-match': r.headers.etag! })).status).toBe(304);
  });

  it('serves layer columns as the local store does', async () => {
    await expectSame('/api/datasets/simple');
    const nodes = local.nodes(meta.id, { maxLevel: 3 });
    let served = 0;
    for (const n of nodes) {
      const r = await expectSame(`/api/datasets/simple/v/${layer.version}/layers/ranks/nodes/${n.key}`, { 'accept-encoding': 'br' });
      if (r.status === 200) served++;
    }
    expect(served).toBeGreaterThan(0);
    const n = nodes.find((x) => x.numPoints > 0)!;
    await expectSame(`/api/datasets/simple/v/${layer.version}/layers/ranks/nodes/${n.key}`, { 'accept-encoding': 'gzip' });
    await expectSame(`/api/datasets/simple/v/${layer.version}/layers/ranks/regions`);
  });
});
