/**
 * The panorama API on the real server over a small generated store: the redirect to the content URL and the
 * image behind it (size, format, ETag, 304, caching by rights), content keys, the g-buffers, pick through the
 * id buffer at the pixel where a known stored point projects, every bad parameter answered 400 naming it
 * before any render, rights (a private dataset is a 404 to an anonymous caller, at both URLs), viewpoints,
 * and the disk cache's bound.
 */
import fs from 'node:fs';
import http from 'node:http';
import os from 'node:os';
import path from 'node:path';
import zlib from 'node:zlib';
import sharp from 'sharp';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { createPointWriter } from '@vantage/las';
import { ingest } from '@vantage/lod';
import { PanoramaDiskCache, type PanoramaSidecar } from '@vantage/panorama/disk-cache';
import { encodeGBuffer } from '@vantage/panorama/encode';
import { PANORAMA_LIMITS, PanoramaQuery, canonicalJson, panoramaSearch } from '@vantage/panorama/params';
import { projectPoint, type PanoramaView } from '@vantage/panorama/projection';
import { describeScene, generateScene } from '@vantage/scene';
import { createServer, type RunningServer, type VantageServer } from '@vantage/server';
import { createTileRouter } from '@vantage/tiles';
import express from 'express';
import { Store, type DatasetMeta } from '@vantage/store';
import { REPO_ROOT } from './data.ts';
import { json, rawGet, type RawResponse } from './http.ts';
import { writeLayer } from './export-fixture.ts';

const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-panorama-api-'));
const storeDir = path.join(tmp, 'store');
const cacheDir = path.join(storeDir, 'cache', 'panoramas');
const sceneFile = path.join(tmp, 'scene.las');
let vs: VantageServer, srv: RunningServer, store: Store;
let ownerToken = '';

type Res = RawResponse;
const get = (p: string, headers: Record<string, string> = {}, port = srv.port): Promise<Res> => rawGet(port, p, headers);
const meta = (id: string): DatasetMeta => store.getDataset(id)!;
const centre = (id: string): [number, number, number] => {
  const m = meta(id);
  return [0, 1, 2].map((i) => Math.round(((m.min[i] + m.max[i]) / 2) * 1000) / 1000) as [number, number, number];
};

/** The view's redirect, then its content; fails unless both answer as the API says. */
async function panorama(q: Record<string, unknown> & { datasets: string[]; position: readonly number[] }, headers: Record<string, string> = {}): Promise<{ location: string; res: Res; stats: any }> {
  const r = await get(`/api/panoramas?${panoramaSearch(q as never)}`, headers);
  expect(r.status, r.body.toString()).toBe(303);
  const location = String(r.headers.location);
  expect(location).toMatch(/^\/api\/panoramas\/v\/[0-9a-f]{32}\.(jpg|webp|png|depth\.gz|id\.gz)$/);
  const stats = JSON.parse(String(r.headers['x-vantage-panorama']));
  return { location, res: await get(location, headers), stats };
}
const keyOf = (location: string) => location.split('/').pop()!.split('.')[0];

function cacheFiles(): string[] {
  return fs.existsSync(cacheDir) ? fs.readdirSync(cacheDir).sort() : [];
}

beforeAll(async () => {
  const opts = { points: 60_000, seed: 11 };
  const sc = describeScene(opts);
  const w = await createPointWriter(sceneFile, { pointFormat: sc.pointFormat, version: '1.4', scale: sc.scale, offset: sc.offset, crs: { ...sc.crs, source: 'wkt' } });
  for (const c of generateScene(opts)) await w.writeChunk(c);
  await w.close();
  await ingest(storeDir, [sceneFile], { id: 'site', maxLeafPoints: 8_000, workers: 1 });
  await ingest(storeDir, [sceneFile], { id: 'secret', maxLeafPoints: 8_000, workers: 1 });
  await ingest(storeDir, [sceneFile], { id: 'again', maxLeafPoints: 8_000, workers: 1 });
  store = Store.open(storeDir, { create: false });
  await writeLayer(store, 'site', 'marks', [{ name: 'rank', type: 'u16', value: (i) => i }], 1);
  vs = createServer({ storeDir, webRoot: path.join(tmp, 'no-web') });
  const u = await vs.access.users.create({ username: 'owner', password: 'owner password 42', role: 'user' });
  ownerToken = (await vs.access.users.createToken(u.id, 'panoramas')).token;
  await vs.access.datasets.set('site', { public: true });
  await vs.access.datasets.set('again', { public: true });
  await vs.access.datasets.set('secret', { owner: u.id, public: false });
  srv = await vs.listen(0, '127.0.0.1');
}, 180_000);

