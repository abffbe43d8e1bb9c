/**
 * The globe view (CesiumJS, apps/web/src/globe) in Debian's Chromium, offline, against the real server: a
 * workspace holding a generated 120 k-point scene (UTM 32N) with its derived rasters (pipelines/context.json)
 * opened with `view=globe` is drawn where it belongs, over the DTM as terrain (the data centre, projected by
 * Cesium, lies where the three.js camera looked; the globe's height there is the ground's; the pixels there
 * are the cloud's classes and go when the classes are hidden), the camera is the three.js one carried to
 * WGS84 (checked against proj4 here), a hidden class goes away, the workspace's
 * annotation is an entity at its place, no request leaves the server, no page error; a camera move on the
 * globe is kept when switching back to the three.js view; a dataset without a CRS is shown in a local frame
 * with the notice.
 */
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import zlib from 'node:zlib';
import proj4 from 'proj4';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import type { Browser, BrowserContext, Page } from 'playwright-core';
import { createPointWriter } from '@vantage/las';
import { ingest } from '@vantage/lod';
import { describeScene, generateScene } from '@vantage/scene';
import { Store, projDefinition } from '@vantage/store';
import { decodeNode } from '@vantage/codec';
import { geodeticToEcef } from '@vantage/export';
import { decodePng, launchChromium } from './support/launch.ts';
import { rampColor } from '../apps/web/src/material.ts';
import { REPO, apiRequest, buildWebIfStale, makeStore, startServer, vantage } from './support/fixture.ts';

type V3 = [number, number, number];
declare const window: { __vantage: any };

const SHOTS = path.join(REPO, '.tmp/playwright');
const UTM32 = '+proj=utm +zone=32 +datum=WGS84 +units=m +no_defs';
let tmp: string, server: Awaited<ReturnType<typeof startServer>>, browser: Browser, ctx: BrowserContext, page: Page;
let DS = '', W = '', EL = '', centre: V3 = [0, 0, 0], token = '';
const MARK: V3 = [0, 0, 0];
let groundZ = 0, zRange: [number, number] = [0, 1];

/** The median height of the stored ground points (class 2) within `r` m of `at` (x, y). */
function groundNear(storeDir: string, id: string, at: V3, r: number): number {
  const store = Store.open(storeDir, { create: false });
  try {
    const ds = store.getDataset(id)!;
    const zs: number[] = [];
    for (const node of store.nodes(id)) {
      if (!node.numPoints) continue;
      const p = decodeNode(new Uint8Array(zlib.brotliDecompressSync(store.readNodePayload(id, node))));
      const cls = p.attributes.classification as Uint8Array;
      for (let i = 0; i < p.count; i++) {
        const x = p.X[i] * ds.scale[0] + ds.offset[0], y = p.Y[i] * ds.scale[1] + ds.offset[1];
        if (cls[i] === 2 && Math.hypot(x - at[0], y - at[1]) < r) zs.push(p.Z[i] * ds.scale[2] + ds.offset[2]);
      }
    }
    if (zs.length < 5) throw new Error(`only ${zs.length} ground points near the centre`);
    zs.sort((a, b) => a - b);
    return zs[zs.length >> 1];
  } finally { store.close(); }
}
const foreign: string[] = [], pageErrors: string[] = [];

const api = (method: string, p: string, json?: unknown) => apiRequest(server.url, token, method, p, json);

async function newPage(): Promise<Page> {
  const p = await ctx.newPage();
  p.on('pageerror', (e) => { pageErrors.push(e.message); console.error('[pageerror]', e.message); });
  p.on('console', (m) => { if (m.type() === 'error') console.error('[browser error]', m.text()); });
  p.on('request', (r) => {
    const u = r.url();
    if (!u.startsWith(server.url) && !u.startsWith('data:') && !u.startsWith('blob:')) foreign.push(u);
  });
  return p;
}

/** Opens the globe view and waits for its first tiles; the time it took (ms). */
async function openGlobe(p: Page, hash: string, wait: 'settled' | 'ready' = 'settled'): Promise<number> {
  const t0 = Date.now();
  await p.goto(`${server.url}/#${hash}`, { waitUntil: 'domcontentloaded', timeout: 60_000 });
  await p.waitForFunction(() => window.__vantage?.globe || window.__vantage?.error, null, { timeout: 60_000 });
  expect(await p.evaluate(() => window.__vantage.error)).toBeNull();
  await p.evaluate(() => window.__vantage.globe.ready);
  if (wait === 'settled') await settle(p);
  return Date.now() - t0;
}

