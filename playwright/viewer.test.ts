/**
 * Browser tests of the three.js viewer against the real server, in Debian's Chromium with SwiftShader WebGL2.
 * Screenshots land in .tmp/playwright/.
 */
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import type { Browser, Page } from 'playwright-core';
import { countNonBackground, decodePng, launchChromium } from './support/launch.ts';
import { REPO, buildWebIfStale, findBuilding, makeStore, startServer } from './support/fixture.ts';
import { Engine, builtinRegistry } from '@vantage/pipeline';
import { Store } from '@vantage/store';

const BG: [number, number, number] = [0x16, 0x18, 0x1d];
const BUILDING: [number, number, number] = [255, 168, 0]; // ASPRS class 6 in the viewer's palette
const SHOTS = path.join(REPO, '.tmp/playwright');

type Hook = {
  ready: Promise<void>; idle(): Promise<void>; error: string | null; notice: string | null;
  stats(): { pointsDrawn: number; nodesDrawn: number; maxLevelDrawn: number; frames: number; requests: number };
  nodesRequested(): string[]; nodesLoaded(): string[]; nodesDrawn(): string[];
  setStyle(p: Record<string, unknown>): void; url(): string; project(p: number[]): [number, number];
  camera: { get(): { position: number[]; target: number[] }; set(p: number[], t: number[]): void };
};
declare const window: { __vantage: Hook };

let tmp: string, server: Awaited<ReturnType<typeof startServer>>, browser: Browser, page: Page;
let building: ReturnType<typeof findBuilding>;

async function openViewer(p: Page, url: string): Promise<void> {
  await p.goto(url);
  await p.waitForFunction(() => window.__vantage && (window.__vantage.error || window.__vantage.stats().frames > 0), null, { timeout: 60_000 });
  expect(await p.evaluate(() => window.__vantage.error)).toBeNull();
  await p.evaluate(() => window.__vantage.ready);
  await settle(p);
  // the tools' bars mount after the viewer opens: wait for them, so that hiding what covers the canvas finds them
  await p.evaluate(() => (window.__vantage as unknown as { toolsReady?: Promise<unknown> | null }).toolsReady ?? null);
}

/** Wait until nothing is loading or wanted, then one more drawn frame. */
async function settle(p: Page): Promise<void> {
  await p.evaluate(() => window.__vantage.idle());
  await p.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
}

async function shot(p: Page, name: string) {
  const png = await p.screenshot({ path: path.join(SHOTS, name) });
  return decodePng(png);
}

beforeAll(async () => {
  fs.mkdirSync(SHOTS, { recursive: true });
  buildWebIfStale();
  tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-web-'));
  makeStore({ points: '1500000', scene: path.join(tmp, 'scene.laz'), storeDir: path.join(tmp, 'store') });
  building = findBuilding(path.join(tmp, 'store'));
  server = await startServer(path.join(tmp, 'store'));
  browser = await launchChromium();
  page = await browser.newPage({ viewport: { width: 960, height: 640 } });
  page.on('pageerror', (e) => console.error('[pageerror]', e.message));
  page.on('console', (m) => { if (m.type() === 'warning' || m.type() === 'error') console.error(`[browser ${m.type()}]`, m.text()); });
}, 300_000);

afterAll(async () => {
  await browser?.close();
  await server?.close();
  if (tmp) fs.rmSync(tmp, { recursive: true, force: true });
});

