/**
 * The phone viewer (/thin) against the real server's panorama API, in Debian's Chromium on a 390 × 844 touch
 * viewport: it opens on the first viewpoint and shows a panorama (the time from navigation is printed; the
 * 2 s figure is the bench's), turns by drag, picks by tap (the point lies on the tap's ray), walks forward and
 * jumps by the map, reopens a copied link, never asks for point payloads, refuses a private dataset to an
 * anonymous caller, and draws a workspace's annotations where they are. Screenshots go to .tmp/playwright/.
 */
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import type { Browser, BrowserContext, Page } from 'playwright-core';
import { countNonBackground, decodePng, launchChromium } from './support/launch.ts';
import { REPO, apiRequest, buildWebIfStale, startServer, vantage } from './support/fixture.ts';

type V3 = [number, number, number];
type Thin = {
  ready: Promise<void>; view(): { position: V3 | null; heading: number; pitch: number; fov: number };
  panoramaUrl(): string | null; imageUrl(): string | null; shownSize(): [number, number] | null; lastPick(): any;
  loadedImages(): number; pointPayloadRequests(): number; firstImageMs(): number | null; error(): string | null;
  viewpoints(): { bounds: number[]; viewpoints: { position: V3 }[] } | null; mapPixel(p: V3): [number, number] | null;
  project(p: V3): [number, number, number]; goTo(p: V3, heading?: number): Promise<{ ms: number }>;
  datasets(): string[]; pixelAt(x: number, y: number): { u: number; v: number; x: number; y: number } | null; setLook(l: { heading?: number; pitch?: number; fov?: number }): void;
};
declare const window: { __vantage: { thin: Thin } };

const BG: [number, number, number] = [0x16, 0x18, 0x1d]; // the page's clear colour (display.ts)
const SHOTS = path.join(REPO, '.tmp/playwright');
const VIEWPORT = { width: 390, height: 844 };

let tmp: string, server: Awaited<ReturnType<typeof startServer>>, browser: Browser;
let phone: BrowserContext, page: Page;
let token: string, W: string;
/** The dataset's viewpoints as the API gives them, and the one nearest its middle. */
let vps: { bounds: number[]; viewpoints: { position: V3 }[] }, centre: V3;
const ANN = 'Mast <b>1</b>';
let annAt: V3;
const requested: string[] = [];
/** Uncaught errors of every page (a superseded move, a refused walk: none may escape). */
const pageErrors: string[] = [];

/** Calls `f` on the page's test hook (its source is sent: it may use nothing from here). */
const hook = <T>(p: Page, f: (t: Thin) => T | Promise<T>) => p.evaluate(`(${f.toString()})(window.__vantage.thin)`) as Promise<T>;

async function newPhone(): Promise<BrowserContext> {
  const ctx = await browser.newContext({ viewport: VIEWPORT, hasTouch: true, isMobile: true, deviceScaleFactor: 1 });
  ctx.on('request', (r) => requested.push(r.url()));
  ctx.on('page', (p) => p.on('pageerror', (e) => pageErrors.push(e.message)));
  ctx.on('response', (r) => { if (r.status() >= 400) console.error(`[thin] HTTP ${r.status()} ${r.url()}`); });
  return ctx;
}

/** Opens a /thin link; resolves once the first image is on screen (or the page says why not). */
async function openThin(p: Page, hash: string): Promise<number> {
  await p.goto('about:blank'); // a fresh page (a hash change alone would keep the old one until it reloads)
  await p.goto(`${server.url}/thin${hash}`);
  await p.waitForFunction(() => window.__vantage?.thin && (window.__vantage.thin.loadedImages() > 0 || window.__vantage.thin.error()), null, { timeout: 60_000 });
  expect(await hook(p, (t) => t.error())).toBeNull();
  return (await hook(p, (t) => t.firstImageMs()))!;
}

/** Until the panorama sized to the screen is shown (after the small first one). */
const full = (p: Page) => p.waitForFunction(() => (window.__vantage.thin.shownSize()?.[0] ?? 0) > 1024, null, { timeout: 60_000, polling: 100 });

async function shot(p: Page, name: string) {
  return decodePng(await p.screenshot({ path: path.join(SHOTS, name) }));
}

