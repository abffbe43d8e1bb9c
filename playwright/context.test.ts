/**
 * Context layers on the globe, through the real app in Debian's Chromium, offline: signed in, a workspace
 * opened with `view=globe`; a GeoJSON file uploaded in the panel is stored by the server and drawn (a data
 * source with its entity, its fill colour where it lies); an XYZ layer added in the panel is drawn (its tiles
 * come from a small tile server the test runs on another port, with CORS, a solid colour that NaturalEarthII
 * does not have) and hidden again; a layer whose server is not there and a GeoJSON URL that answers 404 each
 * give a visible message and their status, as do a GeoJSON Cesium cannot read and a 3D tileset that is not
 * there, and the scene still draws; after a reload the layers are still there (the workspace's render
 * configuration), and a view link's guest sees them read-only.
 */
import fs from 'node:fs';
import http from 'node:http';
import net from 'node:net';
import os from 'node:os';
import path from 'node:path';
import proj4 from 'proj4';
import sharp from 'sharp';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import type { Browser, BrowserContext, Page } from 'playwright-core';
import { Store } from '@vantage/store';
import { decodePng, launchChromium } from './support/launch.ts';
import { REPO, apiRequest, buildWebIfStale, makeStore, startServer } from './support/fixture.ts';

type V3 = [number, number, number];
declare const window: { __vantage: any };

const SHOTS = path.join(REPO, '.tmp/playwright');
const UTM32 = '+proj=utm +zone=32 +datum=WGS84 +units=m +no_defs';
const MAGENTA = [255, 0, 255], CYAN = [0, 255, 255];
let tmp: string, server: Awaited<ReturnType<typeof startServer>>, browser: Browser, ctx: BrowserContext, page: Page;
let tiles: http.Server, tileUrl = '', deadPort = 0, tileRequests = 0;
let W = '', token = '', min: V3 = [0, 0, 0], max: V3 = [0, 0, 0];
const pageErrors: string[] = [];

const api = (method: string, p: string, json?: unknown) => apiRequest(server.url, token, method, p, json);

/** A port nothing listens on (taken, then let go). */
function freePort(): Promise<number> {
  return new Promise((resolve) => {
    const s = net.createServer().listen(0, '127.0.0.1', () => { const p = (s.address() as net.AddressInfo).port; s.close(() => resolve(p)); });
  });
}

/** Opens the workspace on the globe (`reload`: the page is there already, load it again) and, unless told not to, waits until it settled. */
async function openGlobe(p: Page, o: { reload?: boolean; settle?: boolean } = {}): Promise<void> {
  const t0 = Date.now();
  // 'domcontentloaded': the load event waits for the globe's first requests too (tens of seconds under load).
  if (o.reload) await p.reload({ waitUntil: 'domcontentloaded', timeout: 60_000 });
  else await p.goto(`${server.url}/#ws=${W}&view=globe`, { waitUntil: 'domcontentloaded', timeout: 60_000 });
  await p.waitForFunction(() => window.__vantage?.globe || window.__vantage?.error, null, { timeout: 120_000 });
  expect(await p.evaluate(() => window.__vantage.error)).toBeNull();
  // The panel is there as soon as the globe has the workspace (its `ready` also waits for every tileset's first tiles).
  await p.waitForSelector('#context-panel', { timeout: 120_000 });
  if (o.settle !== false) await settle(p);
  console.log(`context: the globe opened in ${Date.now() - t0} ms`);
}

/** The globe drew a frame after everything asked for arrived. */
async function settle(p: Page): Promise<void> {
  await p.waitForFunction(() => {
    const g = window.__vantage.globe;
    g.viewer.scene.requestRender();
    // The panel says "loading…" until a layer is loaded (GeoJSON / KML: and given frames to build its geometry).
    const loading = Array.from(document.querySelectorAll('#context-layers .vt-context-status')).some((e) => e.textContent === 'loading…');
    return g.tilesLoaded() && g.viewer.scene.globe.tilesLoaded && !loading;
  }, null, { timeout: 120_000, polling: 200 });
  // Two more frames, for what arrived with the last one.
  for (let k = 0; k < 2; k++) {
    await p.evaluate(() => new Promise<void>((r) => {
      const v = window.__vantage.globe.viewer;
      v.scene.requestRender();
      const off = v.scene.postRender.addEventListener(() => { off(); setTimeout(r, 50); });
    }));
  }
}

async function shot(p: Page, name: string) {
  return decodePng(await p.screenshot({ path: path.join(SHOTS, `context-${name}.png`) }));
}