afterAll(async () => {
  await srv?.close();
  store?.close();
  fs.rmSync(tmp, { recursive: true, force: true });
});

describe('panorama images', () => {
  it('redirects to an immutable content URL; the image has the asked size and format; ETag and 304', async () => {
    const pos = centre('site');
    const { location, res, stats } = await panorama({ datasets: ['site'], position: pos, width: 512, height: 256 });
    expect(stats.points).toBeGreaterThan(0);
    expect(res.status).toBe(200);
    expect(res.headers['content-type']).toBe('image/jpeg');
    expect(res.headers['cache-control']).toBe('public, max-age=31536000, immutable');
    const m = await sharp(res.body).metadata();
    expect([m.format, m.width, m.height]).toEqual(['jpeg', 512, 256]);
    const etag = String(res.headers.etag);
    expect(etag).toMatch(/^"[0-9a-f]{32}\.jpg"$/);
    const again = await get(location, { 'if-none-match': etag });
    expect(again.status).toBe(304);
    expect(again.body.length).toBe(0);
    // The same view again: the same key, from the cache.
    const r2 = await get(`/api/panoramas?${panoramaSearch({ datasets: ['site'], position: pos, width: 512, height: 256, heading: 360 })}`);
    expect(r2.headers.location).toBe(location);
    expect(JSON.parse(String(r2.headers['x-vantage-panorama'])).cached).toBe(true);

    for (const [format, ext] of [['webp', 'webp'], ['png', 'png']] as const) {
      const p = await panorama({ datasets: ['site'], position: pos, width: 512, height: 256, format });
      expect(keyOf(p.location)).toBe(keyOf(location)); // one render, every format
      expect(p.location.endsWith(`.${ext}`)).toBe(true);
      const mm = await sharp(p.res.body).metadata();
      expect([mm.format, mm.width, mm.height]).toEqual([format, 512, 256]);
    }
    const cube = await panorama({ datasets: ['site'], position: pos, projection: 'cube', width: 384, height: 256, format: 'png' });
    expect((await sharp(cube.res.body).metadata()).width).toBe(384);
    const ods = await panorama({ datasets: ['site'], position: pos, projection: 'ods', width: 256, height: 512 });
    const om = await sharp(ods.res.body).metadata();
    expect([om.width, om.height]).toEqual([256, 512]);
  }, 120_000);

  it('the key changes with the style, the position and the dataset version', async () => {
    const pos = centre('again');
    const base = { datasets: ['again'], position: pos, width: 256, height: 128 };
    const a = await panorama(base);
    const b = await panorama({ ...base, style: 'elevation' });
    const c = await panorama({ ...base, position: [pos[0] + 1, pos[1], pos[2]] });
    expect(new Set([a.location, b.location, c.location]).size).toBe(3);
    await ingest(storeDir, [sceneFile], { id: 'again', maxLeafPoints: 8_000, workers: 1 }); // a new version
    const d = await panorama(base);
    expect(d.location).not.toBe(a.location);
    const stale = await get(a.location);
    expect(stale.status).toBe(404);
    expect(json(stale).error.code).toBe('stale_version');
  }, 120_000);

  it('depth and id layers are gzip of W·H little-endian float32 / uint32 (raw for a client without gzip)', async () => {
    const q = { datasets: ['site'], position: centre('site'), width: 320, height: 160 };
    const depth = await panorama({ ...q, layer: 'depth' }, { 'accept-encoding': 'gzip' });
    expect(depth.location.endsWith('.depth.gz')).toBe(true);
    expect(depth.res.headers['content-encoding']).toBe('gzip');
    expect(depth.res.headers['content-type']).toBe('application/octet-stream');
    expect([depth.res.headers['x-vantage-width'], depth.res.headers['x-vantage-height']]).toEqual(['320', '160']);
    const raw = zlib.gunzipSync(depth.res.body);
    expect(raw.length).toBe(320 * 160 * 4);
    const d = new Float32Array(raw.buffer, raw.byteOffset, 320 * 160);
    expect(d.every((v) => Number.isFinite(v) && v >= 0)).toBe(true);
    expect(d.some((v) => v > 0)).toBe(true);
    const id = await panorama({ ...q, layer: 'id' });
    expect(id.res.headers['content-encoding']).toBeUndefined(); // no Accept-Encoding: the raw values
    expect(id.res.body.length).toBe(320 * 160 * 4);
    const ids = new Uint32Array(id.res.body.buffer.slice(id.res.body.byteOffset, id.res.body.byteOffset + id.res.body.length));
    expect(Math.max(...ids)).toBeLessThanOrEqual(id.stats.points);
    // Where there is depth there is an id, and the other way round.
    expect(d.every((v, i) => (v > 0) === (ids[i] > 0))).toBe(true);
  }, 120_000);

  it('g-buffer gzip levels 1 and 6 on a 2048 × 1024 depth buffer (the figure behind encode.ts GZIP_LEVEL)', async () => {
    const r = await panorama({ datasets: ['site'], position: centre('site'), layer: 'depth' }, { 'accept-encoding': 'gzip' });
    const raw = zlib.gunzipSync(r.res.body);
    const d = new Float32Array(raw.buffer, raw.byteOffset, 2048 * 1024);
    const out: Record<number, { bytes: number; ms: number }> = {};
    for (const level of [1, 6] as const) {
      const t0 = performance.now();
      const gz = encodeGBuffer(d, level);
      out[level] = { bytes: gz.length, ms: Math.round(performance.now() - t0) };
    }
    console.log(`depth 2048×1024 (${raw.length} B): gzip 1 ${out[1].bytes} B in ${out[1].ms} ms, gzip 6 ${out[6].bytes} B in ${out[6].ms} ms`);
    expect(out[6].bytes).toBeLessThanOrEqual(out[1].bytes);
  }, 120_000);
});

