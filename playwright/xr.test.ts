/**
 * The WebXR headset viewer (/xr) against the real server's panorama API, in Debian's Chromium with an
 * emulated headset (iwer's Meta Quest 3, stereo, injected before the page's scripts): enter VR, each eye shows
 * its own half of the ODS image (left eye the top half, right eye the bottom, read back per eye viewport and
 * compared with the image the API serves, decoded in the page), a controller select picks the point under its
 * ray through the server's id buffer, a squeeze teleports to the next viewpoint and its panorama streams in.
 * Without an XR runtime the page says so and opens the phone viewer with the same hash.
 */
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import type { Browser, BrowserContext, Page } from 'playwright-core';
import { launchChromium } from './support/launch.ts';
import { REPO, apiRequest, buildWebIfStale, startServer, vantage } from './support/fixture.ts';
import { directionOf, directionToPixel, projectPoint, wrapDegrees, type PanoramaView } from '@vantage/panorama/projection';

type V3 = [number, number, number];
type Samples = { left: V3[]; right: V3[]; leftDirs: [number, number][]; rightDirs: [number, number][]; panorama: string | null };
type Xr = {
  ready: Promise<void>; supported(): boolean; session(): boolean; eyeSamples(): Samples | null; lastPick(): any;
  viewpoint(): V3 | null; path(): 'layer' | 'spheres' | null; panoramaUrl(): string | null; loadedPanoramas(): number;
  error(): string | null; heading(): number; panel(): string[] | null;
};
type Iwer = { controllers: Record<'left' | 'right', { quaternion: { set(x: number, y: number, z: number, w: number): void }; updateButtonValue(id: string, v: number): void }> };
declare const window: { __vantage: { xr: Xr }; __iwer: Iwer };

const IWER = path.join(REPO, 'node_modules/iwer/build/iwer.min.js');
const HEADING = 30;
/** A small ODS pair (each eye 1024 × 512) as PNG: exact colours to compare with, and quick on SwiftShader. */
const SIZE = { width: 1024, height: 1024 };
/**
 * A wide eye distance (0.5 m, the API allows up to 1) so that near points sit visibly apart in the two halves:
 * with the default 6.4 cm the eyes differ by under a pixel at this size, and a swapped pair could not be told.
 */
const IPD = 0.5;

let tmp: string, server: Awaited<ReturnType<typeof startServer>>, browser: Browser;
let vps: { bounds: number[]; viewpoints: { position: V3 }[] }, centre: V3;

/** Calls `f` with the page's hook (an expression evaluated by the DevTools protocol: the page's CSP forbids eval). */
const hook = <T>(p: Page, f: (t: Xr) => T | Promise<T>) => p.evaluate(`(${f.toString()})(window.__vantage.xr)`) as Promise<T>;

beforeAll(async () => {
  buildWebIfStale();
  tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-xr-'));
  const store = path.join(tmp, 'store'), scene = path.join(tmp, 'site.laz');
  vantage(['generate', '--points', '150000', '--seed', '5', '--out', scene]);
  vantage(['ingest', scene, '--into', store, '--dataset', 'site', '--workers', '1']);
  server = await startServer(store);
  await server.access.datasets.set('site', { public: true });
  const res = await fetch(`${server.url}/api/panoramas/viewpoints?datasets=site`);
  expect(res.status).toBe(200);
  vps = await res.json() as typeof vps;
  expect(vps.viewpoints.length).toBeGreaterThan(3);
  const [x0, y0, x1, y1] = vps.bounds, mx = (x0 + x1) / 2, my = (y0 + y1) / 2;
  centre = vps.viewpoints.reduce((a, b) => (Math.hypot(b.position[0] - mx, b.position[1] - my) < Math.hypot(a.position[0] - mx, a.position[1] - my) ? b : a)).position;
  browser = await launchChromium();
}, 180_000);

afterAll(async () => {
  await browser?.close();
  await server?.close();
  if (tmp) fs.rmSync(tmp, { recursive: true, force: true });
});

function watch(p: Page): void {
  p.on('pageerror', (e) => console.error('[pageerror]', e.message));
  p.on('console', (m) => { if (m.type() === 'error') console.error('[browser error]', m.text()); });
}

/** Largest channel difference between a sample and the nearest-matching pixel of the 3 × 3 around where it should be. */
function bestDiff(sample: V3, around: V3[]): number {
  return Math.min(...around.map((c) => Math.max(Math.abs(c[0] - sample[0]), Math.abs(c[1] - sample[1]), Math.abs(c[2] - sample[2]))));
}