/** Pixels within `tol` of colour `c`, in the (2r+1)² window around (x, y), or in the whole image without one. */
function near(a: { width: number; height: number; data: Uint8Array }, c: readonly number[], tol = 60, at?: [number, number], r = 0): number {
  let n = 0;
  const [x0, x1, y0, y1] = at ? [at[0] - r, at[0] + r, at[1] - r, at[1] + r].map(Math.round) : [0, a.width - 1, 0, a.height - 1];
  for (let j = Math.max(0, y0); j <= Math.min(a.height - 1, y1); j++) for (let i = Math.max(0, x0); i <= Math.min(a.width - 1, x1); i++) {
    const o = (j * a.width + i) * 4;
    if (Math.abs(a.data[o] - c[0]) + Math.abs(a.data[o + 1] - c[1]) + Math.abs(a.data[o + 2] - c[2]) < tol) n++;
  }
  return n;
}

/** The status line of each layer in the panel, by name. */
const statuses = (p: Page) => p.evaluate(() => Object.fromEntries(Array.from(document.querySelectorAll('#context-layers .vt-context-item')).map((li) => [
  li.querySelector('.vt-context-name span')!.textContent, li.querySelector('.vt-context-status')!.textContent,
])));

/**
 * A 40 m square over the data centre, halfway between the cloud's centre and the camera's height (nothing
 * of the cloud hides it; it lies where the camera looks, the panels cover the sides of the view), in WGS 84.
 */
function square(camera: { position: V3; target: V3 }): { geojson: string; centre: V3 } {
  const cx = (min[0] + max[0]) / 2, cy = (min[1] + max[1]) / 2, z = (camera.position[2] + camera.target[2]) / 2;
  const ring = [[-20, -20], [20, -20], [20, 20], [-20, 20], [-20, -20]].map(([x, y]) => [...proj4(UTM32, 'EPSG:4326', [cx + x, cy + y]), z]);
  const geojson = JSON.stringify({ type: 'FeatureCollection', features: [{
    type: 'Feature', properties: { name: 'Parcel 7', fill: '#00ffff', 'fill-opacity': 1, stroke: '#00ffff' },
    geometry: { type: 'Polygon', coordinates: [ring] },
  }] });
  return { geojson, centre: [cx, cy, z] };
}

beforeAll(async () => {
  fs.mkdirSync(SHOTS, { recursive: true });
  buildWebIfStale();
  tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-context-'));
  const storeDir = path.join(tmp, 'store');
  makeStore({ points: '30000', scene: path.join(tmp, 'scene.laz'), storeDir });
  const s = Store.open(storeDir, { create: false });
  const ds = s.listDatasets()[0];
  [min, max] = [ds.min as V3, ds.max as V3];
  s.close();
  server = await startServer(storeDir);
  const u = await server.access.users.create({ username: 'cora', password: 'cora password 42', displayName: 'Cora' });
  token = (await server.access.users.createToken(u.id, 'test')).token;
  W = (await api('POST', '/api/workspaces', { name: 'Context site', datasets: [ds.id] })).body.id;
  // The XYZ layer's tiles: one magenta 256 × 256 PNG for every tile, from another origin (CORS allowed).
  const png = await sharp({ create: { width: 256, height: 256, channels: 4, background: { r: 255, g: 0, b: 255, alpha: 1 } } }).png().toBuffer();
  tiles = http.createServer((req, res) => {
    tileRequests++;
    // Parses as JSON, but is no GeoJSON Cesium can read.
    if (req.url === '/bad.geojson') { res.writeHead(200, { 'content-type': 'application/geo+json', 'access-control-allow-origin': '*' }).end('{"type":"Polyhedron","faces":[]}'); return; }
    if (!/^\/tiles\/\d+\/\d+\/\d+\.png$/.test(req.url ?? '')) { res.writeHead(404, { 'access-control-allow-origin': '*' }).end(); return; }
    res.writeHead(200, { 'content-type': 'image/png', 'access-control-allow-origin': '*', 'content-length': png.length }).end(png);
  });
  await new Promise<void>((r) => tiles.listen(0, '127.0.0.1', () => r()));
  tileUrl = `http://127.0.0.1:${(tiles.address() as net.AddressInfo).port}/tiles/{z}/{x}/{y}.png`;
  deadPort = await freePort();
  browser = await launchChromium();
  ctx = await browser.newContext({ viewport: { width: 1000, height: 700 } });
  expect((await ctx.request.post(`${server.url}/api/auth/login`, { data: { username: 'cora', password: 'cora password 42' } })).status()).toBe(200);
  page = await ctx.newPage();
  page.on('pageerror', (e) => { pageErrors.push(e.message); console.error('[pageerror]', e.message); });
}, 300_000);