describe('pick', () => {
  it('answers the stored point at the pixel where it projects, with its attributes', async () => {
    // The highest stored point: nothing lies between it and an eye above it, so it is what its pixel shows.
    let best = { z: -Infinity, pos: [0, 0, 0] as [number, number, number], node: '', index: 0, attrs: {} as Record<string, number> };
    const m = meta('site');
    for (const n of store.nodes('site')) {
      if (!n.numPoints) continue;
      const p = store.readNodePoints('site', n);
      for (let i = 0; i < p.count; i++) {
        const z = p.Z[i] * m.scale[2] + m.offset[2];
        if (z > best.z) {
          best = {
            z, node: n.key, index: i,
            pos: [p.X[i] * m.scale[0] + m.offset[0], p.Y[i] * m.scale[1] + m.offset[1], z],
            attrs: Object.fromEntries(Object.entries(p.attributes).map(([k, v]) => [k, Number(v[i])])),
          };
        }
      }
    }
    const eye: [number, number, number] = [best.pos[0] + 2, best.pos[1], best.pos[2] + 1];
    // 1-pixel splats (size → 0): only the points projecting into the pixel itself compete for it.
    const q = { datasets: ['site'], position: eye, heading: 270, width: 2048, height: 1024, size: 0.001, budget: PANORAMA_LIMITS.maxBudget };
    const view: PanoramaView = { projection: 'equirect', width: 2048, height: 1024, position: eye, heading: 270, ipd: 0 };
    const [pr] = projectPoint(view, best.pos);
    const u = Math.floor(pr.x), v = Math.floor(pr.y);
    const r = await get(`/api/panoramas/pick?${panoramaSearch({ ...q, u, v })}`);
    expect(r.status, r.body.toString()).toBe(200);
    const { point } = json(r);
    expect(point.dataset).toBe('site');
    expect(point.position.map((x: number) => Math.round(x * 1000))).toEqual(best.pos.map((x) => Math.round(x * 1000)));
    expect(point.distance).toBeCloseTo(Math.hypot(2, 0, 1), 3);
    for (const k of ['intensity', 'classification']) if (k in best.attrs) expect(point.attributes[k]).toBe(best.attrs[k]);
    expect(point.attributes['marks.rank'] === null || typeof point.attributes['marks.rank'] === 'number').toBe(true);
    // ODS: the same point in the right eye (bottom half), its distance from that eye's point on the circle.
    const ods = { ...q, projection: 'ods' as const, width: 1024, height: 1024, ipd: 0.064 };
    const right = projectPoint({ ...view, ...ods }, best.pos).find((x) => x.eye === 'right')!;
    expect(right.y).toBeGreaterThanOrEqual(512);
    const ro = json(await get(`/api/panoramas/pick?${panoramaSearch({ ...ods, u: Math.floor(right.x), v: Math.floor(right.y) })}`));
    expect(ro.point.position.map((x: number) => Math.round(x * 1000))).toEqual(best.pos.map((x) => Math.round(x * 1000)));
    expect(ro.point.distance).toBeCloseTo(right.depth, 6);
    // A pixel without a point (from the id buffer of the same view, now cached): no point.
    const ids = await panorama({ ...q, layer: 'id' });
    const idv = new Uint32Array(ids.res.body.buffer.slice(ids.res.body.byteOffset, ids.res.body.byteOffset + ids.res.body.length));
    const empty = idv.indexOf(0);
    expect(empty).toBeGreaterThanOrEqual(0);
    const none = await get(`/api/panoramas/pick?${panoramaSearch({ ...q, u: empty % 2048, v: Math.floor(empty / 2048) })}`);
    expect(json(none)).toEqual({ point: null });
  }, 180_000);
});