/** The screen pixel nearest `near` whose 7 × 7 neighbourhood is all drawn (no background), or null. */
function pointPixel(img: { width: number; height: number; data: Uint8Array }, near: [number, number]): [number, number] | null {
  const bg = (x: number, y: number) => {
    const o = (y * img.width + x) * 4;
    return Math.abs(img.data[o] - BG[0]) <= 12 && Math.abs(img.data[o + 1] - BG[1]) <= 12 && Math.abs(img.data[o + 2] - BG[2]) <= 12;
  };
  let best: [number, number] | null = null, bd = Infinity;
  // the middle band of the screen: clear of the map and buttons at the bottom and the status line at the top
  for (let y = 60; y < img.height - 160; y += 2) for (let x = 10; x < img.width - 10; x += 2) {
    const d = Math.hypot(x - near[0], y - near[1]);
    if (d >= bd) continue;
    let ok = true;
    for (let j = -3; j <= 3 && ok; j++) for (let i = -3; i <= 3 && ok; i++) if (bg(x + i, y + j)) ok = false;
    if (ok) { bd = d; best = [x, y]; }
  }
  return best;
}

const meanDiff = (a: Uint8Array, b: Uint8Array) => { let s = 0; for (let i = 0; i < a.length; i += 4) s += Math.abs(a[i] - b[i]) + Math.abs(a[i + 1] - b[i + 1]) + Math.abs(a[i + 2] - b[i + 2]); return s / (a.length / 4) / 3; };

async function drag(ctx: BrowserContext, p: Page, from: [number, number], to: [number, number]): Promise<void> {
  const cdp = await ctx.newCDPSession(p);
  const touch = (type: string, pts: [number, number][]) => cdp.send('Input.dispatchTouchEvent', { type: type as 'touchStart', touchPoints: pts.map(([x, y], id) => ({ x, y, id })) });
  await touch('touchStart', [from]);
  for (let i = 1; i <= 10; i++) await touch('touchMove', [[from[0] + ((to[0] - from[0]) * i) / 10, from[1] + ((to[1] - from[1]) * i) / 10]]);
  await touch('touchEnd', []);
  await cdp.detach();
}

beforeAll(async () => {
  fs.mkdirSync(SHOTS, { recursive: true });
  buildWebIfStale();
  tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-thin-'));
  const store = path.join(tmp, 'store');
  for (const [name, points, seed] of [['site', '200000', '3'], ['secret', '30000', '4']] as const) {
    const scene = path.join(tmp, `${name}.laz`);
    vantage(['generate', '--points', points, '--seed', seed, '--out', scene]);
    vantage(['ingest', scene, '--into', store, '--dataset', name, '--workers', '1']);
  }
  server = await startServer(store);
  const u = await server.access.users.create({ username: 'tess', password: 'tess password 42', displayName: 'Tess' });
  token = (await server.access.users.createToken(u.id, 'test')).token;
  await server.access.datasets.set('site', { public: true });
  await server.access.datasets.set('secret', { owner: u.id, public: false });
  const got = await apiRequest(server.url, token, 'GET', '/api/panoramas/viewpoints?datasets=site');
  expect(got.status).toBe(200);
  vps = got.body;
  expect(vps.viewpoints.length).toBeGreaterThan(3);
  const [x0, y0, x1, y1] = vps.bounds, mx = (x0 + x1) / 2, my = (y0 + y1) / 2;
  centre = vps.viewpoints.reduce((a, b) => (Math.hypot(b.position[0] - mx, b.position[1] - my) < Math.hypot(a.position[0] - mx, a.position[1] - my) ? b : a)).position;
  W = (await apiRequest(server.url, token, 'POST', '/api/workspaces', { name: 'Walk', datasets: ['site'] })).body.id;
  annAt = [centre[0], centre[1] + 12, centre[2]]; // 12 m north of the middle viewpoint, at eye height
  expect((await apiRequest(server.url, token, 'POST', `/api/workspaces/${W}/elements`, { kind: 'annotation', data: { title: ANN, text: 'check', target: { type: 'point', position: annAt } } })).status).toBe(201);
  browser = await launchChromium();
  phone = await newPhone();
  page = await phone.newPage();
  page.on('console', (m) => { if (m.type() === 'error') console.error('[browser error]', m.text()); });
}, 180_000);

afterAll(async () => {
  await browser?.close();
  await server?.close();
  if (tmp) fs.rmSync(tmp, { recursive: true, force: true });
});

