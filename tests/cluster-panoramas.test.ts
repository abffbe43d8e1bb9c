/**
 * Rendered panoramas shared through object storage (cluster mode), on a real SeaweedFS and PostgreSQL: two
 * servers (openServer, as `vantage serve --storage --db` runs it) with their own local folders share the bucket
 * and the catalog. A panorama rendered on A is answered by B from its content URL (every layer, also when asked
 * right after A's redirect), with A's bytes and caching headers, and picked on B (the id buffer uploaded behind
 * A's image), without any render on B (the renderer's calls are counted) and without B downloading the dataset;
 * after a re-ingest of the dataset, B answers a key of the old version with 404 stale_version, also for a key only
 * the shared tier has. The shared tier's own rules: its sweep deletes the oldest-written keys past the budget
 * (whole keys, orphaned layer objects too) and runs at most once per interval, not per write; a reader waits a
 * moment for an upload under way; uploads are write behind (a failing storage fails no caller and is logged once
 * per run of failures).
 */
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { afterAll, beforeAll, describe, expect, it, vi } from 'vitest';
import { startPostgres, startSeaweedfs, type RunningPostgres, type SeaweedfsService } from '@vantage/cluster';
import { ingest } from '@vantage/lod';
import { PanoramaRenderer } from '@vantage/panorama';
import { PanoramaDiskCache, type PanoramaSidecar } from '@vantage/panorama/disk-cache';
import { panoramaSearch } from '@vantage/panorama/params';
import { PanoramaSharedCache } from '@vantage/panorama/shared-cache';
import { openServer, type RunningServer, type VantageServer } from '@vantage/server';
import { LocalBlobStore, openBlobStore, type BlobStore } from '@vantage/storage';
import { Store, StoreKeys } from '@vantage/store';
import { json, rawGet, type RawResponse } from './http.ts';
import { writeSceneLas } from './scene-file.ts';

const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-cluster-panoramas-'));
const sceneFile = path.join(tmp, 'scene.las');
let sw: SeaweedfsService | undefined;
let pg: RunningPostgres | undefined;
let storage = '', db = '';
let bucket: BlobStore;
const servers: { vs: VantageServer; srv: RunningServer; dir: string }[] = [];
const A = () => servers[0], B = () => servers[1];
const get = (s: { srv: RunningServer }, p: string, headers: Record<string, string> = {}): Promise<RawResponse> => rawGet(s.srv.port, p, headers);
const sleep = (ms: number) => new Promise((r) => setTimeout(r, ms));
const renders = vi.spyOn(PanoramaRenderer.prototype, 'render');

/** The dataset ingested into the cluster (a new version each time). */
const ingestSite = () => ingest(path.join(tmp, 'coordinator'), [sceneFile], { id: 'site', maxLeafPoints: 8_000, workers: 1, openStore: (d) => Store.connect(d, { create: true, storage, db }) });

async function until<T>(what: string, f: () => Promise<T | null | undefined | false>, ms = 15_000): Promise<T> {
  const t0 = Date.now();
  for (;;) {
    const v = await f();
    if (v) return v;
    if (Date.now() - t0 > ms) throw new Error(`not within ${ms} ms: ${what}`);
    await sleep(100);
  }
}

const objectsOf = async (key: string): Promise<string[]> => {
  const out: string[] = [];
  for await (const o of bucket.list(`${StoreKeys.panoramas}${key}.`)) out.push(o.key.slice(StoreKeys.panoramas.length));
  return out.sort();
};
const diskFiles = (s: { dir: string }, key: string): string[] => {
  const d = path.join(s.dir, 'cache', 'panoramas');
  return fs.existsSync(d) ? fs.readdirSync(d).filter((n) => n.startsWith(`${key}.`)).sort() : [];
};

let centre: [number, number, number];
/** The key of the first test's render (B holds it on its disk afterwards). */
let first = '';
const view = (heading = 0) => ({ datasets: ['site'], position: centre, width: 512, height: 256, heading });

beforeAll(async () => {
  [sw, pg] = await Promise.all([startSeaweedfs({ dir: path.join(tmp, 'seaweedfs') }), startPostgres({ dir: path.join(tmp, 'pg') })]);
  Object.assign(process.env, sw.env);
  storage = sw.storageUrl('panoramas-test', 'cluster');
  db = await pg.database('vantage');
  bucket = openBlobStore(storage);
  await writeSceneLas(sceneFile, { points: 60_000, seed: 11 });
  const { dataset: m } = await ingestSite();
  centre = [0, 1, 2].map((i) => Math.round(((m.min[i] + m.max[i]) / 2) * 1000) / 1000) as [number, number, number];
  for (const name of ['a', 'b']) {
    const dir = path.join(tmp, name);
    const vs = await openServer({ storeDir: dir, storage, db, webRoot: path.join(tmp, 'no-web') });
    servers.push({ vs, srv: await vs.listen(0, '127.0.0.1'), dir });
  }
  await A().vs.access.datasets.set('site', { public: true });
  for (const s of servers) await until(`${s.dir} lists site`, async () => (await get(s, '/api/datasets/site')).status === 200);
}, 150_000);

