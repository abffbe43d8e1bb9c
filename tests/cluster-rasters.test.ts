/**
 * Context rasters in cluster mode (payloads in SeaweedFS through S3, the catalog and access in PostgreSQL, both
 * started here on free loopback ports): a generated scene ingested into the cluster and, the same file, into an
 * embedded store. A raster job through host A's server publishes its GeoTIFFs and index into the shared storage
 * (nothing in A's folder); host B's server, with its own local folder, lists them and serves the downloads, map
 * tiles and terrain tiles with the embedded server's bytes and headers. A rebuild through host B's store
 * replaces them (A sees the new index within ~1 s; the replaced objects are gone), a rebuild of one product
 * keeps the others, a classes layer published on one host makes them stale on the other (and a rebuild takes
 * its ground from it), an upload failing midway publishes nothing, and deleting the dataset removes every
 * raster object.
 */
import { spawnSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { startPostgres, startSeaweedfs, type RunningPostgres, type SeaweedfsService } from '@vantage/cluster';
import { ingest } from '@vantage/lod';
import { buildRasters, INDEX_TTL_MS, readRasterIndexAsync } from '@vantage/rasters';
import { createServer, openServer, type RunningServer, type VantageServer } from '@vantage/server';
import { openBlobStore, type BlobStore } from '@vantage/storage';
import { Store, StoreKeys } from '@vantage/store';
import { REPO_ROOT } from './data.ts';
import { writeLayer } from './export-fixture.ts';
import { writeSceneLas } from './scene-file.ts';

const CLI = path.join(REPO_ROOT, 'apps/cli/bin/vantage.js');

const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-cluster-rasters-'));
const SCENE = { points: 60_000, seed: 21 };
/** The raster job every server offers (plans in <store>/pipelines; the stores are bound to the server's). */
const PLAN = (products: string[] | 'auto') => ({
  name: 'site rasters', description: 'context rasters of the dataset "site"',
  nodes: [
    { id: 'read', type: 'readers.dataset', options: { store: '/nowhere', dataset: 'site' } },
    { id: 'write', type: 'writers.rasters', options: { store: '/nowhere', products } },
  ],
  connections: [{ from: 'read', to: 'write' }],
});

interface Host { vs: VantageServer; srv: RunningServer; dir: string; auth: Record<string, string> }
let sw: SeaweedfsService | undefined;
let pg: RunningPostgres | undefined;
let blobs: BlobStore;
let emb: Host, a: Host, b: Host;
const hosts: Host[] = [];

async function host(vs: VantageServer, dir: string, user: string): Promise<Host> {
  await vs.access.ready;
  const u = (await vs.access.users.byName(user)) ?? await vs.access.users.create({ username: user, password: `${user} rasters password 42`, role: 'admin' });
  const auth = { authorization: `Bearer ${(await vs.access.users.createToken(u.id, 'cluster rasters')).token}` };
  fs.mkdirSync(path.join(dir, 'pipelines'), { recursive: true });
  fs.writeFileSync(path.join(dir, 'pipelines', 'site-rasters.json'), JSON.stringify(PLAN('auto')));
  fs.writeFileSync(path.join(dir, 'pipelines', 'site-dtm.json'), JSON.stringify(PLAN(['dtm'])));
  const h = { vs, srv: await vs.listen(0, '127.0.0.1'), dir, auth };
  hosts.push(h);
  return h;
}

const get = (h: Host, p: string, headers: Record<string, string> = {}) => fetch(`${h.srv.url}${p}`, { headers: { ...h.auth, ...headers } });
const bytes = async (r: Response): Promise<Buffer> => Buffer.from(await r.arrayBuffer());

/** An OGC job of one of the plans above through a host's server, to its end. */
async function runJob(h: Host, process: string): Promise<void> {
  const r = await fetch(`${h.srv.url}/processes/${process}/execution`, {
    method: 'POST', headers: { ...h.auth, 'content-type': 'application/json', prefer: 'respond-async' }, body: JSON.stringify({ inputs: {} }),
  });
  expect(r.status, await r.clone().text()).toBe(201);
  const { jobID } = await r.json() as { jobID: string };
  let job: { status: string; message?: string } = { status: 'accepted' };
  const until = Date.now() + 60_000;
  while (!['successful', 'failed', 'dismissed'].includes(job.status) && Date.now() < until) {
    await new Promise((res) => setTimeout(res, 200));
    job = await (await get(h, `/jobs/${jobID}`)).json() as typeof job;
  }
  expect(job.status, job.message).toBe('successful');
}

interface Listing { name: string; version: string; geotiff: string; tiles: string; terrain?: string; wgs84: [number, number, number, number] }
const listing = async (h: Host): Promise<{ rasters: Listing[]; source?: { ground: string } }> => {
  const r = await get(h, '/api/datasets/site/rasters');
  expect(r.status).toBe(200);
  return r.json();
};
/** A listing with each product's version spelled V (each side's versions differ; nothing else may). */
const normalised = (l: { rasters: Listing[] }): string => {
  let t = JSON.stringify(l);
  for (const r of l.rasters) t = t.split(r.version).join('V');
  return t;
};

/** Tile paths of a listing near the data's centre: an XYZ tile of each product at z 18, the DTM's terrain tile at level 16. */
function tilePaths(l: { rasters: Listing[] }): string[] {
  const out: string[] = [];
  for (const r of l.rasters) {
    const lon = (r.wgs84[0] + r.wgs84[2]) / 2, lat = (r.wgs84[1] + r.wgs84[3]) / 2;
    const z = 18, n = 2 ** z, s = Math.sin((lat * Math.PI) / 180);
    const x = Math.floor(((lon + 180) / 360) * n), y = Math.floor((0.5 - Math.log((1 + s) / (1 - s)) / (4 * Math.PI)) * n);
    out.push(r.tiles.replace('{z}', String(z)).replace('{x}', String(x)).replace('{y}', String(y)));
    out.push(r.tiles.replace('{z}', String(z)).replace('{x}', String(x + 1)).replace('{y}', String(y)));
    if (r.terrain) {
      const L = 16, w = 180 / 2 ** L;
      out.push(r.terrain.replace('{z}', String(L)).replace('{x}', String(Math.floor((lon + 180) / w))).replace('{y}', String(Math.floor((90 - lat) / w))));
    }
  }
  return out;
}

/** The headers of an answer that must match the embedded server's (ETags carry the version: spelled V). */
const headersOf = (r: Response, version: string): Record<string, string | null> => Object.fromEntries(
  ['content-type', 'content-length', 'content-disposition', 'cache-control', 'etag'].map((k) => [k, r.headers.get(k)?.split(version).join('V') ?? null]));

/** Host `h` answers the embedded server's listing, GeoTIFFs (bytes, headers) and tiles for the products now current on both. */
async function sameAsEmbedded(h: Host): Promise<void> {
  const [lc, le] = [await listing(h), await listing(emb)];
  expect(lc.rasters.map((r) => r.name)).toEqual(le.rasters.map((r) => r.name));
  expect(normalised(lc)).toBe(normalised(le));
  for (const [rc, re] of lc.rasters.map((r, i) => [r, le.rasters[i]!] as const)) {
    const [tc, te] = [await get(h, rc.geotiff), await get(emb, re.geotiff)];
    expect(tc.status).toBe(200);
    expect(te.status).toBe(200);
    expect(headersOf(tc, rc.version)).toEqual(headersOf(te, re.version));
    const [xc, xe] = [await bytes(tc), await bytes(te)];
    expect(xc.length).toBeGreaterThan(1000);
    expect(xc.equals(xe), `${rc.name}.tif differs`).toBe(true);
  }
  const [pc, pe] = [tilePaths(lc), tilePaths(le)];
  let opaque = 0;
  for (let i = 0; i < pc.length; i++) {
    const [tc, te] = [await get(h, pc[i]!), await get(emb, pe[i]!)];
    expect(tc.status, pc[i]).toBe(te.status);
    const version = /\/v\/([^/]+)\//.exec(pc[i]!)![1]!, ve = /\/v\/([^/]+)\//.exec(pe[i]!)![1]!;
    expect(headersOf(tc, version)).toEqual(headersOf(te, ve));
    const [xc, xe] = [await bytes(tc), await bytes(te)];
    expect(xc.equals(xe), `${pc[i]} differs`).toBe(true);
    if (tc.status === 200 && xc.length > 1000) opaque++;
    // The immutable tile's ETag answers 304 there too.
    if (tc.status === 200) expect((await get(h, pc[i]!, { 'if-none-match': tc.headers.get('etag')! })).status).toBe(304);
  }
  expect(opaque).toBeGreaterThan(2);
}

/** The raster objects of the cluster's dataset version. */
async function rasterKeys(dir: string): Promise<string[]> {
  const keys: string[] = [];
  for await (const o of blobs.list(StoreKeys.rasters(dir))) keys.push(o.key);
  return keys.sort();
}

let clusterDir: string;

beforeAll(async () => {
  const las = path.join(tmp, 'site.las');
  await writeSceneLas(las, SCENE);
  [sw, pg] = await Promise.all([startSeaweedfs({ dir: path.join(tmp, 'sw') }), startPostgres({ dir: path.join(tmp, 'pg') })]);
  // Credentials for the S3 client; unpublished versions' objects go at the commit (no grace: the deletion is checked below).
  Object.assign(process.env, sw.env, { VANTAGE_GC_GRACE_S: '0' });
  const storage = sw.storageUrl('rasters');
  const db = pg.url;
  blobs = openBlobStore(storage);
  // The same file, the same ingest settings: the same nodes on both sides.
  await ingest(path.join(tmp, 'embedded'), [las], { id: 'site', workers: 1 });
  await ingest(path.join(tmp, 'coordinator'), [las], { id: 'site', workers: 1, openStore: (dir) => Store.connect(dir, { create: true, storage, db }) });
  emb = await host(createServer({ storeDir: path.join(tmp, 'embedded'), webRoot: path.join(tmp, 'no-web'), pipelineThreads: 1 }), path.join(tmp, 'embedded'), 'emb');
  a = await host(await openServer({ storeDir: path.join(tmp, 'host-a'), storage, db, webRoot: path.join(tmp, 'no-web'), pipelineThreads: 1 }), path.join(tmp, 'host-a'), 'ann');
  b = await host(await openServer({ storeDir: path.join(tmp, 'host-b'), storage, db, webRoot: path.join(tmp, 'no-web'), pipelineThreads: 1 }), path.join(tmp, 'host-b'), 'ann');
  clusterDir = a.vs.store.getDataset('site')!.dir;
}, 140_000);

afterAll(async () => {
  for (const h of hosts.reverse()) await h.srv.close({ graceMs: 100 }).catch(() => undefined);
  await blobs?.close();
  await Promise.all([sw?.stop(), pg?.stop()]);
  fs.rmSync(tmp, { recursive: true, force: true });
}, 60_000);

describe('context rasters in cluster mode', () => {
  it('a raster job through host A publishes into the shared storage; host B serves the embedded server\'s bytes and headers', async () => {
    // Before any build: an empty list on every host, as on the embedded server.
    expect(await listing(b)).toEqual({ rasters: [] });
    await runJob(emb, 'site-rasters');
    await runJob(a, 'site-rasters');
    // The products and the index are objects under the version's prefix, none in host A's folder.
    const keys = await rasterKeys(clusterDir);
    const versions = (await listing(a)).rasters.map((r) => `${r.name}@${r.version}`);
    expect(keys).toEqual([StoreKeys.rastersIndex(clusterDir), ...versions.sort().map((f) => StoreKeys.rasterFile(clusterDir, f, `${f.split('@')[0]}.tif`))].sort());
    expect(fs.existsSync(path.join(a.dir, 'datasets', clusterDir, 'rasters'))).toBe(false);
    expect((await listing(a)).rasters.map((r) => r.name)).toEqual(['dsm', 'dtm', 'ortho']);
    // Host B never built nor materialised the dataset: what it serves comes from the shared storage, once its
    // copy of the index (read above, empty) is older than INDEX_TTL_MS.
    expect(fs.existsSync(path.join(b.dir, 'datasets', clusterDir))).toBe(false);
    const t0 = Date.now();
    while ((await listing(b)).rasters.length < 3 && Date.now() - t0 < 5000) await new Promise((res) => setTimeout(res, 50));
    expect(Date.now() - t0).toBeLessThan(INDEX_TTL_MS + 1000);
    await sameAsEmbedded(b);
    await sameAsEmbedded(a);
  }, 120_000);

  it('a rebuild through host B\'s store replaces them: host A serves the new ones within ~1 s, the replaced objects are gone', async () => {
    const before = (await listing(a)).rasters;
    const oldKeys = await rasterKeys(clusterDir);
    await buildRasters({ store: emb.vs.store, dataset: 'site' });
    const t0 = Date.now();
    await buildRasters({ store: b.vs.store, dataset: 'site' });
    // B materialised the version to read its points: its files, never the rasters (served from the storage).
    expect(fs.existsSync(path.join(b.dir, 'datasets', clusterDir, 'nodes.bin'))).toBe(true);
    expect(fs.existsSync(path.join(b.dir, 'datasets', clusterDir, 'rasters'))).toBe(false);
    let seen = -1;
    while (Date.now() - t0 < 5000) {
      const now = (await listing(a)).rasters;
      if (now.length && now.every((r, i) => r.version !== before[i]!.version)) { seen = Date.now() - t0; break; }
      await new Promise((res) => setTimeout(res, 50));
    }
    expect(seen, 'host A still lists the old rasters after 5 s').toBeGreaterThanOrEqual(0);
    expect(seen).toBeLessThan(INDEX_TTL_MS + 1000);
    const keys = await rasterKeys(clusterDir);
    expect(keys).toHaveLength(4);
    for (const k of oldKeys) if (k !== StoreKeys.rastersIndex(clusterDir)) expect(keys).not.toContain(k);
    await sameAsEmbedded(a);
    // A tile of a replaced version: stale_version with the current one (on the host that did not build).
    const old = before.find((r) => r.name === 'ortho')!;
    const r = await get(a, old.tiles.replace('{z}/{x}/{y}', '18/0/0'));
    expect(r.status).toBe(404);
    expect((await r.json()).error).toMatchObject({ code: 'stale_version', current: (await listing(a)).rasters.find((x) => x.name === 'ortho')!.version });
  }, 120_000);

  it('a job rebuilding the DTM only keeps the other products; host B sees it; a dead build\'s old objects go', async () => {
    const before = Object.fromEntries((await listing(b)).rasters.map((r) => [r.name, r.version]));
    // Objects no index names: a build that died 7 h ago before its index PUT, and one of a build (on another
    // host, say) that started a minute ago and may still be uploading.
    const dead = StoreKeys.rasterFile(clusterDir, `dtm@999999-${(Date.now() - 7 * 3600_000).toString(36)}-dead00`, 'dtm.tif');
    const live = StoreKeys.rasterFile(clusterDir, `dsm@999999-${(Date.now() - 60_000).toString(36)}-live00`, 'dsm.tif');
    await blobs.put(dead, Buffer.from('left by a dead build'));
    await blobs.put(live, Buffer.from('being uploaded'));
    await runJob(emb, 'site-dtm');
    await runJob(a, 'site-dtm');
    await new Promise((res) => setTimeout(res, INDEX_TTL_MS + 100));
    const after = Object.fromEntries((await listing(b)).rasters.map((r) => [r.name, r.version]));
    expect(after.dtm).not.toBe(before.dtm);
    expect([after.dsm, after.ortho]).toEqual([before.dsm, before.ortho]);
    const keys = await rasterKeys(clusterDir);
    expect(keys.filter((k) => k.includes(`/dtm@${before.dtm}/`))).toEqual([]);
    expect(keys).not.toContain(dead);
    expect(keys).toContain(live);
    await blobs.delete(live);
    expect(await rasterKeys(clusterDir)).toHaveLength(4);
    await sameAsEmbedded(b);
  }, 120_000);

  it('a classifier\'s "classes" layer published on host A makes them stale on host B; a rebuild there takes its ground from it', async () => {
    // The layer the classifier would write: here every point ground, on both sides.
    const classes = [{ name: 'classification', type: 'u16' as const, value: () => 2 }];
    await writeLayer(emb.vs.store, 'site', 'classes', classes, 99);
    await writeLayer(a.vs.store, 'site', 'classes', classes, 99);
    const t0 = Date.now();
    let l = await listing(b);
    while (!l.rasters.every((r) => (r as Listing & { stale: boolean }).stale) && Date.now() - t0 < 5000) {
      await new Promise((res) => setTimeout(res, 100));
      l = await listing(b);
    }
    expect(l.rasters.map((r) => (r as Listing & { stale: boolean }).stale)).toEqual([true, true, true]);
    expect(normalised(l)).toBe(normalised(await listing(emb)));
    await buildRasters({ store: emb.vs.store, dataset: 'site' });
    await buildRasters({ store: b.vs.store, dataset: 'site' });
    await new Promise((res) => setTimeout(res, INDEX_TTL_MS + 100));
    const after = await listing(a);
    expect(after.source).toEqual({ ground: 'layer:classes' });
    expect(after.rasters.map((r) => (r as Listing & { stale: boolean }).stale)).toEqual([false, false, false]);
    await sameAsEmbedded(a);
    expect(await rasterKeys(clusterDir)).toHaveLength(4);
  }, 120_000);

  it('an index object that is not one reads as no rasters (as the embedded store\'s); a missing product object is a clear 404', async () => {
    const meta = a.vs.store.getDataset('site')!;
    const other = { ...meta, dir: `${meta.id}@not-this-one` };
    await blobs.put(StoreKeys.rastersIndex(other.dir), Buffer.from('{ not json'));
    expect((await readRasterIndexAsync(a.vs.store, other)).products).toEqual([]);
    await blobs.deletePrefix(StoreKeys.rasters(other.dir));
    // A product's object gone behind the index's back (the index read within its TTL still names it).
    const l = await listing(b);
    const dsm = l.rasters.find((r) => r.name === 'dsm')!;
    const key = StoreKeys.rasterFile(clusterDir, `dsm@${dsm.version}`, 'dsm.tif');
    const body = await blobs.get(key);
    await blobs.delete(key);
    const r = await get(b, dsm.geotiff);
    expect(r.status).toBe(404);
    expect((await r.json()).error).toMatchObject({ code: 'raster_not_found', message: expect.stringMatching(/the dsm raster of dataset "site" was just replaced; ask again/) });
    await blobs.put(key, body);
  }, 60_000);

  it('an upload that fails midway publishes nothing: the current rasters stay, the build\'s objects are removed, the error names the key', async () => {
    // Host C: the cluster's storage, but every upload of a DSM fails (what a full bucket or a lost connection gives).
    const inner = openBlobStore(sw!.storageUrl('rasters'));
    const failing: BlobStore = Object.assign(Object.create(inner) as BlobStore, {
      putFile: async (key: string, file: string) => {
        if (key.endsWith('/dsm.tif')) throw new Error(`upload of ${key} failed: connection reset`);
        return inner.putFile(key, file);
      },
    });
    const c = await Store.connect(path.join(tmp, 'host-c'), { create: true, storage: failing, db: pg!.url });
    try {
      const before = await rasterKeys(clusterDir);
      const index = (await blobs.get(StoreKeys.rastersIndex(clusterDir))).toString();
      await expect(buildRasters({ store: c, dataset: 'site' })).rejects.toThrow(/upload of datasets\/site@[^/]+\/rasters\/dsm@[^/]+\/dsm\.tif failed/);
      // Nothing lands later either (the other products' uploads were in flight when the DSM's failed).
      await new Promise((res) => setTimeout(res, 500));
      expect(await rasterKeys(clusterDir)).toEqual(before);
      expect((await blobs.get(StoreKeys.rastersIndex(clusterDir))).toString()).toBe(index);
      expect(fs.readdirSync(path.join(tmp, 'host-c', 'tmp')).filter((n) => n.endsWith('-rasters'))).toEqual([]);
    } finally {
      await c.close();
      await inner.close();
    }
  }, 60_000);

  it('`vantage run pipelines/context.json --db --storage --store` on a third host rebuilds the DTM of the cluster\'s dataset; every host serves it and lists the job', async () => {
    const before = Object.fromEntries((await listing(b)).rasters.map((r) => [r.name, r.version]));
    const hostC = path.join(tmp, 'host-c');
    const r = spawnSync(process.execPath, [CLI, 'run', 'pipelines/context.json', '--store', hostC, '--db', pg!.url, '--storage', sw!.storageUrl('rasters'),
      '--set', 'read.dataset=site', '--set', 'write.products=["dtm"]', '--json'], { cwd: REPO_ROOT, encoding: 'utf8', timeout: 90_000, env: { ...process.env, ...sw!.env } });
    expect(r.status, r.stderr).toBe(0);
    const out = JSON.parse(r.stdout) as { job: string; results: { write: { products: string } } };
    await new Promise((res) => setTimeout(res, INDEX_TTL_MS + 100));
    const after = Object.fromEntries((await listing(b)).rasters.map((x) => [x.name, x.version]));
    expect(after.dtm).not.toBe(before.dtm);
    expect([after.dsm, after.ortho]).toEqual([before.dsm, before.ortho]);
    const tif = await get(b, '/api/datasets/site/rasters/dtm.tif');
    expect(tif.status).toBe(200);
    expect((await bytes(tif)).length).toBeGreaterThan(1000);
    // The run is a job of the shared database: host B's server lists it as done.
    const job = await (await get(b, `/jobs/${out.job}`)).json() as { status: string };
    expect(job.status).toBe('successful');
    // Without --storage, the cluster's catalog cannot be opened: one clear line.
    const bad = spawnSync(process.execPath, [CLI, 'run', 'pipelines/context.json', '--store', hostC, '--db', pg!.url, '--set', 'read.dataset=site'], { cwd: REPO_ROOT, encoding: 'utf8', timeout: 30_000, env: Object.fromEntries(Object.entries(process.env).filter(([k]) => k !== 'VANTAGE_STORAGE')) });
    expect(bad.status).not.toBe(0);
    expect(bad.stderr.trim()).toMatch(/^vantage: --db: .*give --storage/);
  }, 120_000);

  it('deleting the dataset removes its raster objects; its rasters are then a 404 on every host', async () => {
    expect((await rasterKeys(clusterDir)).length).toBe(4);
    await a.vs.store.deleteDataset('site');
    expect(await rasterKeys(clusterDir)).toEqual([]);
    await b.vs.store.refresh();
    expect((await get(b, '/api/datasets/site/rasters')).status).toBe(404);
    expect((await get(b, '/api/datasets/site/rasters/dtm.tif')).status).toBe(404);
  }, 60_000);
});