describe('phone viewer (/thin)', () => {
  it('opens on the first viewpoint and shows a panorama, then one sized to the screen', async () => {
    const ms = await openThin(page, '#ds=site');
    console.log(`[thin] first image on screen ${ms.toFixed(0)} ms after navigation (390 × 844, loopback, machine under load); the page's script began at ${(await page.evaluate('window.__vantage.thin.scriptStartMs()') as number).toFixed(0)} ms`);
    console.log('[thin] requests (start, duration ms):', (await page.evaluate(() => performance.getEntriesByType('resource')
      .map((e) => `${new URL(e.name).pathname.replace(/^\/api\/panoramas\/v\/.*\./, '/api/panoramas/v/….')}${new URL(e.name).searchParams.get('width') ?? ''} ${e.startTime.toFixed(0)}+${e.duration.toFixed(0)}`))).join('; '));
    const v = await hook(page, (t) => t.view());
    expect(v.position).toEqual(vps.viewpoints[0].position);
    const url = new URL((await hook(page, (t) => t.panoramaUrl()))!);
    expect(url.pathname).toBe('/api/panoramas');
    expect(url.searchParams.get('projection')).toBe('equirect');
    expect(url.searchParams.get('datasets')).toBe('site');
    await full(page);
    const fullMs = await page.evaluate(() => performance.now());
    console.log(`[thin] screen-sized panorama ${JSON.stringify(await hook(page, (t) => t.shownSize()))} by ${fullMs.toFixed(0)} ms`);
    // the screen-sized one: 2π · focal length in pixels (fov 70°, 844 px tall), in steps of 512, at most 4096
    const want = Math.min(4096, Math.ceil((2 * Math.PI * (VIEWPORT.height / 2 / Math.tan((35 * Math.PI) / 180))) / 512) * 512);
    expect(await hook(page, (t) => t.shownSize())).toEqual([want, want / 2]);
    expect(await hook(page, (t) => t.loadedImages())).toBeGreaterThanOrEqual(2);
    // the image is the server's content-addressed one, and it covers the screen (points below and around)
    expect(await hook(page, (t) => t.imageUrl())).toMatch(/\/api\/panoramas\/v\/[0-9a-f]+\.jpg$/);
    const img = await shot(page, 'thin-open.png');
    expect(countNonBackground(img.data, BG)).toBeGreaterThan(0.2 * img.width * img.height);
    // once more in a fresh page, browser and server warm (the panoramas are cached on both sides)
    const again = await phone.newPage();
    try {
      console.log(`[thin] reopened warm: first image ${(await openThin(again, '#ds=site')).toFixed(0)} ms after navigation`);
    } finally { await again.close(); }
    // the address says where the user stands
    await page.waitForFunction(() => location.hash.includes('pos='));
    expect(new URLSearchParams(new URL(page.url()).hash.slice(1)).get('pos')).toBe(vps.viewpoints[0].position.map((x) => x.toFixed(2)).join(','));
  });

  it('a drag turns the view: the heading changes by the drag over the focal length, and so does the picture', async () => {
    await openThin(page, `#ds=site&pos=${centre.join(',')}&heading=0&pitch=-10&fov=80`);
    await full(page);
    const v0 = await hook(page, (t) => t.view());
    expect(v0.position).toEqual(centre);
    expect([v0.heading, v0.pitch, v0.fov]).toEqual([0, -10, 80]);
    const a = await shot(page, 'thin-turn-0.png');
    await drag(phone, page, [300, 400], [100, 400]);
    await page.waitForFunction(() => window.__vantage.thin.view().heading !== 0);
    const v1 = await hook(page, (t) => t.view());
    const focal = VIEWPORT.height / 2 / Math.tan((40 * Math.PI) / 180);
    // 200 px to the left turns right (the picture follows the finger) by 200 / focal radians
    expect(v1.heading).toBeCloseTo(((200 / focal) * 180) / Math.PI, 0);
    expect(v1.pitch).toBeCloseTo(-10, 5);
    await page.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
    const b = await shot(page, 'thin-turn-1.png');
    expect(meanDiff(a.data, b.data)).toBeGreaterThan(3);
    // the image was turned on the client: the same panorama, no new request
    expect(await hook(page, (t) => t.loadedImages())).toBe(2);
  });

  it('the picture on screen is the panorama where projection.ts puts each pixel\'s ray', async () => {
    await openThin(page, `#ds=site&pos=${centre.join(',')}&heading=57&pitch=-15&fov=70`);
    await full(page);
    await page.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
    const img = await shot(page, 'thin-rule.png');
    const pts: [number, number][] = [];
    for (let y = 90; y <= 660; y += 30) for (let x = 15; x <= 375; x += 30) pts.push([x, y]);
    // the panorama's own pixels at the panorama pixel each screen pixel's ray falls on (the hook's pixelAt:
    // camera.ts's ray, projection.ts's projectPoint), and at a heading 5° off for comparison
    const got = await page.evaluate(async (q) => {
      const t = window.__vantage.thin;
      const bmp = await createImageBitmap(await (await fetch(t.imageUrl()!)).blob());
      const c = new OffscreenCanvas(bmp.width, bmp.height), g = c.getContext('2d')!;
      g.drawImage(bmp, 0, 0);
      const px = g.getImageData(0, 0, bmp.width, bmp.height).data;
      const texel = (u: number, v: number, c: number) => px[(Math.min(bmp.height - 1, Math.max(0, v)) * bmp.width + (((u % bmp.width) + bmp.width) % bmp.width)) * 4 + c];
      // bilinear between texel centres, as the GPU samples (at the screen pixel's centre)
      const at = (fx: number, fy: number) => {
        const x0 = Math.floor(fx - 0.5), y0 = Math.floor(fy - 0.5), ax = fx - 0.5 - x0, ay = fy - 0.5 - y0;
        return [0, 1, 2].map((c) => (texel(x0, y0, c) * (1 - ax) + texel(x0 + 1, y0, c) * ax) * (1 - ay) + (texel(x0, y0 + 1, c) * (1 - ax) + texel(x0 + 1, y0 + 1, c) * ax) * ay);
      };
      const off = (5 / 360) * bmp.width;
      return q.map(([x, y]) => { const p = t.pixelAt(x + 0.5, y + 0.5)!; return { right: at(p.x, p.y), wrong: at(p.x + off, p.y) }; });
    }, pts);
    // mean |Δ| over the samples where points are drawn (the sky is the same colour whatever the rule)
    const drawn = pts.map(([x, y], i) => ({ o: (y * img.width + x) * 4, i })).filter(({ o }) => [0, 1, 2].some((c) => Math.abs(img.data[o + c] - BG[c]) > 12));
    expect(drawn.length).toBeGreaterThan(pts.length / 4);
    const diff = (k: 'right' | 'wrong') => drawn.reduce((s, { o, i }) => s + [0, 1, 2].reduce((t, c) => t + Math.abs(img.data[o + c] - got[i][k][c]), 0) / 3, 0) / drawn.length;
    const right = diff('right'), wrong = diff('wrong');
    console.log(`[thin] screen vs panorama pixel by the rule: mean |Δ| ${right.toFixed(1)} (5° off: ${wrong.toFixed(1)}) over ${drawn.length} drawn of ${pts.length} sampled pixels`);
    // the same decoded JPEG sampled the GPU's way: 0.4 levels measured (float precision of the shader, mip
    // blending); a rule 5° off lands on other splats (36 levels)
    expect(right).toBeLessThan(3);
    expect(wrong).toBeGreaterThan(15);
  });

  it('pinch and wheel zoom within 20–100°; the device\'s orientation steers once Motion is on', async () => {
    await openThin(page, `#ds=site&pos=${centre.join(',')}&heading=40&pitch=0&fov=70`);
    const cdp = await phone.newCDPSession(page);
    const touch = (type: string, pts: [number, number][]) => cdp.send('Input.dispatchTouchEvent', { type: type as 'touchStart', touchPoints: pts.map(([x, y], id) => ({ x, y, id })) });
    // fingers apart: 90 px → 250 px narrows the field of view by that ratio
    await touch('touchStart', [[150, 400], [240, 400]]);
    for (let i = 1; i <= 8; i++) await touch('touchMove', [[150 - i * 10, 400], [240 + i * 10, 400]]);
    await touch('touchEnd', []);
    await cdp.detach();
    const f1 = (await hook(page, (t) => t.view())).fov;
    expect(f1).toBeCloseTo(70 * (90 / 250), 0);
    expect(f1).toBeGreaterThanOrEqual(20);
    expect((await hook(page, (t) => t.view())).heading).toBe(40); // a pinch does not turn
    await page.mouse.move(195, 400);
    for (let i = 0; i < 10; i++) await page.mouse.wheel(0, 400);
    await page.waitForFunction(() => window.__vantage.thin.view().fov === 100);
    // Motion: the phone's orientation from now on, relative to the heading the user had
    await page.tap('#thin-motion');
    await page.waitForFunction(() => document.querySelector('#thin-motion')!.getAttribute('aria-pressed') === 'true');
    const orient = (alpha: number, beta: number, gamma: number) => page.evaluate(([a, b, g]) => self.dispatchEvent(new DeviceOrientationEvent('deviceorientation', { alpha: a, beta: b, gamma: g })), [alpha, beta, gamma]);
    await orient(0, 90, 0); // upright, facing the reference
    let v = await hook(page, (t) => t.view());
    expect(v.heading).toBeCloseTo(40, 6);
    expect(v.pitch).toBeCloseTo(0, 6);
    await orient(330, 100, 0); // turned 30° clockwise (alpha counts the other way), tilted back 10°: looks 10° up
    v = await hook(page, (t) => t.view());
    expect(v.heading).toBeCloseTo(70, 6);
    expect(v.pitch).toBeCloseTo(10, 6);
    await page.tap('#thin-motion');
    await orient(0, 90, 0);
    expect((await hook(page, (t) => t.view())).heading).toBeCloseTo(70, 6); // off: ignored
    // keys (a desktop browser): arrows turn by 5°
    await page.keyboard.press('ArrowRight');
    await page.keyboard.press('ArrowUp');
    v = await hook(page, (t) => t.view());
    expect([v.heading, v.pitch]).toEqual([expect.closeTo(75, 6), expect.closeTo(15, 6)]);
  });

  it('a tap picks the point under the finger and shows its attributes', async () => {
    await openThin(page, `#ds=site&pos=${centre.join(',')}&heading=30&pitch=-20&fov=70`);
    await full(page);
    // a pixel of a drawn point (its 7 × 7 neighbourhood away from the background), nearest the middle of the lower half
    const img = await shot(page, 'thin-pick-before.png');
    const at = pointPixel(img, [195, 560]);
    expect(at).not.toBeNull();
    await page.touchscreen.tap(...at!);
    await page.waitForSelector('#thin-sheet:not([hidden])', { timeout: 30_000 });
    const picked = await hook(page, (t) => t.lastPick());
    expect(picked).toBeTruthy();
    expect(picked.dataset).toBe('site');
    const sheet = await page.textContent('#thin-sheet');
    expect(sheet).toContain('classification');
    expect(sheet).toContain(picked.position.map((x: number) => x.toFixed(3)).join(', '));
    // the point is on the tap's ray: it projects back (projection.ts, the panorama on screen) onto the tapped pixel, within its splat
    const [x, y, z] = await page.evaluate((q) => window.__vantage.thin.project(q as V3), picked.position);
    expect(z).toBe(0);
    expect(Math.hypot(x - at![0], y - at![1])).toBeLessThan(24);
    expect(picked.distance).toBeCloseTo(Math.hypot(...picked.position.map((q: number, i: number) => q - centre[i])), 2);
    await shot(page, 'thin-pick.png');
    await page.tap('#thin-sheet-close');
    expect(await page.isHidden('#thin-sheet')).toBe(true);
  });

  it('walk forward renders a new position a step along the heading; the old image stays until the new one is there; a map dot jumps', async () => {
    await openThin(page, `#ds=site&pos=${centre.join(',')}&heading=90&pitch=0&fov=70`);
    await full(page);
    const n0 = await hook(page, (t) => t.loadedImages());
    await page.tap('#thin-walk');
    // straight after the press, the old panorama is still on screen (no black frame while the new one loads)
    const during = await shot(page, 'thin-walk-during.png');
    expect(countNonBackground(during.data, BG)).toBeGreaterThan(0.2 * during.width * during.height);
    await page.waitForFunction((n) => window.__vantage.thin.loadedImages() >= n + 2, n0, { timeout: 60_000 });
    const v = await hook(page, (t) => t.view());
    // heading 90: east, the same north
    expect(v.position![0]).toBeGreaterThan(centre[0] + 0.5);
    expect(v.position![1]).toBeCloseTo(centre[1], 1);
    const url = new URL((await hook(page, (t) => t.panoramaUrl()))!);
    expect(url.searchParams.get('position')).toBe(v.position!.map((q) => String(Math.round(q * 1000) / 1000)).join(','));
    // the map: tap another viewpoint's dot, go there
    const target = vps.viewpoints[vps.viewpoints.length - 1].position;
    const [mx, my] = (await page.evaluate((q) => window.__vantage.thin.mapPixel(q as V3), target))!;
    const b = (await (await page.$('#thin-map'))!.boundingBox())!;
    await page.touchscreen.tap(b.x + mx, b.y + my);
    await page.waitForFunction((p) => JSON.stringify(window.__vantage.thin.view().position) === JSON.stringify(p), target, { timeout: 30_000 });
    // the hook's goTo: resolves with the full panorama of the new place on screen
    const r = await hook(page, (t) => t.goTo(t.viewpoints()!.viewpoints[1].position, 180));
    console.log(`[thin] goTo: full panorama of a new viewpoint on screen in ${r.ms.toFixed(0)} ms`);
    expect(r.ms).toBeGreaterThan(0);
    expect((await hook(page, (t) => t.shownSize()))![0]).toBeGreaterThan(1024);
    expect(await hook(page, (t) => t.view().heading)).toBe(180);
  });

  it('walking out of the data says so; the view and the buttons stay', async () => {
    // the first viewpoint is at the grid's corner: walk away from the data's middle
    const [x0, y0, x1, y1] = vps.bounds, start = vps.viewpoints[0].position;
    const away = (Math.atan2(start[0] - (x0 + x1) / 2, start[1] - (y0 + y1) / 2) * 180) / Math.PI;
    await openThin(page, `#ds=site&pos=${start.join(',')}&heading=${((away + 360) % 360).toFixed(1)}&pitch=0&fov=70`);
    for (let i = 0; i < 40 && !(await hook(page, (t) => t.error())); i++) {
      await page.tap('#thin-walk');
      await page.waitForFunction(() => !(document.querySelector('#thin-walk') as HTMLButtonElement).disabled, null, { timeout: 60_000 });
    }
    expect(await page.textContent('#thin-message')).toMatch(/^No data ahead to walk to/);
    expect(await hook(page, (t) => t.loadedImages())).toBeGreaterThan(0);
    expect(await page.isEnabled('#thin-walk')).toBe(true);
    // the user stays where the last step took them, with its panorama on screen
    const v = await hook(page, (t) => t.view());
    expect(new URL((await hook(page, (t) => t.panoramaUrl()))!).searchParams.get('position')).toBe(v.position!.map((q) => String(Math.round(q * 1000) / 1000)).join(','));
    await shot(page, 'thin-walk-out.png');
  });

  it('a copied link reopens the same view', async () => {
    await openThin(page, `#ds=site&pos=${centre.join(',')}&heading=10&pitch=0&fov=70`);
    await hook(page, (t) => t.setLook({ heading: 123.4, pitch: -12.3, fov: 55 }));
    await page.waitForFunction(() => location.hash.includes('heading=123.4'));
    const link = page.url();
    expect(link).toContain('pitch=-12.3');
    expect(link).toContain('fov=55.0');
    const before = await hook(page, (t) => t.view());
    const p = await phone.newPage();
    try {
      await p.goto(link);
      await p.waitForFunction(() => window.__vantage?.thin && (window.__vantage.thin.loadedImages() > 0 || window.__vantage.thin.error()), null, { timeout: 60_000 });
      const after = await hook(p, (t) => t.view());
      expect(after.position!.map((x) => x.toFixed(2))).toEqual(before.position!.map((x) => x.toFixed(2)));
      expect([after.heading, after.pitch, after.fov]).toEqual([before.heading, before.pitch, before.fov].map((x) => Number(x.toFixed(1))));
      // another link pasted into the same tab (only the hash changes) opens that view
      const other = vps.viewpoints[1].position;
      await p.evaluate((h) => { location.hash = h; }, `#ds=site&pos=${other.join(',')}&heading=5`);
      await p.waitForFunction((q) => JSON.stringify(window.__vantage?.thin?.view().position) === JSON.stringify(q) && window.__vantage.thin.loadedImages() > 0, other, { timeout: 60_000 });
      expect((await hook(p, (t) => t.view())).heading).toBe(5);
    } finally { await p.close(); }
  });

  it('bad link parameters are named on the page, which goes on', async () => {
    // a position of two numbers: left out (the first viewpoint instead), and said so
    await page.goto('about:blank');
    await page.goto(`${server.url}/thin#ds=site&pos=1,2&heading=abc`);
    await page.waitForFunction(() => window.__vantage?.thin?.error(), null, { timeout: 60_000 });
    expect(await page.textContent('#thin-message')).toBe('Left out of the address: pos: expected three numbers x,y,z; heading: expected a number of degrees');
    expect(await hook(page, (t) => t.view().position)).toEqual(vps.viewpoints[0].position);
    expect(await hook(page, (t) => t.loadedImages())).toBeGreaterThan(0);
    await page.tap('#thin-message');
    expect(await page.isHidden('#thin-message')).toBe(true);
    // a style the server does not know: its 400 message, nothing drawn, the buttons there
    await page.goto('about:blank');
    await page.goto(`${server.url}/thin#ds=site&style=sparkle`);
    await page.waitForFunction(() => window.__vantage?.thin?.error(), null, { timeout: 60_000 });
    expect(await page.textContent('#thin-message')).toMatch(/^Panorama: .*style/);
    expect(await page.textContent('#thin-message')).not.toMatch(/ at .*\.ts/); // no stack
    expect(await page.isVisible('#thin-walk')).toBe(true);
  });

  it('a private dataset\'s panorama is refused to an anonymous caller: the page says so and stays usable; the API answers 404', async () => {
    const p = await phone.newPage();
    try {
      await p.goto(`${server.url}/thin#ds=secret`);
      await p.waitForFunction(() => window.__vantage?.thin?.error(), null, { timeout: 30_000 });
      expect(await p.textContent('#thin-message')).toMatch(/no such dataset/i);
      expect(await hook(p, (t) => t.loadedImages())).toBe(0);
      expect(await p.isVisible('#thin-walk')).toBe(true);
      const res = await p.request.get(`${server.url}/api/panoramas?datasets=secret&position=${centre.join(',')}&width=256&height=128`, { maxRedirects: 0 });
      expect(res.status()).toBe(404);
      expect((await res.json()).error.code).toBe('dataset_not_found');
      // its owner gets it
      expect((await apiRequest(server.url, token, 'GET', '/api/panoramas/viewpoints?datasets=secret')).status).toBe(200);
    } finally { await p.close(); }
  });

  it('a workspace\'s annotations are drawn at their places, as text', async () => {
    const ctx = await newPhone();
    try {
      expect((await ctx.request.post(`${server.url}/api/auth/login`, { data: { username: 'tess', password: 'tess password 42' } })).status()).toBe(200);
      const p = await ctx.newPage();
      await openThin(p, `#ws=${W}&pos=${centre.join(',')}&heading=0&pitch=0&fov=70`);
      expect(await hook(p, (t) => t.datasets())).toEqual(['site']);
      const label = await p.waitForSelector('.annotation', { timeout: 30_000 });
      expect(await label.evaluate((e) => e.querySelector('b')!.textContent)).toBe(ANN);
      expect(await label.evaluate((e) => e.querySelector('b')!.children.length)).toBe(0);
      // 12 m due north at eye height, looking north: the middle of the screen
      const at = await p.evaluate((a) => window.__vantage.thin.project(a as V3), annAt);
      expect(at[2]).toBe(0);
      expect(Math.abs(at[0] - VIEWPORT.width / 2)).toBeLessThan(1);
      expect(Math.abs(at[1] - VIEWPORT.height / 2)).toBeLessThan(1);
      const r = await label.boundingBox();
      expect(Math.abs(r!.x - (at[0] + 8))).toBeLessThan(2); // .annotation's margin: 8 px right of its anchor
      await shot(p, 'thin-annotations.png');
      // turned away, it goes
      await hook(p, (t) => t.setLook({ heading: 180 }));
      await p.waitForFunction(() => (document.querySelector('.annotation') as HTMLElement).style.display === 'none');
    } finally { await ctx.close(); }
  });

  it('a share link opens its workspace without signing in: the private dataset\'s panorama and the annotations, the link kept in the address', async () => {
    const W2 = (await apiRequest(server.url, token, 'POST', '/api/workspaces', { name: 'Secret walk', datasets: ['secret'] })).body.id;
    const sv = (await apiRequest(server.url, token, 'GET', '/api/panoramas/viewpoints?datasets=secret')).body.viewpoints[0].position as V3;
    const at: V3 = [sv[0] + 10, sv[1], sv[2]];
    expect((await apiRequest(server.url, token, 'POST', `/api/workspaces/${W2}/elements`, { kind: 'annotation', data: { title: 'Shared note', text: '', target: { type: 'point', position: at } } })).status).toBe(201);
    const link = (await apiRequest(server.url, token, 'POST', `/api/workspaces/${W2}/links`, { scope: 'view' })).body.token as string;
    const ctx = await newPhone();
    try {
      const p = await ctx.newPage();
      await openThin(p, `#share=${link}&heading=90&pitch=0`);
      expect(await hook(p, (t) => t.datasets())).toEqual(['secret']);
      await p.waitForSelector('.annotation:has-text("Shared note")', { timeout: 30_000 });
      const img = await shot(p, 'thin-share.png');
      expect(countNonBackground(img.data, BG)).toBeGreaterThan(0.1 * img.width * img.height);
      await p.waitForFunction(() => location.hash.includes('pos='));
      expect(p.url()).toContain(`share=${link}`);
      expect(p.url()).not.toContain('ws=');
    } finally { await ctx.close(); }
  });

  it('the main viewer\'s Panorama link (top bar) opens /thin where its camera is, looking the same way, in its style', async () => {
    // a desktop context of its own: the main viewer loads point payloads, which the phone contexts must not see
    const ctx = await browser.newContext({ viewport: { width: 1100, height: 700 } });
    try {
      const p = await ctx.newPage();
      const off = Math.min(20, (vps.bounds[2] - vps.bounds[0]) / 6);
      // south-west of the middle viewpoint, a little higher, looking at it: compass heading 45°
      const eye: V3 = [centre[0] - off, centre[1] - off, centre[2] + 2];
      await p.goto(`${server.url}/#ds=site&style=elevation&ramp=turbo&cam=${[...eye, ...centre].join(',')}`);
      await p.evaluate('window.__vantage.ready');
      const href = () => p.getAttribute('#nav-panorama', 'href').then((h) => new URLSearchParams(h!.replace(/^\/thin#/, '')));
      const at = (pos: string) => p.waitForFunction((x) => document.querySelector('#nav-panorama')?.getAttribute('href')?.includes(`&pos=${x}&`), pos, { timeout: 30_000 });
      await at(eye.map((x) => x.toFixed(2)).join(','));
      let q = await href();
      expect((await p.getAttribute('#nav-panorama', 'href'))!.startsWith('/thin#ds=site&pos=')).toBe(true);
      expect(Number(q.get('heading'))).toBeCloseTo(45, 1);
      expect([q.get('style'), q.get('ramp')]).toEqual(['elevation', 'turbo']);
      // it follows the camera: due south of the viewpoint, looking north
      const south: V3 = [centre[0], centre[1] - off, centre[2]];
      await p.evaluate(`window.__vantage.camera.set(${JSON.stringify(south)}, ${JSON.stringify(centre)})`);
      await at(south.map((x) => x.toFixed(2)).join(','));
      q = await href();
      expect(Number(q.get('heading'))).toBe(0);
      await p.click('#nav-panorama');
      await p.waitForFunction(() => window.__vantage?.thin && (window.__vantage.thin.loadedImages() > 0 || window.__vantage.thin.error()), null, { timeout: 60_000 });
      expect(await hook(p, (t) => t.error())).toBeNull();
      const v = await hook(p, (t) => t.view());
      expect(v.position!.map((x) => x.toFixed(2))).toEqual(south.map((x) => x.toFixed(2)));
      expect(v.heading).toBe(0);
      expect(new URL((await hook(p, (t) => t.panoramaUrl()))!).searchParams.get('ramp')).toBe('turbo');
    } finally { await ctx.close(); }
  }, 90_000);

  it('never asks for a point payload; no page error escaped', async () => {
    expect(pageErrors).toEqual([]);
    expect(await hook(page, (t) => t.pointPayloadRequests())).toBe(0);
    expect(requested.length).toBeGreaterThan(10);
    expect(requested.filter((u) => new URL(u).pathname.includes('/nodes/'))).toEqual([]);
  });
});