afterAll(async () => {
  renders.mockRestore();
  for (const s of servers) await s.srv.close().catch(() => undefined);
  await bucket?.close().catch(() => undefined);
  await Promise.all([sw?.stop(), pg?.stop()]);
  fs.rmSync(tmp, { recursive: true, force: true });
});

const SAME = ['content-type', 'content-encoding', 'content-length', 'etag', 'cache-control', 'vary', 'x-vantage-width', 'x-vantage-height'] as const;

describe('panoramas across replicas (shared tier in object storage)', () => {
  it('a panorama rendered on A is answered by B by its key, every layer, the same bytes and headers, without a render on B', async () => {
    const before = renders.mock.calls.length;
    const locations: string[] = [];
    for (const layer of ['color', 'depth', 'id'] as const) {
      const r = await get(A(), `/api/panoramas?${panoramaSearch({ ...view(), layer })}`);
      expect(r.status, r.body.toString()).toBe(303);
      locations.push(String(r.headers.location));
    }
    expect(renders.mock.calls.length - before).toBe(1); // one render, three layers
    const key = (first = locations[0].split('/').pop()!.split('.')[0]);
    expect(locations).toEqual(['jpg', 'depth.gz', 'id.gz'].map((e) => `/api/panoramas/v/${key}.${e}`));
    // Write behind: the objects appear after the answers; sidecar and layers under the key's names.
    await until('the objects of the render', async () => (await objectsOf(key)).length === 4);
    expect(await objectsOf(key)).toEqual([`${key}.depth.gz`, `${key}.id.gz`, `${key}.jpg`, `${key}.json`]);
    expect(diskFiles(B(), key)).toEqual([]);

    const rendered = renders.mock.calls.length;
    for (const [loc, enc] of locations.flatMap((l) => [[l, 'gzip'], [l, 'identity']] as const)) {
      const [a, b] = [await get(A(), loc, { 'accept-encoding': enc }), await get(B(), loc, { 'accept-encoding': enc })];
      expect(a.status, a.body.toString()).toBe(200);
      expect(b.status, `${loc} on B: ${b.body.toString().slice(0, 300)}`).toBe(200);
      for (const h of SAME) expect(b.headers[h], `${loc} ${h}`).toBe(a.headers[h]);
      expect(b.body.equals(a.body), `${loc} (${enc}): the same bytes`).toBe(true);
      expect((await get(B(), loc, { 'if-none-match': String(a.headers.etag) })).status).toBe(304);
    }
    // B asked the same view: the same key, cached (from the shared tier, through its disk cache now).
    const again = await get(B(), `/api/panoramas?${panoramaSearch(view())}`);
    expect(again.headers.location).toBe(locations[0]);
    expect(JSON.parse(String(again.headers['x-vantage-panorama'])).cached).toBe(true);
    expect(diskFiles(B(), key)).toEqual([`${key}.depth.gz`, `${key}.id.gz`, `${key}.jpg`, `${key}.json`]);
    for (const f of diskFiles(B(), key).filter((n) => !n.endsWith('.json'))) {
      expect(fs.readFileSync(path.join(B().dir, 'cache', 'panoramas', f)).equals(fs.readFileSync(path.join(A().dir, 'cache', 'panoramas', f))), f).toBe(true);
    }
    expect(renders.mock.calls.length).toBe(rendered);
    // Nor did B download the dataset to answer them (only a render, or a pick's point, reads its files); A did.
    const versionsOn = (s: { dir: string }) => (fs.existsSync(path.join(s.dir, 'datasets')) ? fs.readdirSync(path.join(s.dir, 'datasets')).filter((n) => n.startsWith('site@')) : []);
    expect(versionsOn(A())).toHaveLength(1);
    expect(versionsOn(B())).toEqual([]);
  }, 120_000);

  it('pick on B reads the id buffer of A\'s render of the image (uploaded behind it; no render on B), the same point as A', async () => {
    const q = view(90);
    const r = await get(A(), `/api/panoramas?${panoramaSearch(q)}`);
    expect(r.status).toBe(303);
    const key = String(r.headers.location).split('/').pop()!.split('.')[0];
    await until('the id buffer object', async () => (await objectsOf(key)).includes(`${key}.id.gz`));
    expect(await objectsOf(key)).toEqual([`${key}.id.gz`, `${key}.jpg`, `${key}.json`]);
    expect(diskFiles(A(), key)).toEqual([`${key}.jpg`, `${key}.json`]); // the disk cache keeps what was asked for
    const rendered = renders.mock.calls.length;
    let points = 0;
    for (const [u, v] of [[256, 128], [100, 140], [400, 120], [10, 250]]) {
      // A first: its picks read the render it keeps in memory (the pixel is not part of the key).
      const a = await get(A(), `/api/panoramas/pick?${panoramaSearch({ ...q, u, v })}`);
      expect(a.status, a.body.toString()).toBe(200);
      expect(renders.mock.calls.length, `pick at ${u},${v} on A`).toBe(rendered);
      const b = await get(B(), `/api/panoramas/pick?${panoramaSearch({ ...q, u, v })}`);
      expect(b.status, b.body.toString()).toBe(200);
      expect(json(b)).toEqual(json(a));
      if (json(b).point) points++;
    }
    expect(points).toBeGreaterThan(0);
    expect(renders.mock.calls.length).toBe(rendered);
    // B read the id buffer once, into its disk cache, under the image's key.
    expect(diskFiles(B(), key)).toEqual([`${key}.id.gz`, `${key}.json`]);
  }, 60_000);

  // The upload's window is narrow on an idle loopback (this passes without the waits too, mostly): the waits
  // themselves are shown on a slow storage below.
  it('the redirect followed at once on the other replica answers 200 (the upload behind A\'s answer)', async () => {
    // How long the upload behind an answer takes (the figure behind SIDECAR_WAITS_MS).
    const q1 = { ...view(45), width: 1024, height: 512 };
    const r1 = await get(A(), `/api/panoramas?${panoramaSearch(q1)}`);
    const t0 = performance.now();
    const key1 = String(r1.headers.location).split('/').pop()!.split('.')[0];
    while ((await bucket.head(StoreKeys.panorama(key1, 'jpg'))) === null) {
      if (performance.now() - t0 > 10_000) throw new Error(`no object ${StoreKeys.panorama(key1, 'jpg')} 10 s after the answer`);
      await sleep(5);
    }
    console.log(`upload behind a 1024×512 render's answer: visible ${Math.round(performance.now() - t0)} ms after the 303 (${(await bucket.head(StoreKeys.panorama(key1, 'jpg')))!.size} B jpg)`);
    const rendered = renders.mock.calls.length;
    for (const heading of [135, 315]) {
      const q = { ...view(heading), width: 1024, height: 512 };
      const r = await get(A(), `/api/panoramas?${panoramaSearch(q)}`);
      expect(r.status).toBe(303);
      const loc = String(r.headers.location);
      const b = await get(B(), loc);
      expect(b.status, `${loc} on B at once: ${b.body.toString().slice(0, 300)}`).toBe(200);
      expect(b.body.equals((await get(A(), loc)).body)).toBe(true);
    }
    expect(renders.mock.calls.length).toBe(rendered + 2); // A's two renders, none on B
    // The view itself asked of B (not its content URL): the same key, "cached", from the shared tier.
    const q = view(60);
    const ra = await get(A(), `/api/panoramas?${panoramaSearch(q)}`);
    const key = String(ra.headers.location).split('/').pop()!.split('.')[0];
    await until('the objects of the render', async () => (await objectsOf(key)).includes(`${key}.jpg`));
    expect(diskFiles(B(), key)).toEqual([]);
    const rb = await get(B(), `/api/panoramas?${panoramaSearch(q)}`);
    expect([rb.status, rb.headers.location]).toEqual([303, ra.headers.location]);
    expect(JSON.parse(String(rb.headers['x-vantage-panorama']))).toMatchObject({ key, cached: true });
    expect(diskFiles(B(), key)).toEqual([`${key}.jpg`, `${key}.json`]);
    expect(renders.mock.calls.length).toBe(rendered + 3);
  }, 60_000);

  it('a key no replica rendered is 404 not_found on B, saying where it looked', async () => {
    const r = await get(B(), `/api/panoramas/v/${'0'.repeat(32)}.jpg`);
    expect(r.status).toBe(404);
    expect(json(r).error.code).toBe('not_found');
    expect(json(r).error.message).toMatch(/on this server or in the shared cache.*ask GET \/api\/panoramas again/);
  });

  it('after a re-ingest of the dataset B answers 404 stale_version, for a key only the shared tier has too', async () => {
    const q = view(200);
    const r = await get(A(), `/api/panoramas?${panoramaSearch(q)}`);
    expect(r.status).toBe(303);
    const loc = String(r.headers.location);
    const key = loc.split('/').pop()!.split('.')[0];
    await until('the objects of the render', async () => (await objectsOf(key)).includes(`${key}.jpg`));
    expect(diskFiles(B(), key)).toEqual([]); // only the shared tier has it for B
    const old = json(await get(B(), '/api/datasets/site')).version;
    await ingestSite();
    for (const s of servers) await until('the new version on every replica', async () => json(await get(s, '/api/datasets/site')).version !== old);
    const rendered = renders.mock.calls.length;
    for (const s of [B(), A()]) {
      // The key only in the shared tier (for B), and the first test's, on B's disk now.
      for (const l of [loc, `/api/panoramas/v/${first}.jpg`]) {
        const st = await get(s, l);
        expect(st.status, `${l}: ${st.body.toString()}`).toBe(404);
        expect(json(st).error.code).toBe('stale_version');
        expect(json(st).error.message).toMatch(/older version of dataset "site"/);
      }
    }
    expect(diskFiles(B(), key)).toEqual([]);
    expect(renders.mock.calls.length).toBe(rendered);
    // Asking again gives the new version's key, rendered once and then served by the other replica.
    const fresh = await get(B(), `/api/panoramas?${panoramaSearch(q)}`);
    expect(fresh.status).toBe(303);
    expect(fresh.headers.location).not.toBe(loc);
    expect(renders.mock.calls.length).toBe(rendered + 1);
  }, 120_000);
});