/** Every tile wanted is loaded and drawn (Cesium renders on demand: one more frame after the last arrival). */
async function settle(p: Page): Promise<void> {
  // (tilesLoaded: the datasets' tiles, and the globe's terrain and imagery tiles.)
  await p.waitForFunction(() => window.__vantage.globe.tilesLoaded(), null, { timeout: 60_000, polling: 200 });
  await p.evaluate(() => new Promise<void>((r) => {
    const v = window.__vantage.globe.viewer;
    v.scene.requestRender();
    const off = v.scene.postRender.addEventListener(() => { off(); setTimeout(r, 50); });
  }));
  // Cesium stops drawing and shows its error panel when a frame throws (e.g. a style that does not compile).
  expect(await p.evaluate(() => document.querySelector('.cesium-widget-errorPanel')?.textContent ?? null)).toBeNull();
}

async function shot(p: Page, name: string): Promise<{ width: number; height: number; data: Uint8Array }> {
  const png = await p.screenshot({ path: path.join(SHOTS, `globe-${name}.png`) });
  return decodePng(png);
}

/** Pixels of `a` and `b` in a (2r+1)² window around (x, y) (CSS px = screenshot px here) that differ by more than `tol`. */
function differing(a: { width: number; data: Uint8Array }, b: { data: Uint8Array }, x: number, y: number, r: number, tol = 24): number {
  let n = 0;
  for (let j = Math.round(y) - r; j <= Math.round(y) + r; j++) for (let i = Math.round(x) - r; i <= Math.round(x) + r; i++) {
    const o = (j * a.width + i) * 4;
    if (Math.abs(a.data[o] - b.data[o]) + Math.abs(a.data[o + 1] - b.data[o + 1]) + Math.abs(a.data[o + 2] - b.data[o + 2]) > tol) n++;
  }
  return n;
}

/** Pixels within `tol` of colour `c` in the window. */
function near(a: { width: number; data: Uint8Array }, c: readonly number[], x: number, y: number, r: number, tol = 40): number {
  let n = 0;
  for (let j = Math.round(y) - r; j <= Math.round(y) + r; j++) for (let i = Math.round(x) - r; i <= Math.round(x) + r; i++) {
    const o = (j * a.width + i) * 4;
    if (Math.abs(a.data[o] - c[0]) + Math.abs(a.data[o + 1] - c[1]) + Math.abs(a.data[o + 2] - c[2]) < tol) n++;
  }
  return n;
}

beforeAll(async () => {
  fs.mkdirSync(SHOTS, { recursive: true });
  buildWebIfStale();
  tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-globe-'));
  const storeDir = path.join(tmp, 'store');
  makeStore({ points: '120000', scene: path.join(tmp, 'scene.laz'), storeDir });
  // A dataset without a CRS: the same kind of scene written without one.
  // (Enough points for a root with children: a one-node tileset has geometric error 0, which Cesium never draws.)
  const opts = { points: 120_000, seed: 5 };
  const sc = describeScene(opts);
  const las = path.join(tmp, 'plain.las');
  const w = await createPointWriter(las, { pointFormat: sc.pointFormat, version: '1.4', scale: sc.scale, offset: sc.offset });
  for (const c of generateScene(opts)) await w.writeChunk(c);
  await w.close();
  await ingest(storeDir, [las], { id: 'plain', workers: 1 });
  vantage(['access', 'plain', '--store', storeDir, '--public']);
  // The scene again with only a GeoTIFF EPSG key (26995, NAD83 / Mississippi West): the server places it (its EPSG
  // table), the browser cannot (no EPSG database there).
  const gk = path.join(tmp, 'geokeys.las');
  const w2 = await createPointWriter(gk, { pointFormat: sc.pointFormat, version: '1.4', scale: sc.scale, offset: sc.offset, crs: { epsg: 26995 } } as Parameters<typeof createPointWriter>[1]);
  for (const c of generateScene(opts)) await w2.writeChunk(c);
  await w2.close();
  await ingest(storeDir, [gk], { id: 'feet', workers: 1 });
  vantage(['access', 'feet', '--store', storeDir, '--public']);
  const s = Store.open(storeDir, { create: false });
  const ds = s.listDatasets().find((d) => d.id !== 'plain')!;
  DS = ds.id;
  centre = [0, 1, 2].map((k) => (ds.min[k] + ds.max[k]) / 2) as V3;
  zRange = [ds.min[2], ds.max[2]];
  s.close();
  // The derived DTM (terrain), DSM and orthophoto beside the scene.
  vantage(['run', 'pipelines/context.json', '--set', `read.dataset=${DS}`, '--set', `read.store=${storeDir}`, '--set', `write.store=${storeDir}`]);
  groundZ = groundNear(storeDir, DS, centre, 3);
  server = await startServer(storeDir);
  const u = await server.access.users.create({ username: 'gil', password: 'gil password 42', displayName: 'Gil' });
  token = (await server.access.users.createToken(u.id, 'test')).token;
  W = (await api('POST', '/api/workspaces', { name: 'Globe site', datasets: [DS] })).body.id as string;
  MARK.splice(0, 3, centre[0] + 10, centre[1] - 5, centre[2]);
  const el = await api('POST', `/api/workspaces/${W}/elements`, { kind: 'annotation', data: { title: 'Mast <b>', text: 'check', target: { type: 'point', position: MARK } } });
  expect(el.status).toBe(201);
  EL = el.body.id;
  browser = await launchChromium();
  // A small viewport (SwiftShader draws every pixel on the CPU), wider than the phone layout (≤ 640 px folds the top bar).
  ctx = await browser.newContext({ viewport: { width: 720, height: 440 } });
  expect((await ctx.request.post(`${server.url}/api/auth/login`, { data: { username: 'gil', password: 'gil password 42' } })).status()).toBe(200);
  page = await newPage();
}, 120_000);