/**
 * How far a sample is outside the per-channel range of the 3 × 3 pixels around where it should be (0 inside):
 * a bilinearly filtered (or mipmapped) texel is a blend of its neighbours, so it lies within their range even
 * at an edge, where it can equal none of them.
 */
function rangeDiff(sample: V3, around: V3[]): number {
  let worst = 0;
  for (let c = 0; c < 3; c++) {
    const lo = Math.min(...around.map((p) => p[c])), hi = Math.max(...around.map((p) => p[c]));
    worst = Math.max(worst, lo - sample[c], sample[c] - hi);
  }
  return worst;
}

/** The 3 × 3 pixels around each (x, y) of the image at `url`, decoded in the page (the same decoder as the texture). */
function neighbourhoods(p: Page, url: string, pts: [number, number][]): Promise<V3[][]> {
  return p.evaluate(async ({ url, pts }) => {
    const bmp = await createImageBitmap(await (await fetch(url)).blob());
    const c = new OffscreenCanvas(bmp.width, bmp.height), g = c.getContext('2d')!;
    g.drawImage(bmp, 0, 0);
    const d = g.getImageData(0, 0, bmp.width, bmp.height).data;
    return pts.map(([x, y]) => {
      const out: [number, number, number][] = [];
      for (let dy = -1; dy <= 1; dy++) for (let dx = -1; dx <= 1; dx++) {
        const xx = (Math.floor(x) + dx + bmp.width) % bmp.width, yy = Math.min(bmp.height - 1, Math.max(0, Math.floor(y) + dy));
        const o = (yy * bmp.width + xx) * 4;
        out.push([d[o], d[o + 1], d[o + 2]]);
      }
      return out;
    });
  }, { url, pts });
}

/**
 * Each eye shows its own half of the ODS image at `s.panorama`: every sample is compared with the 3 × 3 pixels
 * where projection.ts (not the page) puts its direction in the eye's own half, and in the other eye's half.
 */
async function expectEyeHalves(page: Page, s: Samples, v: PanoramaView): Promise<void> {
  const url = s.panorama!;
  // where each sample should be in either half, by projection.ts's rules (not the page's)
  const at = (dirs: [number, number][], eye: 'left' | 'right') => dirs.map(([az, el]) => {
    const q = directionToPixel(v, directionOf(az, el), eye);
    return [q.x, q.y] as [number, number];
  });
  const [lTop, lBottom, rBottom, rTop] = await Promise.all([
    neighbourhoods(page, url, at(s.leftDirs, 'left')), neighbourhoods(page, url, at(s.leftDirs, 'right')),
    neighbourhoods(page, url, at(s.rightDirs, 'right')), neighbourhoods(page, url, at(s.rightDirs, 'left')),
  ]);
  const own = { left: s.left.map((c, i) => bestDiff(c, lTop[i])), right: s.right.map((c, i) => bestDiff(c, rBottom[i])) };
  const blend = { left: s.left.map((c, i) => rangeDiff(c, lTop[i])), right: s.right.map((c, i) => rangeDiff(c, rBottom[i])) };
  const cross = { left: s.left.map((c, i) => bestDiff(c, lBottom[i])), right: s.right.map((c, i) => bestDiff(c, rTop[i])) };
  const sum = (a: number[]) => a.reduce((x, y) => x + y, 0);
  console.log(`[xr] per-sample max channel difference, own half: left ${own.left.join(' ')} | right ${own.right.join(' ')}`);
  console.log(`[xr] outside the blend range of the own half: left ${blend.left.join(' ')} | right ${blend.right.join(' ')}`);
  console.log(`[xr] against the other eye's half: left ${cross.left.join(' ')} | right ${cross.right.join(' ')}`);
  // the scene is in view: some samples see points, some the sky (not one flat colour)
  expect(new Set(s.left.map((c) => c.join(','))).size).toBeGreaterThan(3);
  // Each eye shows its own half: every sample is a blend of the nine pixels around where it should be (to 8
  // levels; 23 of 25 leave room for a sample on a splat's rim, where filtering over two texture levels mixes
  // pixels farther away)...
  for (const eye of ['left', 'right'] as const) expect(blend[eye].filter((d) => d <= 8).length).toBeGreaterThanOrEqual(23);
  // ...and each eye is closer to its own half than to the other eye's (a swapped pair fails this)
  expect(sum(own.left)).toBeLessThan(sum(cross.left));
  expect(sum(own.right)).toBeLessThan(sum(cross.right));
}