describe('bad parameters', () => {
  it('each gets a 400 naming the parameter, and nothing is rendered', async () => {
    const pos = centre('site');
    const ok = { datasets: 'site', position: pos.join(',') };
    const cases: [Record<string, string>, string][] = [
      [{ width: '8193', height: '100' }, 'width'],
      [{ width: '4097', height: '4096' }, 'width'],
      [{ position: `${pos[0] + 10_000},${pos[1]},${pos[2]}` }, 'position'],
      [{ position: '1,2' }, 'position'],
      [{ style: 'sparkles' }, 'style'],
      [{ style: 'attribute', attr: 'nonesuch' }, 'attr'],
      [{ style: 'attribute', attr: 'marks.nonesuch' }, 'attr'],
      [{ style: 'classification', cls: 'marks.nope' }, 'cls'],
      [{ ramp: 'rainbow' }, 'ramp'],
      [{ projection: 'fisheye' }, 'projection'],
      [{ projection: 'cube', width: '1536', height: '1000' }, 'width'],
      [{ projection: 'ods', width: '2360', height: '3201' }, 'height'],
      [{ datasets: Array.from({ length: 17 }, (_, i) => `d${i}`).join(',') }, 'datasets'],
      [{ budget: String(PANORAMA_LIMITS.maxBudget + 1) }, 'budget'],
      [{ heading: 'north' }, 'heading'],
      [{ layer: 'normals' }, 'layer'],
      [{ format: 'gif' }, 'format'],
      [{ edl: '1,99,1' }, 'edl'],
      [{ bg: 'red' }, 'bg'],
      [{ quality: '0' }, 'quality'],
    ];
    const before = cacheFiles();
    for (const [q, param] of cases) {
      const r = await get(`/api/panoramas?${new URLSearchParams({ ...ok, ...q })}`);
      expect(r.status, `${JSON.stringify(q)}: ${r.body}`).toBe(400);
      const e = json(r).error;
      expect(e.code).toBe('bad_request');
      expect(e.message, JSON.stringify(q)).toMatch(new RegExp(`^invalid query: ${param}: `));
      expect(e.message).not.toContain(tmp);
      expect(e.message).not.toContain(REPO_ROOT);
    }
    const pick = await get(`/api/panoramas/pick?${new URLSearchParams({ ...ok, u: '2048', v: '0' })}`);
    expect(json(pick).error.message).toMatch(/^invalid query: u: /);
    const content = await get('/api/panoramas/v/nothex.jpg');
    expect(content.status).toBe(400);
    expect((await get(`/api/panoramas/v/${'0'.repeat(32)}.jpg`)).status).toBe(404);
    expect(cacheFiles()).toEqual(before);
  }, 60_000);
});