describe('viewer', () => {
  let overviewMaxLevel = 0;

  it('opens the demo and draws most of the screen', async () => {
    // the phone preset (coarse max SSE) keeps the overview shallow, so flying closer must refine
    await openViewer(page, `${server.url}/#preset=phone`);
    const s = await page.evaluate(() => window.__vantage.stats());
    expect(s.nodesDrawn).toBeGreaterThan(0);
    expect(s.pointsDrawn).toBeGreaterThan(100_000);
    overviewMaxLevel = s.maxLevelDrawn;
    // the premise of the next test: the tree goes deeper under the building than this overview
    expect(overviewMaxLevel).toBeLessThan(building.depth);
    // render on demand: a settled viewer nobody touches draws nothing (no busy GPU, no drained battery)
    const f0 = s.frames;
    await page.waitForTimeout(1500);
    expect((await page.evaluate(() => window.__vantage.stats())).frames - f0).toBeLessThanOrEqual(1);
    // hide the panel so it does not count as drawn pixels
    // everything over the canvas (the panel, the stats, the app shell's and the tools' bars)
    await page.evaluate(() => { const c = document.querySelector('canvas'); for (let n: Element | null = c; n && n.parentElement && n !== document.body; n = n.parentElement) for (const s of Array.from(n.parentElement.children)) if (s !== n && s.tagName !== 'SCRIPT') (s as HTMLElement).style.visibility = 'hidden'; });
    const img = await shot(page, 'overview.png');
    const share = countNonBackground(img.data, BG) / (img.width * img.height);
    expect(share).toBeGreaterThan(0.3);
  });

  it('flies towards a building: deeper nodes are requested and drawn', async () => {
    const before = await page.evaluate(() => window.__vantage.nodesRequested().length);
    const c = building.centre;
    await page.evaluate(([p, t]) => window.__vantage.camera.set(p, t), [[c[0] + 5, c[1] - 35, c[2] + 40], [c[0], c[1], c[2] - 3]]);
    // Refinement arrives over several frames; on a loaded machine one idle pass can come too early.
    await page.waitForFunction((lvl) => window.__vantage.stats().maxLevelDrawn > lvl, overviewMaxLevel, { timeout: 90_000 })
      .catch(async (e) => {
        console.error('viewer state at timeout:', overviewMaxLevel, JSON.stringify(await page.evaluate(() => window.__vantage.stats())));
        throw e;
      });
    await settle(page);
    const requested = await page.evaluate(() => window.__vantage.nodesRequested());
    const drawn = await page.evaluate(() => window.__vantage.nodesDrawn());
    const s = await page.evaluate(() => window.__vantage.stats());
    expect(requested.length).toBeGreaterThan(before);
    const deepest = Math.max(...requested.slice(before).map((k) => k.length - 1));
    expect(deepest).toBeGreaterThan(overviewMaxLevel);
    expect(s.maxLevelDrawn).toBeGreaterThan(overviewMaxLevel);
    expect(drawn.some((k) => k.length - 1 === s.maxLevelDrawn)).toBe(true);
    await shot(page, 'building-rgb.png');
  });

  it('classification colouring paints the building in the ASPRS building colour, without refetching', async () => {
    const requestsBefore = await page.evaluate(() => window.__vantage.nodesRequested().length);
    await page.evaluate(() => window.__vantage.setStyle({ style: 'classification', edl: false }));
    await settle(page);
    expect(await page.evaluate(() => window.__vantage.nodesRequested().length)).toBe(requestsBefore);
    const img = await shot(page, 'building-classification.png');
    const roof = building.roof.filter((_, i) => i % Math.max(1, Math.floor(building.roof.length / 60)) === 0);
    const px = await page.evaluate((pts) => pts.map((p) => window.__vantage.project(p)), roof);
    let hits = 0, total = 0;
    for (const [x, y] of px) {
      const xi = Math.round(x), yi = Math.round(y);
      if (xi < 0 || yi < 0 || xi >= img.width || yi >= img.height) continue;
      total++;
      const o = (yi * img.width + xi) * 4;
      if (Math.abs(img.data[o] - BUILDING[0]) < 30 && Math.abs(img.data[o + 1] - BUILDING[1]) < 30 && Math.abs(img.data[o + 2] - BUILDING[2]) < 30) hits++;
    }
    expect(total).toBeGreaterThan(10);
    expect(hits / total).toBeGreaterThan(0.6);
    await page.evaluate(() => window.__vantage.setStyle({ edl: true }));
    await settle(page);
    await shot(page, 'building-classification-edl.png');
  });

  it('a copied link reopens the same view', async () => {
    const url = await page.evaluate(() => window.__vantage.url());
    const cam = await page.evaluate(() => window.__vantage.camera.get());
    expect(url).toContain('style=classification');
    expect(url).toContain('preset=phone');
    const p2 = await browser.newPage({ viewport: { width: 960, height: 640 } });
    try {
      await openViewer(p2, url);
      const cam2 = await p2.evaluate(() => window.__vantage.camera.get());
      for (let i = 0; i < 3; i++) {
        expect(cam2.position[i]).toBeCloseTo(cam.position[i], 2);
        expect(cam2.target[i]).toBeCloseTo(cam.target[i], 2);
      }
      expect(await p2.evaluate(() => (window.__vantage as unknown as { view(): { style: string } }).view().style)).toBe('classification');
    } finally { await p2.close(); }
  });

  it('a slow hierarchy keeps the camera of the link, or the fit to the extent', async () => {
    // The URL is rewritten 250 ms after the camera moves; a hierarchy slower than that once made the viewer
    // record its default pose and then open there (inside the cloud).
    const cam = await page.evaluate(() => window.__vantage.camera.get());
    const linked = await page.evaluate(() => window.__vantage.url());
    for (const url of [`${server.url}/#preset=phone`, linked]) {
      const p3 = await browser.newPage({ viewport: { width: 960, height: 640 } });
      try {
        await p3.route((u) => u.pathname.endsWith('/hierarchy'), async (r) => { await new Promise((f) => setTimeout(f, 1000)); await r.continue(); });
        await openViewer(p3, url);
        const got = await p3.evaluate(() => window.__vantage.camera.get());
        if (url === linked) {
          for (let i = 0; i < 3; i++) expect(got.position[i]).toBeCloseTo(cam.position[i], 2);
        } else {
          const d = Math.hypot(...got.position.map((v, i) => v - got.target[i]));
          expect(d).toBeGreaterThan(200); // the 400 m scene seen from outside, not from its centre
          expect(got.position[2]).toBeGreaterThan(building.centre[2] + 100);
        }
      } finally { await p3.close(); }
    }
  });

  it('a node or hierarchy page that fails once is fetched again, leaving no hole', async () => {
    const cam = await page.evaluate(() => window.__vantage.camera.get());
    const want = (await page.evaluate(() => window.__vantage.nodesDrawn())).sort();
    const p4 = await browser.newPage({ viewport: { width: 960, height: 640 } });
    const failed: string[] = [];
    const warnings: string[] = [];
    p4.on('console', (m) => { if (m.type() === 'warning') warnings.push(m.text()); });
    try {
      let n = 0;
      await p4.context().route((u) => /\/nodes\/r\d*$/.test(u.pathname) || u.pathname.endsWith('/hierarchy'), async (r) => {
        const u = new URL(r.request().url());
        // a shallow first page, so that deeper pages are fetched (and fail) too
        if (u.searchParams.get('root') === 'r') { u.searchParams.set('depth', '2'); return r.continue({ url: u.href }); }
        const id = u.pathname.endsWith('/hierarchy') ? `h:${u.searchParams.get('root')}` : u.pathname.split('/').pop()!;
        if (!failed.includes(id) && (id.startsWith('h:') || n++ % 3 === 0)) { failed.push(id); await r.fulfill({ status: 503, body: '{"code":"unavailable","message":"try again"}', contentType: 'application/json' }); }
        else await r.continue();
      });
      const url = await page.evaluate(() => window.__vantage.url());
      await openViewer(p4, url);
      const got = await p4.evaluate(() => window.__vantage.camera.get());
      for (let i = 0; i < 3; i++) expect(got.position[i]).toBeCloseTo(cam.position[i], 2);
      expect(failed.filter((k) => !k.startsWith('h:')).length).toBeGreaterThan(2);
      expect(failed.filter((k) => k.startsWith('h:')).length).toBeGreaterThan(0);
      expect(warnings.some((w) => w.includes('503'))).toBe(true);
      // exactly what the undisturbed viewer drew from here, failed nodes included
      expect((await p4.evaluate(() => window.__vantage.nodesDrawn())).sort()).toEqual(want);
    } finally { await p4.close(); }
  });

  it('switches to an attribute ramp (GPS time) and to elevation without refetching', async () => {
    const before = await page.evaluate(() => window.__vantage.nodesRequested().length);
    for (const style of [{ style: 'attribute', attribute: 'gpsTime', ramp: 'turbo' }, { style: 'elevation' }]) {
      await page.evaluate((st) => window.__vantage.setStyle(st), style);
      await settle(page);
      const img = await shot(page, `building-${style.style}.png`);
      expect(countNonBackground(img.data, BG) / (img.width * img.height)).toBeGreaterThan(0.5);
    }
    expect(await page.evaluate(() => window.__vantage.nodesRequested().length)).toBe(before);
  });

  it('colours and filters by a pipeline result layer (SOR outliers) without refetching the points', async () => {
    // The pipeline writes a layer into the store the server is serving (another sqlite connection).
    const storeDir = path.join(tmp, 'store');
    const ds = (() => { const st = Store.open(storeDir, { create: false }); try { return st.listDatasets()[0].id; } finally { st.close(); } })();
    const engine = new Engine({ registry: builtinRegistry() });
    let outliers = 0;
    try {
      const summary = await engine.start({
        nodes: [
          { id: 'read', type: 'readers.dataset', options: { store: storeDir, dataset: ds } },
          { id: 'sor', type: 'filters.outliers', options: { method: 'statistical', k: 8, multiplier: 2, action: 'flag', distances: true } },
          { id: 'write', type: 'writers.attributes', options: { store: storeDir, layer: 'sor' } },
        ],
        connections: [{ from: 'read', to: 'sor' }, { from: 'sor', to: 'write' }],
      }).done;
      outliers = (summary.results.sor as { outliers: number }).outliers;
    } finally { await engine.close(); }
    expect(outliers).toBeGreaterThan(100);

    const p2 = await browser.newPage({ viewport: { width: 960, height: 640 } });
    try {
      await openViewer(p2, `${server.url}/#preset=phone&style=attribute&attr=sor.meanDistance&ramp=turbo`);
      await p2.evaluate(() => { const c = document.querySelector('canvas'); for (let n: Element | null = c; n && n.parentElement && n !== document.body; n = n.parentElement) for (const s of Array.from(n.parentElement.children)) if (s !== n && s.tagName !== 'SCRIPT') (s as HTMLElement).style.visibility = 'hidden'; });
      const hook = () => p2.evaluate(() => {
        const h = window.__vantage as unknown as { nodesRequested(): string[]; layerRequests(): string[] };
        return { nodes: h.nodesRequested().length, layers: h.layerRequests() };
      });
      const coloured = await hook();
      expect(coloured.layers.length).toBeGreaterThan(0);
      expect(coloured.layers.every((k) => k.startsWith('sor/'))).toBe(true);
      const all = countNonBackground((await shot(p2, 'layer-sor-distance.png')).data, BG);
      expect(all / (960 * 640)).toBeGreaterThan(0.3);
      // Only the outliers: the layer's flag, range [1, 1], "only in range".
      await p2.evaluate(() => window.__vantage.setStyle({ attribute: 'sor.outlier', valueRange: [1, 1], clip: true, ramp: 'viridis', edl: false }));
      await settle(p2);
      const img = await shot(p2, 'layer-sor-outliers.png');
      const only = countNonBackground(img.data, BG);
      expect(only).toBeGreaterThan(0);
      expect(only).toBeLessThan(all * 0.15);
      // What is drawn is the flag's colour: the top of viridis (yellow), nothing else.
      let yellow = 0;
      for (let o = 0; o < img.data.length; o += 4) if (img.data[o] > 180 && img.data[o + 1] > 180 && img.data[o + 2] < 120) yellow++;
      expect(yellow / only).toBeGreaterThan(0.5);
      expect(await p2.evaluate(() => window.__vantage.url())).toContain('clip=1');
      // Same layer, same nodes: colouring and filtering came without a single new request.
      const after = await hook();
      expect(after.nodes).toBe(coloured.nodes);
      expect(after.layers.length).toBe(coloured.layers.length);
    } finally { await p2.close(); }
  });

  it('a share link opens a private dataset\'s workspace as its owner left it; without the link it stays hidden', async () => {
    const a = server.access;
    const ds = (() => { const st = Store.open(path.join(tmp, 'store'), { create: false }); try { return st.listDatasets()[0].id; } finally { st.close(); } })();
    const owner = (await a.users.byName('surveyor')) ?? await a.users.create({ username: 'surveyor', password: 'surveyor password 1' });
    await a.datasets.set(ds, { public: false, owner: owner.id });
    const p3 = await browser.newPage({ viewport: { width: 960, height: 640 } });
    try {
      const me = { user: owner, link: null, via: 'token' as const };
      const w = await a.workspaces.create(me, { name: 'Roof survey', description: '', datasets: [ds], renderConfig: { style: 'classification', edl: false, pointBudget: 1_000_000, maxSSE: 3 } }, () => true);
      const c = building.centre;
      const cam = { position: [c[0] + 30, c[1] - 30, c[2] + 25], target: [c[0], c[1], c[2]] };
      await a.workspaces.createElement(me, w.id, 'annotation', { title: 'Leaking roof <b>here</b>', text: 'seen on 2026-11-02', target: { type: 'point', position: c }, camera: cam });
      await a.workspaces.createElement(me, w.id, 'measurement', { type: 'distance', points: [c, [c[0] + 3, c[1] + 4, c[2]]] }, { length3d: 5, lengthXY: 5, segments: [5], heightDifference: 0 });
      const link = await a.workspaces.createLink(me, w.id, 'view');
      const streams: string[] = [];
      p3.on('request', (r) => { if (r.url().includes('/events')) streams.push(r.url()); });
      await openViewer(p3, `${server.url}/#share=${link.token}`);
      // The annotations are pinned over the cloud, as text (no markup), and listed in the panel.
      const labels = await p3.$$eval('#annotations .annotation', (els) => els.map((e) => ({ text: e.textContent, html: e.innerHTML, box: e.getBoundingClientRect().toJSON(), shown: (e as HTMLElement).style.display !== 'none' })));
      expect(labels).toHaveLength(2);
      expect(labels[0].text).toContain('Leaking roof <b>here</b>');
      expect(labels[0].html).not.toContain('<b>here');
      expect(labels[1].text).toContain('5 m');
      // Listed once, in the tools' list (the panel has no list of its own): Go flies to the annotation's camera.
      expect(await p3.locator('#panel .goto').count()).toBe(0);
      expect(await p3.$$eval('#element-list .vt-item-title', (t) => t.map((x) => x.textContent))).toEqual(['Leaking roof <b>here</b>', 'Distance']);
      await p3.click('#element-list .vt-item >> nth=0 >> .vt-go');
      // the flight takes 0.6 s of wall time (frames are slow on a loaded machine)
      await p3.waitForFunction((want) => { const g = window.__vantage.camera.get().position; return Math.hypot(g[0] - want[0], g[1] - want[1], g[2] - want[2]) < 1e-3; }, cam.position, { timeout: 10_000 });
      await p3.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
      const got = await p3.evaluate(() => window.__vantage.camera.get());
      for (let i = 0; i < 3; i++) { expect(got.position[i]).toBeCloseTo(cam.position[i], 1); expect(got.target[i]).toBeCloseTo(cam.target[i], 1); }
      const pinned = await p3.$eval('#annotations .annotation', (e) => ({ box: e.getBoundingClientRect().toJSON(), shown: (e as HTMLElement).style.display !== 'none' }));
      expect(pinned.shown).toBe(true);
      // Looking at the anchor: the label sits at the middle of the screen (offset by its margin).
      expect(Math.abs(pinned.box.x - 8 - 480)).toBeLessThan(4);
      expect(Math.abs(pinned.box.y + 10 - 320)).toBeLessThan(4);
      await shot(p3, 'shared-workspace.png');
      // Someone adds an annotation: it is pushed to this viewer (SSE) and appears within a second or two.
      const t0 = Date.now();
      await a.workspaces.createElement(me, w.id, 'annotation', { title: 'Second look', text: '', target: { type: 'point', position: [c[0] + 1, c[1], c[2]] } });
      await p3.waitForFunction(() => document.querySelectorAll('#annotations .annotation').length === 3, null, { timeout: 10_000 });
      expect(Date.now() - t0).toBeLessThan(3_000);
      await p3.waitForFunction(() => Array.from(document.querySelectorAll('#element-list .vt-item-title')).some((x) => x.textContent === 'Second look'), null, { timeout: 5_000 });
      const view = await p3.evaluate(() => (window.__vantage as unknown as { view(): { style: string; ds: string; pointBudget: number } }).view());
      expect(view).toMatchObject({ style: 'classification', ds, pointBudget: 1_000_000 });
      expect(await p3.evaluate(() => window.__vantage.stats().pointsDrawn)).toBeGreaterThan(50_000);
      expect(await p3.textContent('#workspace')).toContain('Roof survey');
      expect(await p3.evaluate(() => window.__vantage.url())).toContain(`share=${link.token}`);
      // The owner revokes the link: the viewer says so in one line and stops following (no reconnects).
      expect(await p3.evaluate(() => window.__vantage.notice)).toBeNull();
      await a.workspaces.revokeLink(me, w.id, link.id);
      await p3.waitForSelector('#notice', { timeout: 10_000 });
      expect(await p3.textContent('#notice')).toBe('This share link was revoked or has expired');
      // readable: nothing of the app (its top bar, the tools) lies over the line
      const covered = await p3.$eval('#notice', (e) => {
        const r = e.getBoundingClientRect();
        return [0.1, 0.5, 0.9].filter((f) => { const at = document.elementFromPoint(r.left + r.width * f, r.top + r.height / 2); return !at || !e.contains(at); }).length;
      });
      expect(covered).toBe(0);
      const opened = streams.length;
      await p3.waitForTimeout(2_500); // the old client reconnected every second
      expect(streams.length).toBe(opened);
      expect(opened).toBe(1);
      // The same page without the link: the private dataset does not exist for an anonymous visitor.
      const p4 = await browser.newPage({ viewport: { width: 480, height: 320 } });
      try {
        await p4.goto(`${server.url}/#ds=${ds}`);
        await p4.waitForFunction(() => window.__vantage && window.__vantage.error !== null, null, { timeout: 30_000 });
        expect(await p4.evaluate(() => window.__vantage.error)).toMatch(/404/);
      } finally { await p4.close(); }
    } finally {
      await a.datasets.set(ds, { public: true });
      await p3.close();
    }
  });
});