const view = (): PanoramaView => ({ projection: 'ods', ...SIZE, position: centre, heading: HEADING, ipd: IPD });
const HASH = () => `#ds=site&pos=${centre.join(',')}&heading=${HEADING}&width=${SIZE.width}&height=${SIZE.height}&ipd=${IPD}&format=png`;

/**
 * iwer's UMD build (defines IWER) and a stereo Quest 3 installed before any of the page's scripts run, over
 * Chromium's own navigator.xr (which has no device). With `layers`, iwer's WebXR layers polyfill too: it
 * composites the layers into the page's canvas. (iwer 2.5 installs the polyfill's XRWebGLBinding and then its
 * own over it; the property kept here holds the first one that can make equirect layers.)
 */
function iwerScript(layers: boolean): string {
  const keep = `(() => { let kept; Object.defineProperty(window, 'XRWebGLBinding', { configurable: true, get: () => kept,
    set: (v) => { if (!(kept && 'createEquirectLayer' in kept.prototype)) kept = v; } }); })();`;
  return `${fs.readFileSync(IWER, 'utf8')}\n;${layers ? keep : ''}(() => { const d = new IWER.XRDevice(IWER.metaQuest3, { stereoEnabled: true });
    d.installRuntime({ forceInstall: true, polyfillLayers: ${layers} }); window.__iwer = d; })();`;
}

/** Opens /xr with the emulated headset, enters VR and waits for eye samples of the panorama. */
async function enterVr(page: Page): Promise<{ url: string; samples: Samples }> {
  await page.goto(`${server.url}/xr${HASH()}`);
  await page.waitForFunction(() => window.__vantage?.xr, null, { timeout: 30_000 });
  await hook(page, (t) => t.ready);
  expect(await hook(page, (t) => t.error())).toBeNull();
  expect(await hook(page, (t) => t.supported())).toBe(true);
  expect(await hook(page, (t) => t.loadedPanoramas())).toBe(1);
  const url = (await hook(page, (t) => t.panoramaUrl()))!;
  expect(url).toMatch(/\/api\/panoramas\/v\/[0-9a-f]+\.png$/);
  await page.click('#xr-enter');
  await page.waitForFunction(() => window.__vantage.xr.session(), null, { timeout: 30_000 });
  await page.waitForFunction(() => window.__vantage.xr.eyeSamples()?.panorama != null, null, { timeout: 60_000, polling: 200 });
  const samples = (await hook(page, (t) => t.eyeSamples()))!;
  expect(samples.panorama).toBe(url);
  expect(samples.left.length).toBe(25);
  return { url, samples };
}