describe('rights', () => {
  it('a private dataset is a 404 to an anonymous caller, at the view URL and at the content URL', async () => {
    const q = { datasets: ['secret'], position: centre('secret'), width: 256, height: 128 };
    const owner = { authorization: `Bearer ${ownerToken}` };
    const { location, res } = await panorama(q, owner);
    expect(res.status).toBe(200);
    expect(res.headers['cache-control']).toBe('private, max-age=31536000, immutable');
    for (const p of [`/api/panoramas?${panoramaSearch(q)}`, `/api/panoramas?${panoramaSearch({ ...q, datasets: ['site', 'secret'] })}`, location,
      `/api/panoramas/pick?${panoramaSearch({ ...q, u: 1, v: 1 })}`, '/api/panoramas/viewpoints?datasets=secret']) {
      const r = await get(p);
      expect(r.status, p).toBe(404);
      expect(json(r).error.code).toBe('dataset_not_found');
    }
  }, 60_000);
});

describe('viewpoints', () => {
  it('answers viewpoints inside the bounds, at eye height over the ground; one at `at`', async () => {
    const m = meta('site');
    const r = await get('/api/panoramas/viewpoints?datasets=site');
    expect(r.status, r.body.toString()).toBe(200);
    const b = json(r);
    expect(b.crs).toBe('EPSG:32632');
    expect(b.bounds).toEqual([m.min[0], m.min[1], m.max[0], m.max[1]]);
    expect(b.viewpoints.length).toBeGreaterThan(0);
    for (const vp of b.viewpoints) {
      expect(vp.position[0]).toBeGreaterThanOrEqual(m.min[0]);
      expect(vp.position[0]).toBeLessThanOrEqual(m.max[0]);
      expect(vp.position[1]).toBeGreaterThanOrEqual(m.min[1]);
      expect(vp.position[1]).toBeLessThanOrEqual(m.max[1]);
      expect(vp.position[2]).toBeCloseTo(vp.ground + 1.7, 6);
    }
    const c = centre('site');
    const one = json(await get(`/api/panoramas/viewpoints?datasets=site&at=${c[0]},${c[1]}`));
    expect(one.viewpoints.length).toBe(1);
    expect(one.viewpoints[0].position.slice(0, 2)).toEqual([c[0], c[1]]);
    const far = await get(`/api/panoramas/viewpoints?datasets=site&at=${c[0] + 10_000},${c[1]}`);
    expect(json(far).error.message).toMatch(/^invalid query: at: /);
    const dense = await get('/api/panoramas/viewpoints?datasets=site&spacing=0.01');
    expect(json(dense).error.message).toMatch(/^invalid query: spacing: /);
  }, 60_000);
});

describe('render slots', () => {
  it('one render at a time and one waiting, then 503 busy; a client that hangs up leaves the queue, and its render never happens', async () => {
    const router = createTileRouter(store, { panoramas: { concurrent: 1, queued: 1 } });
    const server = http.createServer(express().use(router));
    await new Promise<void>((r) => server.listen(0, '127.0.0.1', r));
    const port = (server.address() as { port: number }).port;
    try {
      // Views nobody asked for before (new headings): each a render of its own.
      const url = (heading: number) => `/api/panoramas?${panoramaSearch({ datasets: ['site'], position: centre('site'), heading, budget: PANORAMA_LIMITS.maxBudget })}`;
      const before = new Set(cacheFiles());
      const first = get(url(11), {}, port);
      await new Promise((r) => setTimeout(r, 30));
      // The second waits in the queue; its client hangs up.
      const gone = http.get({ host: '127.0.0.1', port, path: url(12), agent: false });
      gone.on('error', () => {});
      await new Promise((r) => setTimeout(r, 30));
      gone.destroy();
      await new Promise((r) => setTimeout(r, 30));
      const third = get(url(13), {}, port); // takes the place the second left
      await new Promise((r) => setTimeout(r, 30));
      const busy = await get(url(14), {}, port);
      expect(busy.status).toBe(503);
      expect(json(busy).error.code).toBe('busy');
      expect(busy.headers['retry-after']).toBe('5');
      expect((await first).status).toBe(303);
      expect((await third).status).toBe(303);
      const added = cacheFiles().filter((f) => !before.has(f));
      expect(added.length).toBe(4); // two keys: sidecar + jpg each; the abandoned view left nothing
      expect(added.some((f) => f.includes('.tmp-'))).toBe(false);
    } finally {
      await new Promise((r) => server.close(r));
      router.close();
    }
  }, 120_000);
});