afterAll(async () => {
  await browser?.close();
  await server?.close();
  if (tmp) fs.rmSync(tmp, { recursive: true, force: true });
});

describe('globe view', () => {
  let firstTilesMs = 0;

  it('opens a workspace with view=globe: the cloud at its place on the globe, the camera carried over', async () => {
    firstTilesMs = await openGlobe(page, `ws=${W}&view=globe`);
    console.log(`globe: first tiles drawn ${firstTilesMs} ms after opening the page`);
    const g = await page.evaluate(() => ({ ts: window.__vantage.globe.tilesets(), local: window.__vantage.globe.localFrame, notice: window.__vantage.globe.notice, cam: window.__vantage.globe.camera(), three: window.__vantage.camera.get(), terrain: window.__vantage.globe.terrain }));
    expect(g.ts).toEqual([expect.objectContaining({ dataset: DS, loaded: true })]);
    expect(g.local).toBe(false);
    expect(g.notice).toBeNull();
    // The globe camera is the three.js camera's position in WGS84 (the dataset's z as ellipsoidal height).
    const [lon, lat] = proj4(UTM32, 'EPSG:4326', [g.three.position[0], g.three.position[1]]);
    expect(Math.abs(g.cam.lon - lon)).toBeLessThan(1e-7);
    expect(Math.abs(g.cam.lat - lat)).toBeLessThan(1e-7);
    expect(Math.abs(g.cam.height - g.three.position[2])).toBeLessThan(0.01);
    // …near the data (the three.js view frames it from a few hundred metres away) and looking down at it.
    const [clon, clat] = proj4(UTM32, 'EPSG:4326', [centre[0], centre[1]]);
    expect(Math.hypot((g.cam.lon - clon) * Math.cos((clat * Math.PI) / 180), g.cam.lat - clat) * 111_000).toBeLessThan(3000);
    expect(g.cam.pitch).toBeLessThan(-10);

    // The three.js camera looked at the data centre: Cesium projects that point to the middle of the view.
    const px = await page.evaluate((c) => window.__vantage.globe.project(c), centre);
    const box = await page.locator('#globe canvas').first().boundingBox();
    expect(px).not.toBeNull();
    expect(Math.abs(px![0] - (box!.x + box!.width / 2))).toBeLessThan(3);
    expect(Math.abs(px![1] - (box!.y + box!.height / 2))).toBeLessThan(3);
    // The derived terrain is under it: the globe's surface at the centre is the ground's height.
    expect(g.terrain).toBe('dtm');
    const surface = await page.evaluate((c) => window.__vantage.globe.groundHeight(c), centre);
    console.log(`globe: terrain ${surface?.toFixed(2)} m at the centre, stored ground ${groundZ.toFixed(2)} m`);
    expect(Math.abs(surface! - groundZ)).toBeLessThan(0.5);
    await shot(page, 'rgb');
    // In classification colours (the orthophoto under the cloud has the cloud's RGB), without EDL (it only darkens edges).
    await page.evaluate(() => window.__vantage.setStyle({ style: 'classification', hidden: [], edl: false }));
    await settle(page);
    const drawn = await shot(page, 'classes');
    // Every class hidden: the globe (terrain and orthophoto) without the cloud, at the same camera.
    await page.evaluate(() => window.__vantage.setStyle({ hidden: Array.from({ length: 32 }, (_, i) => i) }));
    await settle(page);
    const empty = await shot(page, 'empty');
    const r = 40, changed = differing(drawn, empty, px![0], px![1], r);
    console.log(`globe: ${changed} of ${(2 * r + 1) ** 2} pixels around the data centre change when the cloud is hidden`);
    expect(changed).toBeGreaterThan(0.5 * (2 * r + 1) ** 2);
    const ground = near(drawn, [161, 82, 46], px![0], px![1], r);
    expect(ground).toBeGreaterThan(0.2 * (2 * r + 1) ** 2);
    expect(near(empty, [161, 82, 46], px![0], px![1], r)).toBeLessThan(ground / 20);
    // A point well outside the data (2 km away) is the same globe either way.
    const away = await page.evaluate((c) => window.__vantage.globe.project(c), [centre[0] + 2000, centre[1] + 2000, centre[2]] as V3);
    if (away && away[0] > 20 && away[0] < 700 && away[1] > 20 && away[1] < 420) expect(differing(drawn, empty, away[0], away[1], 5)).toBe(0);
  }, 120_000);

  it('styles through Cesium3DTileStyle: a hidden class goes, the others stay; elevation from the ECEF positions', async () => {
    const px = await page.evaluate((c) => window.__vantage.globe.project(c), centre);
    await page.evaluate(() => window.__vantage.setStyle({ hidden: [] }));
    await settle(page);
    const cls = await shot(page, 'classes');
    const greens = (img: typeof cls) => [[0, 255, 0], [0, 204, 0], [0, 153, 0]].reduce((n, c) => n + near(img, c, px![0], px![1], 120), 0);
    const ground = near(cls, [161, 82, 46], px![0], px![1], 120), veg = greens(cls);
    console.log(`globe: ${ground} ground, ${veg} vegetation pixels around the centre`);
    expect(ground).toBeGreaterThan(1000);
    expect(veg).toBeGreaterThan(100);
    expect(await page.evaluate(() => window.__vantage.globe.tilesets()[0].style)).toContain('${classification} === 2.0');
    await page.evaluate(() => window.__vantage.setStyle({ hidden: [2] }));
    await settle(page);
    const noGround = await shot(page, 'no-ground');
    expect(near(noGround, [161, 82, 46], px![0], px![1], 120)).toBeLessThan(ground / 20);
    expect(greens(noGround)).toBeGreaterThan(veg * 0.8);
    expect(JSON.parse(await page.evaluate(() => window.__vantage.globe.tilesets()[0].style)).show).toContain('${classification} !== 2.0');
    // Elevation: the ground in the ramp's colour at its height (from the points' ECEF positions on the GPU).
    await page.evaluate(() => window.__vantage.setStyle({ style: 'elevation', ramp: 'viridis', hidden: [] }));
    await settle(page);
    const elev = await shot(page, 'elevation');
    const low = rampColor('viridis', (groundZ - zRange[0]) / (zRange[1] - zRange[0]));
    const lowPx = near(elev, low, px![0], px![1], 60);
    console.log(`globe: ${lowPx} pixels in the ground's elevation colour ${low}`);
    expect(lowPx).toBeGreaterThan(0.2 * 121 * 121);
    await page.evaluate(() => window.__vantage.setStyle({ style: 'rgb', hidden: [], edl: true }));
    await settle(page);
  }, 120_000);

  it('switching back to the three.js view keeps the dataset and the globe camera', async () => {
    // Move on the globe: the three.js camera follows once the move ends.
    await page.evaluate(() => new Promise<void>((r) => {
      const v = window.__vantage.globe.viewer;
      const off = v.camera.moveEnd.addEventListener(() => { off(); r(); });
      v.camera.moveForward(40);
      v.scene.requestRender();
    }));
    const cam = await page.evaluate(() => window.__vantage.globe.camera());
    await page.click('#view-switch');
    await page.waitForFunction(() => !location.hash.includes('view=globe'));
    const three = await page.evaluate(() => ({ cam: window.__vantage.camera.get(), ds: window.__vantage.view().ds, canvas: getComputedStyle(window.__vantage.viewer.renderer.domElement).display }));
    expect(three.ds).toBe(DS);
    expect(three.canvas).not.toBe('none');
    const [lon, lat] = proj4(UTM32, 'EPSG:4326', [three.cam.position[0], three.cam.position[1]]);
    expect(Math.abs(lon - cam.lon)).toBeLessThan(1e-7);
    expect(Math.abs(lat - cam.lat)).toBeLessThan(1e-7);
    expect(Math.abs(three.cam.position[2] - cam.height)).toBeLessThan(0.01);
    await page.evaluate(() => window.__vantage.idle());
    expect((await page.evaluate(() => window.__vantage.stats())).pointsDrawn).toBeGreaterThan(1000);
    // And to the globe again: the same place.
    await page.click('#view-switch');
    await page.waitForFunction(() => location.hash.includes('view=globe'));
    const again = await page.evaluate(() => window.__vantage.globe.camera());
    expect(Math.abs(again.lon - cam.lon)).toBeLessThan(1e-7);
    expect(Math.abs(again.height - cam.height)).toBeLessThan(0.01);
  }, 120_000);

  it('draws the workspace\'s annotation as an entity at its place, its text as text', async () => {
    const e = await page.evaluate((id) => {
      const ent = window.__vantage.globe.viewer.entities.getById(`element-${id}`);
      const q = ent.position.getValue();
      return { n: window.__vantage.globe.entities, pos: [q.x, q.y, q.z], label: ent.label.text.getValue() };
    }, EL);
    expect(e.n).toBe(1);
    expect(e.label).toBe('Mast <b>\ncheck');
    const [lon, lat] = proj4(UTM32, 'EPSG:4326', [MARK[0], MARK[1]]);
    const want = geodeticToEcef(lon, lat, MARK[2]);
    expect(Math.hypot(e.pos[0] - want[0], e.pos[1] - want[1], e.pos[2] - want[2])).toBeLessThan(0.001);
  });

  it('shows a dataset without a CRS in a local frame, without the globe, and says so', async () => {
    const p = await newPage();
    await openGlobe(p, 'ds=plain&view=globe');
    const g = await p.evaluate(() => ({ local: window.__vantage.globe.localFrame, notice: window.__vantage.globe.notice, globe: !!window.__vantage.globe.viewer.scene.globe, text: document.getElementById('globe-notice')!.textContent }));
    expect(g).toEqual({ local: true, globe: false, notice: 'This dataset has no coordinate system: shown in a local frame, without the globe', text: 'This dataset has no coordinate system: shown in a local frame, without the globe' });
    const s = Store.open(path.join(tmp, 'store'), { create: false });
    const m = s.getDataset('plain')!;
    s.close();
    const c: V3 = [0, 1, 2].map((k) => (m.min[k] + m.max[k]) / 2) as V3;
    const px = await p.evaluate((q) => window.__vantage.globe.project(q), c);
    const img = await shot(p, 'local');
    // The background is black without globe and sky: the cloud is what is drawn around its centre.
    expect(near(img, [0, 0, 0], px![0], px![1], 30, 12)).toBeLessThan(0.5 * 61 * 61);
    await p.close();
  }, 120_000);

  it('shows a dataset whose CRS only the server knows where the server places it, and says so', async () => {
    const p = await newPage();
    // (Its first tiles only: refining the globe from the whole Earth down to the data takes a minute under SwiftShader.)
    await openGlobe(p, 'ds=feet&view=globe', 'ready');
    const g = await p.evaluate(() => ({ local: window.__vantage.globe.localFrame, notice: window.__vantage.globe.notice, globe: !!window.__vantage.globe.viewer.scene.globe, cam: window.__vantage.globe.camera() }));
    expect(g.local).toBe(false);
    expect(g.globe).toBe(true);
    expect(g.notice).toMatch(/not known to the browser: shown where the server places it/);
    // The camera was put over the tiles, where the server's proj4 definition of the CRS places the data.
    const s = Store.open(path.join(tmp, 'store'), { create: false });
    const m = s.getDataset('feet')!;
    s.close();
    expect(m.crs).toMatchObject({ epsg: 26995 });
    expect(m.crs.wkt).toBeFalsy();
    const def = projDefinition(m.crs)!;
    const [lon, lat] = proj4(def, 'EPSG:4326', [(m.min[0] + m.max[0]) / 2, (m.min[1] + m.max[1]) / 2]);
    expect(Math.hypot((g.cam.lon - lon) * Math.cos((lat * Math.PI) / 180), g.cam.lat - lat) * 111_000).toBeLessThan(3000);
    expect(await p.evaluate(() => window.__vantage.globe.tilesets())).toEqual([expect.objectContaining({ dataset: 'feet' })]);
    await p.close();
  }, 120_000);

  it('made no request to another origin and no page error', () => {
    expect(foreign).toEqual([]);
    expect(pageErrors).toEqual([]);
  });
});