/** A sidecar as the service writes one (the same size for every key: the sweep test's budget counts in keys). */
const sidecar = (key: string): PanoramaSidecar => ({ key, datasets: [{ id: 'site', version: 'v1', layers: [] }], params: {}, batches: [], stats: null, width: 4, height: 2 });
const keyN = (n: number) => n.toString(16).padStart(32, '0');

describe('the shared tier (@vantage/panorama/shared-cache)', () => {
  it('the sweep deletes the oldest-written keys past the budget (whole keys, orphaned layers too), at most once per interval', async () => {
    const blobs = openBlobStore(sw!.storageUrl('panoramas-test', 'sweep'));
    try {
      const layer = Buffer.alloc(1000, 7);
      const perKey = Buffer.byteLength(JSON.stringify(sidecar(keyN(1)))) + layer.length;
      const sc = new PanoramaSharedCache(blobs, { maxBytes: Math.floor(2.5 * perKey), sweepEveryMs: 60_000 });
      sc.write(keyN(1), 'jpg', layer, sidecar(keyN(1)));
      sc.write(keyN(2), 'jpg', layer, sidecar(keyN(2)));
      await sc.idle();
      // LastModified is in whole seconds on SeaweedFS: the later keys are written in a later second.
      await sleep(1100);
      sc.write(keyN(3), 'jpg', layer, sidecar(keyN(3)));
      sc.write(keyN(4), 'jpg', layer, sidecar(keyN(4)));
      await sc.idle();
      const names = async () => { const out: string[] = []; for await (const o of blobs.list(StoreKeys.panoramas)) out.push(o.key.slice(StoreKeys.panoramas.length)); return out; };
      // One sweep (after the first upload, when nothing was over), none after the next three: 4 keys, over budget.
      expect(sc.stats().sweeps).toBe(1);
      expect((await names()).filter((n) => n.endsWith('.json'))).toHaveLength(4);
      // A layer object without its sidecar, and an object this tier does not name.
      await blobs.put(StoreKeys.panorama(keyN(9), 'png'), Buffer.alloc(10));
      await blobs.put(`${StoreKeys.panoramas}notes.txt`, Buffer.from('left alone'));
      expect(await sc.sweep()).toEqual({ deleted: 2, bytes: 2 * perKey });
      expect((await names()).sort()).toEqual([`${keyN(3)}.jpg`, `${keyN(3)}.json`, `${keyN(4)}.jpg`, `${keyN(4)}.json`, 'notes.txt']);
      expect(await sc.sidecar(keyN(1))).toBeNull();
      const disk = new PanoramaDiskCache(path.join(tmp, 'sweep-disk'));
      expect(await sc.fetchInto(disk, keyN(1), 'jpg')).toBe(false);
      expect(await sc.fetchInto(disk, keyN(4), 'jpg')).toBe(true);
      expect((await disk.read(keyN(4), 'jpg'))!.equals(layer)).toBe(true);
      expect(sc.stats()).toMatchObject({ sweeps: 2, sweptKeys: 2, writes: 4, hits: 1, misses: 1 });
    } finally {
      await blobs.close();
    }
  }, 60_000);

  it('a reader on another replica waits a moment for an upload under way: the sidecar (content URL) and a layer after its sidecar', async () => {
    const local = new LocalBlobStore(path.join(tmp, 'slow'));
    // A slow object storage: each PUT takes 200 ms (a busy one; the upload on SeaweedFS here took 11-87 ms).
    const slow: BlobStore = Object.assign(Object.create(local) as BlobStore, {
      async put(key: string, body: Uint8Array) {
        await sleep(200);
        return local.put(key, body);
      },
    });
    const writer = new PanoramaSharedCache(slow, { sweepEveryMs: 60_000 });
    const reader = new PanoramaSharedCache(local);
    writer.write(keyN(7), 'jpg', Buffer.from('seven'), sidecar(keyN(7)));
    expect(await reader.sidecar(keyN(7))).toBeNull(); // not there yet
    const t0 = performance.now();
    expect((await reader.sidecar(keyN(7), { wait: true }))?.key).toBe(keyN(7));
    expect(performance.now() - t0).toBeGreaterThan(100);
    // The sidecar is there, its layer 200 ms behind it: the copy waits for it rather than report a miss.
    const disk = new PanoramaDiskCache(path.join(tmp, 'slow-disk'));
    expect(await reader.fetchInto(disk, keyN(7), 'jpg')).toBe(true);
    expect((await disk.read(keyN(7), 'jpg'))!.toString()).toBe('seven');
    await writer.idle();
    // A key nobody uploads: null after the waits (about 1.5 s), not at once and not forever.
    const t1 = performance.now();
    expect(await reader.sidecar(keyN(8), { wait: true })).toBeNull();
    expect(performance.now() - t1).toBeGreaterThan(1000);
  }, 30_000);

  it('uploads are write behind: a failing storage fails no caller and is logged once per run of failures; reads fail as misses', async () => {
    let failing = true;
    let puts = 0;
    const local = new LocalBlobStore(path.join(tmp, 'flaky'));
    const flaky: BlobStore = Object.assign(Object.create(local) as BlobStore, {
      async put(key: string, body: Uint8Array) {
        puts++;
        await sleep(50);
        if (failing) throw new Error(`storage down (put ${key})`);
        return local.put(key, body);
      },
      async get(key: string): Promise<Buffer> {
        if (failing) throw new Error(`storage down (get ${key})`);
        return local.get(key);
      },
    });
    const log: string[] = [];
    const sc = new PanoramaSharedCache(flaky, { log: (m) => log.push(m), sweepEveryMs: 60_000, maxQueuedBytes: 10_000 });
    const t0 = performance.now();
    for (let i = 1; i <= 3; i++) expect(sc.write(keyN(i), 'jpg', Buffer.alloc(100), sidecar(keyN(i)))).toBeUndefined();
    expect(performance.now() - t0).toBeLessThan(40); // returned before the first upload could have ended
    expect(sc.stats().writeErrors).toBe(0);
    await sc.idle();
    expect(sc.stats()).toMatchObject({ writes: 0, writeErrors: 3 });
    expect(log).toHaveLength(1);
    expect(log[0]).toMatch(new RegExp(`writing panoramas/${keyN(1)}\\.jpg to file://.*failed.*storage down`));
    // Reads while down: misses, logged once.
    expect(await sc.sidecar(keyN(1))).toBeNull();
    expect(await sc.sidecar(keyN(2))).toBeNull();
    expect(log).toHaveLength(2);
    expect(log[1]).toMatch(/reading panoramas\/0+1\.json .*served as a miss.*storage down/);
    // Back up: the next upload lands (and a sweep runs after it); down again: logged again.
    failing = false;
    sc.write(keyN(5), 'jpg', Buffer.alloc(100), sidecar(keyN(5)));
    await sc.idle();
    expect(sc.stats().writes).toBe(1);
    expect((await sc.sidecar(keyN(5)))?.key).toBe(keyN(5));
    failing = true;
    sc.write(keyN(6), 'jpg', Buffer.alloc(100), sidecar(keyN(6)));
    await sc.idle();
    expect(log).toHaveLength(3);
    // Bounded queue: past maxQueuedBytes a write is dropped, not queued.
    const n = puts;
    for (let i = 0; i < 5; i++) sc.write(keyN(20 + i), 'jpg', Buffer.alloc(4000), sidecar(keyN(20 + i)));
    expect(sc.stats().dropped).toBe(3);
    await sc.idle();
    expect(puts - n).toBe(2); // each of the two queued failed at its sidecar, the first of its puts
  });
});