describe('headset viewer (/xr)', () => {
  let ctx: BrowserContext, page: Page;

  beforeAll(async () => {
    ctx = await browser.newContext({ viewport: { width: 960, height: 640 }, deviceScaleFactor: 1 });
    await ctx.addInitScript({ content: iwerScript(false) });
    page = await ctx.newPage();
    watch(page);
  });
  afterAll(async () => { await ctx?.close(); });

  it('enters VR and draws the top half of the ODS image for the left eye, the bottom half for the right', async () => {
    const { samples } = await enterVr(page);
    // iwer has no WebXR layers (XRWebGLBinding without createEquirectLayer): the sphere fallback
    expect(await hook(page, (t) => t.path())).toBe('spheres');
    await expectEyeHalves(page, samples, view());
  }, 120_000);

  it('picks the point under the controller ray (select) and shows it on the panel', async () => {
    // Aim at a pixel of the left eye that is well inside drawn points (its 5 × 5 all have depth, from the
    // server's depth g-buffer), ahead and below the horizon: a pick there must name a point.
    const v = view(), W = SIZE.width, H = SIZE.height / 2;
    const q = new URLSearchParams({ datasets: 'site', position: centre.map((x) => x.toFixed(3)).join(','), heading: String(HEADING), projection: 'ods', width: String(SIZE.width), height: String(SIZE.height), ipd: String(IPD), layer: 'depth' });
    const res = await fetch(`${server.url}/api/panoramas?${q}`);
    expect(res.status).toBe(200);
    const depth = new Float32Array(await res.arrayBuffer());
    expect(depth.length).toBe(SIZE.width * SIZE.height);
    let target: [number, number] | null = null;
    for (let y = Math.round(H * 0.56); y < H * 0.7 && !target; y++) {
      for (const dx of Array.from({ length: W / 6 }, (_, k) => (k % 2 ? -1 : 1) * Math.ceil(k / 2))) {
        const x = W / 2 + dx;
        let solid = true;
        for (let j = -2; j <= 2 && solid; j++) for (let i = -2; i <= 2 && solid; i++) solid = depth[(y + j) * W + x + i] > 0;
        if (solid) { target = [x, y]; break; }
      }
    }
    expect(target).not.toBeNull();
    const [tx, ty] = target!;
    // the controller's orientation for that pixel's direction: yaw by the relative azimuth (clockwise = about
    // −y), then pitch by the elevation; three.js and WebXR point a controller's ray along its −z
    const a = ((tx + 0.5) / W - 0.5) * 2 * Math.PI, el = (0.5 - (ty + 0.5) / H) * Math.PI;
    const qy = [0, Math.sin(-a / 2), 0, Math.cos(-a / 2)], qx = [Math.sin(el / 2), 0, 0, Math.cos(el / 2)];
    const quat = [ // qy ⊗ qx
      qy[3] * qx[0] + qy[0] * qx[3] + qy[1] * qx[2] - qy[2] * qx[1],
      qy[3] * qx[1] - qy[0] * qx[2] + qy[1] * qx[3] + qy[2] * qx[0],
      qy[3] * qx[2] + qy[0] * qx[1] - qy[1] * qx[0] + qy[2] * qx[3],
      qy[3] * qx[3] - qy[0] * qx[0] - qy[1] * qx[1] - qy[2] * qx[2],
    ];
    await page.evaluate((q) => { const c = window.__iwer.controllers.right; c.quaternion.set(q[0], q[1], q[2], q[3]); c.updateButtonValue('trigger', 1); }, quat);
    await page.waitForFunction(() => window.__vantage.xr.lastPick() !== null, null, { timeout: 30_000, polling: 100 });
    await page.evaluate(() => window.__iwer.controllers.right.updateButtonValue('trigger', 0));
    const pick = await hook(page, (t) => t.lastPick());
    expect(Math.abs(pick.u - tx)).toBeLessThanOrEqual(1);
    expect(Math.abs(pick.v - ty)).toBeLessThanOrEqual(1);
    expect(pick.point).not.toBeNull();
    expect(pick.point.dataset).toBe('site');
    // the point the server names is the one drawn there: at that pixel's depth, and drawn at about that pixel
    expect(Math.abs(pick.point.distance - depth[pick.v * W + pick.u]) / depth[pick.v * W + pick.u]).toBeLessThan(0.02);
    const p = projectPoint(v, pick.point.position).find((e) => e.eye === 'left')!;
    expect(Math.abs(wrapDegrees(((p.x - (tx + 0.5)) / W) * 360))).toBeLessThan(3);
    expect(Math.abs(p.y - (ty + 0.5))).toBeLessThan(12);
    const lines = (await hook(page, (t) => t.panel()))!;
    expect(lines[0]).toBe('site');
    expect(lines.some((l) => l.startsWith('classification:'))).toBe(true);
  }, 60_000);

  it('teleports to the next viewpoint where the controller points (squeeze); the new panorama streams in', async () => {
    const before = (await hook(page, (t) => t.viewpoint()))!;
    // straight ahead: along the heading
    await page.evaluate(() => { const c = window.__iwer.controllers.right; c.quaternion.set(0, 0, 0, 1); c.updateButtonValue('squeeze', 1); });
    await page.waitForFunction(() => window.__vantage.xr.loadedPanoramas() >= 2, null, { timeout: 60_000, polling: 100 });
    await page.evaluate(() => window.__iwer.controllers.right.updateButtonValue('squeeze', 0));
    const after = (await hook(page, (t) => t.viewpoint()))!;
    expect(after).not.toEqual(before);
    expect(vps.viewpoints.some((v) => v.position.every((x, k) => Math.abs(x - after[k]) < 1e-3))).toBe(true);
    const bearing = (Math.atan2(after[0] - before[0], after[1] - before[1]) * 180) / Math.PI;
    expect(Math.abs(wrapDegrees(bearing - HEADING))).toBeLessThanOrEqual(60);
    const url = (await hook(page, (t) => t.panoramaUrl()))!;
    const q = new URL(url, server.url);
    expect(q.pathname).toMatch(/^\/api\/panoramas\/v\//);
    // the eyes now show the new panorama
    await page.waitForFunction((u) => window.__vantage.xr.eyeSamples()?.panorama === u, url, { timeout: 60_000, polling: 200 });
    expect(await hook(page, (t) => t.error())).toBeNull();
  }, 90_000);

  it('says what is wrong with a bad parameter, and stays usable', async () => {
    const p = await ctx.newPage();
    watch(p);
    await p.goto(`${server.url}/xr#ds=site&pos=${centre.join(',')}&style=sparkle`);
    await p.waitForFunction(() => window.__vantage?.xr, null, { timeout: 30_000 });
    await hook(p, (t) => t.ready);
    const err = (await hook(p, (t) => t.error()))!;
    expect(err).toMatch(/style/);
    expect(err).not.toMatch(/at .*\.ts|node_modules/);
    expect(await p.locator('#xr-status').textContent()).toBe(err);
    expect(await p.locator('#xr-thin').isVisible()).toBe(true);
    await p.goto('about:blank'); // (a new hash alone would not load the page again)
    await p.goto(`${server.url}/xr#ds=site&pos=1,2`);
    await p.waitForFunction(() => window.__vantage?.xr, null, { timeout: 30_000 });
    await hook(p, (t) => t.ready);
    expect(await p.locator('#xr-status').textContent()).toMatch(/pos: expected three numbers/);
    await p.close();
  }, 60_000);

  it('opens a share link of a private dataset (its header goes along with the panorama requests); anonymous is refused', async () => {
    const u = await server.access.users.create({ username: 'vera', password: 'vera password 42', displayName: 'Vera' });
    const token = (await server.access.users.createToken(u.id, 'test')).token;
    await server.access.datasets.set('site', { owner: u.id, public: false });
    try {
      const ws = (await apiRequest(server.url, token, 'POST', '/api/workspaces', { name: 'Headset', datasets: ['site'] })).body.id;
      const link = await apiRequest(server.url, token, 'POST', `/api/workspaces/${ws}/links`, { scope: 'view' });
      expect(link.status).toBe(201);
      const p = await ctx.newPage();
      watch(p);
      await p.goto(`${server.url}/xr#share=${link.body.token}&pos=${centre.join(',')}&width=512&height=512`);
      await p.waitForFunction(() => window.__vantage?.xr, null, { timeout: 30_000 });
      await hook(p, (t) => t.ready);
      expect(await hook(p, (t) => t.error())).toBeNull();
      expect(await hook(p, (t) => t.loadedPanoramas())).toBe(1);
      await p.goto('about:blank');
      await p.goto(`${server.url}/xr#ds=site&pos=${centre.join(',')}&width=512&height=512`);
      await p.waitForFunction(() => window.__vantage?.xr, null, { timeout: 30_000 });
      await hook(p, (t) => t.ready);
      expect(await hook(p, (t) => t.loadedPanoramas())).toBe(0);
      expect(await p.locator('#xr-status').textContent()).toMatch(/^panorama: (.*not found|no such dataset)/i);
      await p.close();
    } finally {
      await server.access.datasets.set('site', { public: true });
    }
  }, 60_000);
});

describe('headset viewer with WebXR layers (iwer\'s layers polyfill)', () => {
  it('shows the panorama as a stereo-top-bottom equirect layer, each eye its own half', async () => {
    const ctx = await browser.newContext({ viewport: { width: 960, height: 640 }, deviceScaleFactor: 1 });
    await ctx.addInitScript({ content: iwerScript(true) });
    const page = await ctx.newPage();
    watch(page);
    const { samples } = await enterVr(page);
    expect(await hook(page, (t) => t.path())).toBe('layer');
    await expectEyeHalves(page, samples, view());
    await ctx.close();
  }, 90_000);
});

describe('without an XR device', () => {
  it('says so and opens the phone viewer with the same hash', async () => {
    const ctx = await browser.newContext({ viewport: { width: 390, height: 844 } });
    const page = await ctx.newPage();
    watch(page);
    const hash = `#ds=site&pos=${centre.join(',')}&heading=${HEADING}`;
    await page.goto(`${server.url}/xr${hash}`);
    await page.waitForFunction(() => window.__vantage?.xr, null, { timeout: 30_000 });
    await hook(page, (t) => t.ready);
    expect(await hook(page, (t) => t.supported())).toBe(false);
    await expect.poll(() => page.locator('#xr-status').textContent()).toMatch(/No VR headset|no WebXR/);
    expect(await page.locator('#xr-thin').getAttribute('href')).toBe(`/thin${hash}`);
    await page.waitForURL((u) => u.pathname === '/thin', { timeout: 30_000 });
    expect(new URL(page.url()).hash).toBe(hash);
    await ctx.close();
  }, 60_000);
});