describe('view parameters', () => {
  const parse = (q: Record<string, string>) => PanoramaQuery.parse({ datasets: 'a', position: '1,2,3', ...q });
  it('normalise to one canonical form: defaults per projection, wrapped heading, rounded numbers, the viewer\'s edl form', () => {
    expect([parse({}).width, parse({}).height]).toEqual([2048, 1024]);
    expect([parse({ projection: 'cube' }).width, parse({ projection: 'cube' }).height]).toEqual([1536, 1024]);
    expect([parse({ projection: 'ods' }).width, parse({ projection: 'ods' }).height]).toEqual([2360, 3200]);
    expect(parse({ projection: 'cube', width: '768' }).height).toBe(512); // one side: the other follows
    expect(parse({ heading: '-90' }).heading).toBe(270);
    expect(parse({ heading: '359.99995' }).heading).toBe(0);
    expect(parse({ position: '1.00049,2,3' }).position).toEqual([1, 2, 3]);
    expect(parse({ edl: '1,2,3' }).edl).toEqual({ strength: 2, radius: 3 }); // apps/web state.ts writes on,strength,radius
    expect(parse({ edl: '2,3' }).edl).toEqual({ strength: 2, radius: 3 });
    expect(parse({ edl: '0' }).edl).toBeNull();
    expect(parse({ hide: '7,2,7' }).hide).toEqual([2, 7]);
    expect(parse({ bg: 'FFFFFF' }).background).toEqual([255, 255, 255]);
    expect(parse({ ipd: '0.1' }).ipd).toBe(0); // ipd only shapes ods
    expect(parse({ projection: 'ods', ipd: '0.1' }).ipd).toBe(0.1);
    expect(parse({ datasets: 'b,a,b' }).datasets).toEqual(['b', 'a']); // the order is the frame's: kept
    expect(canonicalJson(parse({ heading: '360' }))).toBe(canonicalJson(parse({})));
    expect(canonicalJson(parse({ edl: '1,1,1.4' }))).toBe(canonicalJson(parse({})));
  });
});

describe('disk cache', () => {
  const side = (key: string): PanoramaSidecar => ({ key, datasets: [{ id: 'a', version: 'v', layers: [] }], params: {}, batches: [], stats: null, width: 1, height: 1 });
  const key = (i: number) => i.toString(16).padStart(32, '0');

  it('is bounded by bytes (least recently used keys go, all their files), atomic, and survives a restart', async () => {
    const dir = path.join(tmp, 'lru');
    const c = new PanoramaDiskCache(dir, 10_000);
    for (let i = 1; i <= 3; i++) await c.put(key(i), 'jpg', new Uint8Array(3000), side(key(i)));
    expect(c.size).toBe(3);
    expect(await c.read(key(1), 'jpg')).not.toBeNull(); // 1 is now the most recently used
    await c.put(key(2), 'id.gz', new Uint8Array(500), side(key(2)));
    await c.put(key(4), 'jpg', new Uint8Array(3000), side(key(4)));
    expect(c.bytes).toBeLessThanOrEqual(10_000);
    expect(c.path(key(3), 'jpg')).toBeNull(); // the least recently used
    expect(fs.readdirSync(dir).some((f) => f.startsWith(key(3)))).toBe(false);
    expect(c.path(key(1), 'jpg')).not.toBeNull();
    expect(fs.readdirSync(dir).some((f) => f.includes('.tmp-'))).toBe(false);
    // A restart: the same keys and bytes; a left-over temporary file and a layer file without sidecar are removed.
    fs.writeFileSync(path.join(dir, `${key(9)}.jpg.tmp-1-1`), 'half');
    fs.writeFileSync(path.join(dir, `${key(8)}.jpg`), 'orphan');
    const bytes = c.bytes;
    const c2 = new PanoramaDiskCache(dir, 10_000);
    expect(c2.bytes).toBe(bytes);
    expect(c2.path(key(1), 'jpg')).not.toBeNull();
    expect((await c2.sidecar(key(4)))?.key).toBe(key(4));
    expect(fs.readdirSync(dir).filter((f) => f.startsWith(key(9)) || f.startsWith(key(8)))).toEqual([]);
    // A smaller bound at the next start evicts at once.
    const c3 = new PanoramaDiskCache(dir, 4_000);
    expect(c3.bytes).toBeLessThanOrEqual(4_000);
    expect(c3.size).toBe(1);
  });
});