afterAll(async () => {
  await browser?.close();
  await server?.close();
  await new Promise((r) => (tiles ? tiles.close(r) : r(null)));
  if (tmp) fs.rmSync(tmp, { recursive: true, force: true });
});

describe('context layers on the globe', () => {
  let sq: { geojson: string; centre: V3 };

  it('uploads a GeoJSON file in the panel: stored, saved in the workspace, drawn where it lies', async () => {
    await openGlobe(page);
    expect(await page.isVisible('#context-add-form')).toBe(true);
    sq = square(await page.evaluate(() => window.__vantage.camera.get()));
    const { geojson, centre } = sq;
    await page.setInputFiles('#context-file', { name: 'parcels.geojson', mimeType: 'application/geo+json', buffer: Buffer.from(geojson) });
    await page.waitForFunction(() => document.querySelectorAll('#context-layers .vt-context-item').length === 1, null, { timeout: 90_000 });
    expect(await page.textContent('#context-message')).toBe('parcels.geojson: 1 feature added.');
    const files = (await api('GET', `/api/workspaces/${W}/context-files`)).body.files;
    expect(files).toEqual([expect.objectContaining({ name: 'parcels', kind: 'geojson', features: 1 })]);
    const ws = (await api('GET', `/api/workspaces/${W}`)).body;
    expect(ws.renderConfig.contextLayers).toEqual([expect.objectContaining({ name: 'parcels', kind: 'geojson', url: files[0].url, file: files[0].id })]);
    await page.waitForFunction(() => {
      const d = window.__vantage.globe.viewer.dataSources;
      return d.length === 1 && d.get(0).entities.values.length === 1;
    }, null, { timeout: 90_000 });
    await settle(page);
    const at = await page.evaluate((c) => window.__vantage.globe.project(c), centre);
    expect(at).not.toBeNull();
    const img = await shot(page, 'geojson');
    const cyan = near(img, CYAN, 60, at!, 6);
    console.log(`context: ${cyan} of 169 pixels at the square's centre are its fill colour`);
    expect(cyan).toBeGreaterThan(150);
  }, 300_000);

  it('adds an XYZ layer: its tiles are drawn over the base map, and hidden again', async () => {
    const before = await shot(page, 'before-xyz');
    expect(near(before, MAGENTA, 40)).toBeLessThan(100);
    // Someone else saves the workspace meanwhile: the panel's save meets a version conflict, makes its change
    // again on the current workspace, and keeps theirs.
    const other = (await api('GET', `/api/workspaces/${W}`)).body;
    expect((await api('PATCH', `/api/workspaces/${W}`, { version: other.version, renderConfig: { ...other.renderConfig, pointSize: 2 } })).status).toBe(200);
    await page.selectOption('#context-kind', 'xyz');
    await page.fill('#context-name', 'Magenta tiles');
    await page.fill('#context-url', tileUrl);
    await page.click('#context-add');
    await page.waitForFunction(() => document.querySelectorAll('#context-layers .vt-context-item').length === 2, null, { timeout: 90_000 });
    const saved = (await api('GET', `/api/workspaces/${W}`)).body;
    expect(saved.version).toBe(other.version + 2);
    expect(saved.renderConfig.pointSize).toBe(2);
    expect(saved.renderConfig.contextLayers.map((l: { name: string }) => l.name)).toEqual(['parcels', 'Magenta tiles']);
    await settle(page);
    const img = await shot(page, 'xyz');
    const magenta = near(img, MAGENTA, 40);
    console.log(`context: ${magenta} magenta pixels with the XYZ layer (${tileRequests} tile requests)`);
    expect(tileRequests).toBeGreaterThan(0);
    expect(magenta).toBeGreaterThan(0.2 * img.width * img.height);
    // The uploaded square is drawn above the imagery; the cloud too.
    expect(await page.evaluate(() => window.__vantage.globe.tilesets()[0].loaded)).toBe(true);
    // Hidden: the base map is back.
    await page.uncheck('#context-layers .vt-context-item:nth-child(2) .vt-context-visible');
    await page.waitForFunction(() => window.__vantage.globe.viewer.imageryLayers.get(window.__vantage.globe.viewer.imageryLayers.length - 1).show === false);
    await settle(page);
    expect(near(await shot(page, 'xyz-hidden'), MAGENTA, 40)).toBeLessThan(100);
    expect((await api('GET', `/api/workspaces/${W}`)).body.renderConfig.contextLayers[1]).toMatchObject({ name: 'Magenta tiles', kind: 'xyz', url: tileUrl, visible: false });
    expect(await statuses(page)).toEqual({ parcels: '', 'Magenta tiles': '' });
  }, 300_000);

  it('says which layer fails and why (no server, 404), and the scene goes on drawing', async () => {
    // Refused by the server: its reason, in the panel; nothing is added (nor fetched).
    const imagery = await page.evaluate(() => window.__vantage.globe.viewer.imageryLayers.length);
    await page.selectOption('#context-kind', 'xyz');
    await page.fill('#context-name', 'No y');
    await page.fill('#context-url', 'https://tiles.example.org/{z}/{x}.png');
    await page.click('#context-add');
    await page.waitForFunction(() => (document.getElementById('context-message')?.textContent ?? '').startsWith('Not saved'), null, { timeout: 90_000 });
    expect(await page.textContent('#context-message')).toBe('Not saved: url: an XYZ URL needs {z}, {x} and {y} (or {reverseY}), e.g. https://tiles.example.org/{z}/{x}/{y}.png');
    expect(await page.$$eval('#context-layers .vt-context-item', (e) => e.length)).toBe(2);
    expect(await page.evaluate(() => window.__vantage.globe.viewer.imageryLayers.length)).toBe(imagery);
    await page.selectOption('#context-kind', 'xyz');
    await page.fill('#context-name', 'Nowhere tiles');
    await page.fill('#context-url', `http://127.0.0.1:${deadPort}/{z}/{x}/{y}.png`);
    await page.click('#context-add');
    await page.waitForFunction(() => (document.getElementById('globe-notice')?.textContent ?? '').includes('Layer Nowhere tiles:'), null, { timeout: 90_000 });
    await page.selectOption('#context-kind', 'geojson');
    await page.fill('#context-name', 'Missing file');
    await page.fill('#context-url', `/api/workspaces/${W}/context-files/fmissing1`);
    await page.click('#context-add');
    await page.waitForFunction(() => (document.getElementById('globe-notice')?.textContent ?? '').includes('Layer Missing file:'), null, { timeout: 90_000 });
    // A GeoJSON that Cesium cannot read, and a tileset that is not there.
    await page.fill('#context-name', 'Not GeoJSON');
    await page.fill('#context-url', tileUrl.replace('/tiles/{z}/{x}/{y}.png', '/bad.geojson'));
    await page.click('#context-add');
    await page.selectOption('#context-kind', '3dtiles');
    await page.fill('#context-name', 'No city');
    await page.fill('#context-url', '/api/datasets/nocity/3dtiles/tileset.json');
    await page.click('#context-add');
    await page.waitForFunction(() => ['Layer Not GeoJSON:', 'Layer No city:'].every((t) => (document.getElementById('globe-notice')?.textContent ?? '').includes(t)), null, { timeout: 90_000 });
    const notice = await page.textContent('#globe-notice');
    console.log(`context: notice "${notice}"`);
    expect(notice).toContain('Layer Nowhere tiles: its map tiles do not load (no image for tile');
    expect(notice).toContain('Layer Missing file: the GeoJSON could not be loaded (HTTP 404: not found)');
    expect(notice).not.toContain('No y');
    expect(notice).toContain('Layer Not GeoJSON: the GeoJSON could not be loaded (Unsupported GeoJSON object type: Polyhedron)');
    expect(notice).toContain('Layer No city: the tileset could not be loaded (HTTP 404: not found)');
    const st = await statuses(page);
    expect(st['Nowhere tiles']).toMatch(/^its map tiles do not load/);
    expect(st['Missing file']).toBe('the GeoJSON could not be loaded (HTTP 404: not found)');
    expect(st.parcels).toBe('');
    // The scene still draws: the square and the cloud after a camera move.
    await page.evaluate(() => { const v = window.__vantage.globe.viewer; v.camera.moveBackward(20); v.scene.requestRender(); });
    await settle(page);
    const at = await page.evaluate((c) => window.__vantage.globe.project(c), sq.centre);
    expect(near(await shot(page, 'errors'), CYAN, 60, at!, 6)).toBeGreaterThan(150);
    // Faded to nothing (saved, like every change of an editor): the square's colour is gone; and back.
    const fade = async (v: string) => {
      await page.locator('#context-layers .vt-context-item:nth-child(1) .vt-context-opacity').fill(v);
      await expect.poll(async () => (await api('GET', `/api/workspaces/${W}`)).body.renderConfig.contextLayers[0].opacity, { timeout: 30_000 }).toBe(Number(v) / 100);
      await settle(page);
    };
    // Cesium rebuilds a fill that turns translucent (or opaque again) in its workers and asks for no frame when
    // it is done: the pixels are polled, a frame requested before each look (a busy 2-core machine takes seconds).
    const cyan = (name: string) => expect.poll(async () => {
      await page.evaluate(() => window.__vantage.globe.viewer.scene.requestRender());
      return near(await shot(page, name), CYAN, 60, at!, 6);
    }, { timeout: 90_000, interval: 500 });
    await fade('0');
    await cyan('faded').toBe(0);
    await fade('100');
    await cyan('unfaded').toBeGreaterThan(150);
    expect(await page.evaluate(() => window.__vantage.globe.tilesets()[0].loaded)).toBe(true);
    expect(pageErrors).toEqual([]);
  }, 300_000);

  it('keeps the layers after a reload (the workspace render configuration); a view link shows them read-only', async () => {
    // Not settled: what this test looks at is waited for one by one (a full settle of six layers, three of
    // them failing, took over 60 s in CI with another browser test beside it).
    await openGlobe(page, { reload: true, settle: false });
    await page.waitForFunction(() => document.querySelectorAll('#context-layers .vt-context-item').length === 6, null, { timeout: 90_000 });
    const names = await page.$$eval('#context-layers .vt-context-name span', (e) => e.map((x) => x.textContent));
    expect(names).toEqual(['parcels', 'Magenta tiles', 'Nowhere tiles', 'Missing file', 'Not GeoJSON', 'No city']);
    expect(await page.isChecked('#context-layers .vt-context-item:nth-child(2) .vt-context-visible')).toBe(false);
    await page.waitForFunction(() => window.__vantage.globe.viewer.dataSources.length === 1 && window.__vantage.globe.viewer.dataSources.get(0).entities.values.length === 1, null, { timeout: 90_000 });
    // A view link's guest (no login: the share-link header is the only credential) sees the layers, the
    // uploaded file included, and may hide one for themselves; nothing is saved.
    const link = (await api('POST', `/api/workspaces/${W}/links`, { scope: 'view' })).body.token;
    const guestCtx = await browser.newContext({ viewport: { width: 1000, height: 700 } });
    const guest = await guestCtx.newPage();
    guest.on('pageerror', (e) => pageErrors.push(e.message));
    await guest.goto(`${server.url}/#share=${link}&view=globe`, { waitUntil: 'domcontentloaded', timeout: 60_000 });
    await guest.waitForSelector('#context-layers .vt-context-item', { timeout: 60_000 });
    await guest.waitForFunction(() => window.__vantage.globe.viewer.dataSources.length === 1 && window.__vantage.globe.viewer.dataSources.get(0).entities.values.length === 1, null, { timeout: 90_000 });
    expect(await guest.isVisible('#context-add-form')).toBe(false);
    expect(await guest.isVisible('#context-readonly')).toBe(true);
    expect(await guest.$$eval('.vt-context-remove', (e) => e.length)).toBe(0);
    const version = (await api('GET', `/api/workspaces/${W}`)).body.version;
    await guest.uncheck('#context-layers .vt-context-item:nth-child(1) .vt-context-visible');
    await guest.waitForFunction(() => window.__vantage.globe.viewer.dataSources.get(0).show === false);
    expect((await api('GET', `/api/workspaces/${W}`)).body.version).toBe(version);
    await guestCtx.close();

    // Removing the uploaded layer deletes its file on the server.
    await page.click('#context-layers .vt-context-item:nth-child(1) .vt-context-remove');
    await page.waitForFunction(() => document.querySelectorAll('#context-layers .vt-context-item').length === 5, null, { timeout: 90_000 });
    await page.waitForFunction(() => window.__vantage.globe.viewer.dataSources.length === 0, null, { timeout: 90_000 });
    await expect.poll(async () => (await api('GET', `/api/workspaces/${W}/context-files`)).body.files, { timeout: 30_000 }).toEqual([]);
    expect(pageErrors).toEqual([]);
  }, 300_000); // two fresh globe pages (owner, guest): ~45 s on an idle machine, much more while others run tests
});
