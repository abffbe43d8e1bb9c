/**
 * The viewer's scene in the browser: two datasets in one workspace (one of them in another CRS, placed by
 * reprojection), id-buffer picking of exact stored points at three LOD depths (under EDL and SSAO), SSAO and
 * the settled-view rule, and a phone viewport with touch. Debian's Chromium, SwiftShader WebGL2.
 */
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import zlib from 'node:zlib';
import proj4 from 'proj4';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import type { Browser, Page } from 'playwright-core';
import { countNonBackground, decodePng, launchChromium } from './support/launch.ts';
import { REPO, buildWebIfStale, startServer, vantage } from './support/fixture.ts';
import { CRS_WKT_32632, describeScene, generateScene } from '@vantage/scene';
import { createPointWriter } from '@vantage/las';
import { Store } from '@vantage/store';
import { decodeNode } from '@vantage/codec';

type V3 = [number, number, number];
const BG: V3 = [0x16, 0x18, 0x1d];
const SHOTS = path.join(REPO, '.tmp/playwright');
const UTM32 = '+proj=utm +zone=32 +datum=WGS84 +units=m +no_defs', UTM33 = '+proj=utm +zone=33 +datum=WGS84 +units=m +no_defs';
const WKT_32633 = CRS_WKT_32632.replace('UTM zone 32N', 'UTM zone 33N').replace('"central_meridian",9', '"central_meridian",15').replace('"EPSG","32632"', '"EPSG","32633"');
const POINTS = 120_000;
/** B's world lies east of A's (UTM 32N), with a gap, but is stored in UTM 33N (6° east of its zone). */
const GAP = 30;

type Pick = { dataset: string; node: string; index: number; position: V3; scene: V3; attributes: Record<string, number> } | null;
type Hook = {
  ready: Promise<void>; idle(): Promise<void>; error: string | null;
  stats(): { pointsDrawn: number; nodesDrawn: number; maxLevelDrawn: number; frames: number };
  nodesDrawn(): string[]; setStyle(p: Record<string, unknown>): void; url(): string; project(p: number[]): [number, number, number];
  pick(x: number, y: number): Promise<Pick>;
  camera: { get(): { position: V3; target: V3 }; set(p: number[], t: number[]): void };
  viewer: {
    datasets: { id: string; placement: { reprojected: boolean; errorM: number; note: string | null }; cloud: { drawnKeys(): string[] } }[];
    zoomToExtent(): void;
  };
};
declare const window: { __vantage: Hook };

let tmp: string, storeDir: string, server: Awaited<ReturnType<typeof startServer>>, browser: Browser, page: Page;
let wsId = '', token = '', token2 = '';
const ids = { a: 'scene-a', b: 'scene-b', c: 'scene-c' };

/** Writes a generated scene as LAS; `to` reprojects every point (B: into UTM 33N). */
async function writeScene(file: string, seed: number, origin: [number, number], crs: { epsg: number; wkt: string } | null, to?: (x: number, y: number) => [number, number]) {
  const sc = describeScene({ points: POINTS, seed, origin });
  const offset: V3 = to ? [...to(origin[0], origin[1]).map(Math.round), 0] as V3 : sc.offset;
  const w = await createPointWriter(file, { pointFormat: sc.pointFormat, version: '1.4', scale: sc.scale, offset, ...(crs ? { crs: { ...crs, source: 'wkt' as const } } : {}) });
  for (const c of generateScene({ points: POINTS, seed, origin })) {
    if (to) {
      for (let i = 0; i < c.count; i++) {
        const [x, y] = to(c.X[i] * 0.001 + sc.offset[0], c.Y[i] * 0.001 + sc.offset[1]);
        c.X[i] = Math.round((x - offset[0]) * 1000); c.Y[i] = Math.round((y - offset[1]) * 1000);
      }
    }
    await w.writeChunk(c);
  }
  await w.close();
}

/** Every stored point of a dataset, per node: real coordinates as the store holds them (integers × scale + offset). */
function storedPoints(id: string): { key: string; level: number; pts: V3[] }[] {
  const st = Store.open(storeDir, { create: false });
  try {
    const ds = st.listDatasets().find((d) => d.id === id)!;
    return st.nodes(id).filter((n) => n.numPoints > 0).map((n) => {
      const p = decodeNode(new Uint8Array(zlib.brotliDecompressSync(st.readNodePayload(id, n))));
      const pts: V3[] = [];
      for (let i = 0; i < p.count; i++) pts.push([p.X[i] * ds.scale[0] + ds.offset[0], p.Y[i] * ds.scale[1] + ds.offset[1], p.Z[i] * ds.scale[2] + ds.offset[2]]);
      return { key: n.key, level: n.key.length - 1, pts };
    });
  } finally { st.close(); }
}

async function openViewer(p: Page, url: string): Promise<void> {
  await p.goto(url);
  await p.waitForFunction(() => window.__vantage && (window.__vantage.error || window.__vantage.stats().frames > 0), null, { timeout: 60_000 });
  expect(await p.evaluate(() => window.__vantage.error)).toBeNull();
  await p.evaluate(() => window.__vantage.ready);
  await settle(p);
}

async function settle(p: Page): Promise<void> {
  await p.evaluate(() => window.__vantage.idle());
  await p.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
}

const shot = async (p: Page, name: string) => decodePng(await p.screenshot({ path: path.join(SHOTS, name) }));
const hideChrome = (p: Page) => p.evaluate(() => { for (const s of ['#panel', '#stats', '#scene-notice']) { const e = document.querySelector(s) as HTMLElement | null; if (e) e.style.visibility = 'hidden'; } });
const showChrome = (p: Page) => p.evaluate(() => { for (const s of ['#panel', '#stats', '#scene-notice']) { const e = document.querySelector(s) as HTMLElement | null; if (e) e.style.visibility = 'visible'; } });

beforeAll(async () => {
  fs.mkdirSync(SHOTS, { recursive: true });
  buildWebIfStale();
  tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-scene-'));
  storeDir = path.join(tmp, 'store');
  const extent = describeScene({ points: POINTS }).extent;
  const fa = path.join(tmp, `${ids.a}.las`), fb = path.join(tmp, `${ids.b}.las`);
  await writeScene(fa, 1, [500000, 5400000], { epsg: 32632, wkt: CRS_WKT_32632 });
  const to33 = proj4(UTM32, UTM33);
  await writeScene(fb, 2, [500000 + extent + GAP, 5400000], { epsg: 32633, wkt: WKT_32633 }, (x, y) => to33.forward([x, y]) as [number, number]);
  // C: no CRS at all (local coordinates), for the notice
  const fc = path.join(tmp, `${ids.c}.las`);
  await writeScene(fc, 3, [1000, 2000], null);
  vantage(['ingest', fa, fb, fc, '--into', storeDir, '--public', '--workers', '2']);
  server = await startServer(storeDir);
  const a = server.access;
  const owner = await a.users.create({ username: 'scener', password: 'scene password 1' });
  const me = { user: owner, link: null, via: 'token' as const };
  const w = await a.workspaces.create(me, { name: 'Two sites', description: '', datasets: [ids.a, ids.b], renderConfig: {} }, () => true);
  wsId = w.id;
  token = (await a.workspaces.createLink(me, w.id, 'view')).token;
  // the same two sites in B's frame (the render configuration names it), and the dataset without a CRS
  const w2 = await a.workspaces.create(me, { name: 'In 33N', description: '', datasets: [ids.a, ids.b, ids.c], renderConfig: { crs: 'EPSG:32633' } }, () => true);
  token2 = (await a.workspaces.createLink(me, w2.id, 'view')).token;
  browser = await launchChromium();
  page = await browser.newPage({ viewport: { width: 960, height: 640 } });
  page.on('pageerror', (e) => console.error('[pageerror]', e.message));
  page.on('console', (m) => { if (m.type() === 'error') console.error('[browser error]', m.text()); });
}, 300_000);

afterAll(async () => {
  await browser?.close();
  await server?.close();
  if (tmp) fs.rmSync(tmp, { recursive: true, force: true });
});

describe('scene', () => {
  it('shows two datasets of a workspace in one scene; the one in UTM 33N lands where it belongs in UTM 32N', async () => {
    // signed in, #ws= opens the workspace (GET /api/workspaces/:id with the session cookie)
    const login = await page.request.post(`${server.url}/api/auth/login`, { data: { username: 'scener', password: 'scene password 1' } });
    expect(login.ok()).toBe(true);
    await openViewer(page, `${server.url}/#ws=${wsId}`);
    const placed = await page.evaluate(() => window.__vantage.viewer.datasets.map((d) => ({ id: d.id, ...d.placement })));
    expect(placed.map((d) => d.id)).toEqual([ids.a, ids.b]);
    expect(placed[0]).toMatchObject({ reprojected: false, note: null });
    expect(placed[1]).toMatchObject({ reprojected: true, note: null });
    expect(placed[1].errorM).toBeLessThan(0.01); // the affine over 115 m, against proj4 at 81 points
    expect(await page.locator('#datasets .ds').count()).toBe(2);
    // Known points: A's and B's stored centre-most points; B's true place is its UTM 33N coordinates in 32N.
    const from33 = proj4(UTM33, UTM32);
    const mid = (id: string) => {
      const all = storedPoints(id).flatMap((n) => n.pts);
      const c = all.reduce((s, p) => [s[0] + p[0] / all.length, s[1] + p[1] / all.length], [0, 0]);
      return all.reduce((a, b) => (Math.hypot(b[0] - c[0], b[1] - c[1]) < Math.hypot(a[0] - c[0], a[1] - c[1]) ? b : a));
    };
    const pa = mid(ids.a), pb33 = mid(ids.b);
    const pb = [...from33.forward([pb33[0], pb33[1]]), pb33[2]] as V3;
    const extent = describeScene({ points: POINTS }).extent;
    // B is east of A by its extent and the gap, in the frame (the workspace's: A's UTM 32N)
    expect(pb[0] - pa[0]).toBeGreaterThan(extent * 0.6);
    await page.evaluate(([p, t]) => window.__vantage.camera.set(p, t), [[(pa[0] + pb[0]) / 2, pa[1] - 260, pa[2] + 260], [(pa[0] + pb[0]) / 2, pa[1], pa[2]]]);
    await settle(page);
    await hideChrome(page);
    const img = await shot(page, 'scene-two-datasets.png');
    await showChrome(page);
    const [ax, ay] = await page.evaluate((p) => window.__vantage.project(p), pa);
    const [bx, by] = await page.evaluate((p) => window.__vantage.project(p), pb);
    expect(bx - ax).toBeGreaterThan(100);
    // both draw: points around each known point's pixel
    const around = (x: number, y: number) => {
      let k = 0, n = 0;
      for (let dy = -20; dy <= 20; dy++) for (let dx = -20; dx <= 20; dx++) {
        const xi = Math.round(x) + dx, yi = Math.round(y) + dy;
        if (xi < 0 || yi < 0 || xi >= img.width || yi >= img.height) continue;
        n++; const o = (yi * img.width + xi) * 4;
        if (Math.abs(img.data[o] - BG[0]) + Math.abs(img.data[o + 1] - BG[1]) + Math.abs(img.data[o + 2] - BG[2]) > 30) k++;
      }
      return k / n;
    };
    expect(around(ax, ay)).toBeGreaterThan(0.5);
    expect(around(bx, by)).toBeGreaterThan(0.5);
    // the gap between them is empty: B is not drawn over A (as it would be without reprojection: 441 km off, or on top)
    const [gx, gy] = await page.evaluate((p) => window.__vantage.project(p), [pa[0] + extent / 2 + GAP / 2, pa[1], pa[2]]);
    expect(around(gx, gy)).toBeLessThan(0.2);
    // Picking on B's known point returns B's stored point, in 33N, and its place in the frame.
    await page.evaluate(([p, t]) => window.__vantage.camera.set(p, t), [[pb[0], pb[1] - 0.5, pb[2] + 30], pb]);
    await settle(page);
    const [cx, cy] = await page.evaluate((p) => window.__vantage.project(p), pb);
    const hit = await page.evaluate(([x, y]) => window.__vantage.pick(x, y), [cx, cy]);
    expect(hit?.dataset).toBe(ids.b);
    expect(Math.hypot(hit!.position[0] - pb33[0], hit!.position[1] - pb33[1])).toBeLessThan(0.5);
    expect(Math.hypot(hit!.scene[0] - from33.forward([hit!.position[0], hit!.position[1]])[0], hit!.scene[1] - from33.forward([hit!.position[0], hit!.position[1]])[1])).toBeLessThan(1e-6);
    // hiding one dataset: it is no longer drawn
    await page.click(`#datasets input[data-id="${ids.b}"]`);
    await settle(page);
    expect(await page.evaluate(() => window.__vantage.viewer.datasets[1].cloud.drawnKeys().length)).toBe(0);
    await page.click(`#datasets input[data-id="${ids.b}"]`);
    await settle(page);
    // a style of B's own, chosen in the panel's dataset list: B's pixels change, A's do not; the link keeps it
    await page.evaluate(([p, t]) => window.__vantage.camera.set(p, t), [[(pa[0] + pb[0]) / 2, pa[1] - 260, pa[2] + 260], [(pa[0] + pb[0]) / 2, pa[1], pa[2]]]);
    await settle(page);
    await hideChrome(page);
    const before = await shot(page, 'scene-style-before.png');
    await showChrome(page);
    expect(await page.$$eval('#datasets select.ds-style', (s) => s.map((x) => (x as HTMLSelectElement).value))).toEqual(['inherit', 'inherit']);
    await page.selectOption(`#datasets select.ds-style[data-id="${ids.b}"]`, 'elevation');
    await page.fill(`#datasets input.ds-size[data-id="${ids.b}"]`, '3');
    await page.locator(`#datasets input.ds-size[data-id="${ids.b}"]`).blur();
    await settle(page);
    await page.screenshot({ path: path.join(SHOTS, 'scene-style-panel.png') });
    await hideChrome(page);
    const after = await shot(page, 'scene-style-b.png');
    await showChrome(page);
    expect(await page.evaluate(() => window.__vantage.url())).toContain(`dstyle=${ids.b}:elevation:3`);
    expect(await page.$eval(`#datasets select.ds-style[data-id="${ids.b}"]`, (x) => (x as HTMLSelectElement).value)).toBe('elevation');
    expect(await page.evaluate(() => (window.__vantage.viewer as unknown as { datasets: { material: { uniforms: { uSize: { value: number } } } }[] }).datasets.map((d) => d.material.uniforms.uSize.value))).toEqual([1.5, 3]);
    const changedAround = (x: number, y: number) => {
      let k = 0;
      for (let dy = -15; dy <= 15; dy++) for (let dx = -15; dx <= 15; dx++) {
        const o = ((Math.round(y) + dy) * before.width + Math.round(x) + dx) * 4;
        if (Math.abs(before.data[o] - after.data[o]) + Math.abs(before.data[o + 1] - after.data[o + 1]) + Math.abs(before.data[o + 2] - after.data[o + 2]) > 30) k++;
      }
      return k / 961;
    };
    const [ax2, ay2] = await page.evaluate((p) => window.__vantage.project(p), pa);
    const [bx2, by2] = await page.evaluate((p) => window.__vantage.project(p), pb);
    expect(changedAround(bx2, by2)).toBeGreaterThan(0.3);
    expect(changedAround(ax2, ay2)).toBeLessThan(0.02);
    // back to the scene's style from the panel: the override leaves the link
    await page.selectOption(`#datasets select.ds-style[data-id="${ids.b}"]`, 'inherit');
    await page.fill(`#datasets input.ds-size[data-id="${ids.b}"]`, '');
    await page.locator(`#datasets input.ds-size[data-id="${ids.b}"]`).blur();
    await page.waitForFunction(() => !window.__vantage.url().includes('dstyle='), null, { timeout: 5_000 });
    // flyTo arrives where asked; onCamera reports along the way, throttled
    const flown = await page.evaluate(async ([p, t]) => {
      const v = window.__vantage.viewer as unknown as { flyTo(p: number[], t: number[]): void; onCamera(cb: () => void): () => void };
      let calls = 0, last: number[] = [];
      const off = (v as unknown as { onCamera(cb: (c: { position: number[] }) => void): () => void }).onCamera((c) => { calls++; last = c.position; });
      const t0 = performance.now();
      v.flyTo(p, t);
      // until it arrives (frames are slow on a loaded machine; the flight is 0.6 s of wall time)
      for (let i = 0; i < 100; i++) {
        await new Promise((r) => setTimeout(r, 100));
        const c = window.__vantage.camera.get().position;
        if (i >= 8 && Math.hypot(c[0] - p[0], c[1] - p[1], c[2] - p[2]) < 1e-4) break;
      }
      await new Promise((r) => setTimeout(r, 300)); // the trailing report
      off();
      return { calls, last, ms: performance.now() - t0, cam: window.__vantage.camera.get() };
    }, [[pa[0], pa[1] - 50, pa[2] + 60], pa]);
    for (let k = 0; k < 3; k++) expect(flown.cam.position[k]).toBeCloseTo([pa[0], pa[1] - 50, pa[2] + 60][k], 3);
    expect(flown.calls).toBeGreaterThanOrEqual(1);
    for (let k = 0; k < 3; k++) expect(flown.last[k]).toBeCloseTo(flown.cam.position[k], 6); // the last report is where it stopped
    expect(flown.calls).toBeLessThanOrEqual(Math.ceil(flown.ms / 200) + 1);
  });

  it('a workspace whose render configuration names a CRS is shown in it; a dataset without a CRS is placed as-is and said so', async () => {
    const p = await browser.newPage({ viewport: { width: 960, height: 640 } });
    try {
      await openViewer(p, `${server.url}/#share=${token2}`);
      const placed = await p.evaluate(() => window.__vantage.viewer.datasets.map((d) => ({ id: d.id, ...d.placement })));
      expect(placed.map((d) => [d.id, d.reprojected])).toEqual([[ids.a, true], [ids.b, false], [ids.c, false]]);
      expect(placed[2].note).toMatch(/no CRS/);
      // said in the panel (not over the view, under the app's bars), and on its button
      expect(await p.textContent('#panel #scene-notice')).toContain('no CRS');
      expect(await p.textContent('#panel-toggle')).toBe('☰ View ⚠');
      // coordinates are B's CRS now: a pick on B's stored point gives the same position and scene coordinates
      const b = storedPoints(ids.b).find((n) => n.key === 'r')!.pts[0];
      await p.evaluate(([q, t]) => window.__vantage.camera.set(q, t), [[b[0], b[1] - 0.5, b[2] + 60], b]);
      await settle(p);
      const [x, y] = await p.evaluate((q) => window.__vantage.project(q), b);
      const hit = await p.evaluate(([u, v]) => window.__vantage.pick(u, v), [x, y]);
      expect(hit?.dataset).toBe(ids.b);
      expect(hit!.scene).toEqual(hit!.position);
    } finally { await p.close(); }
  });

  it('a pick returns the exact stored point at the root, a middle and the deepest level, under EDL and under SSAO', async () => {
    // (on its own, -t: the workspace through its share link)
    if (!(await page.evaluate(() => typeof window.__vantage === 'object'))) await openViewer(page, `${server.url}/#share=${token}`);
    const nodes = storedPoints(ids.a);
    const maxLevel = Math.max(...nodes.map((n) => n.level));
    expect(maxLevel).toBeGreaterThanOrEqual(2);
    const all = nodes.flatMap((n) => n.pts);
    const cx = all.reduce((s, p) => s + p[0], 0) / all.length, cy = all.reduce((s, p) => s + p[1], 0) / all.length;
    // Small fixed sprites (2 px): a point is what the pick must return when it is the highest within a few pixels.
    await page.evaluate(() => window.__vantage.setStyle({ sizeMode: 'fixed', size: 1, edl: true, ssao: false }));
    const H = 640, tan30 = Math.tan(Math.PI / 6);
    /** A stored point of a node at `level` that tops everything within 4 px (seen from `d` m), nearest the centre. */
    const choose = (level: number, d: number) => {
      const R = (4 * 2 * d * tan30) / H, margin = Math.max(0.05, R / 4);
      const grid = new Map<string, V3[]>();
      const cell = (x: number, y: number) => `${Math.floor(x / R)},${Math.floor(y / R)}`;
      for (const p of all) { const k = cell(p[0], p[1]); (grid.get(k) ?? grid.set(k, []).get(k)!).push(p); }
      const cands = nodes.filter((n) => n.level === level).flatMap((n) => n.pts.map((p, index) => ({ key: n.key, index, p })))
        .sort((a, b) => Math.hypot(a.p[0] - cx, a.p[1] - cy) - Math.hypot(b.p[0] - cx, b.p[1] - cy));
      for (const c of cands) {
        const [gx, gy] = [Math.floor(c.p[0] / R), Math.floor(c.p[1] / R)];
        let top = true;
        for (let i = -1; i <= 1 && top; i++) for (let j = -1; j <= 1 && top; j++) {
          for (const q of grid.get(`${gx + i},${gy + j}`) ?? []) {
            if (q !== c.p && Math.hypot(q[0] - c.p[0], q[1] - c.p[1]) <= R && q[2] > c.p[2] - margin) { top = false; break; }
          }
        }
        if (top) return c;
      }
      throw new Error(`no pickable point at level ${level}`);
    };
    const levels = [{ level: 0, d: 200 }, { level: Math.max(1, Math.floor(maxLevel / 2)), d: 40 }, { level: maxLevel, d: 8 }];
    const targets = levels.map((l) => ({ ...l, ...choose(l.level, l.d) }));
    const latencies: number[] = [];
    for (const effects of [{ edl: true, ssao: false }, { edl: false, ssao: true }, { edl: true, ssao: true }]) {
      await page.evaluate((e) => window.__vantage.setStyle(e), effects);
      for (const t of targets) {
        await page.evaluate(([p, q]) => window.__vantage.camera.set(p, q), [[t.p[0], t.p[1] - 0.01 * t.d, t.p[2] + t.d], t.p]);
        await settle(page);
        // the point's node is drawn at this zoom (the LOD reached it)
        expect(await page.evaluate(() => window.__vantage.viewer.datasets[0].cloud.drawnKeys())).toContain(t.key);
        const [x, y] = await page.evaluate((p) => window.__vantage.project(p), t.p);
        const hit = await page.evaluate(([a, b]) => window.__vantage.pick(a, b), [x, y]);
        const what = `level ${t.level} ${JSON.stringify(effects)}`;
        expect(hit, what).not.toBeNull();
        expect({ dataset: hit!.dataset, node: hit!.node, index: hit!.index }, what).toEqual({ dataset: ids.a, node: t.key, index: t.index });
        for (let k = 0; k < 3; k++) expect(Math.abs(hit!.position[k] - t.p[k]), what).toBeLessThan(1e-9);
        expect(hit!.scene).toEqual(hit!.position); // A is the frame's dataset
        expect(Object.keys(hit!.attributes)).toEqual(expect.arrayContaining(['intensity', 'classification', 'gpsTime', 'red']));
      }
    }
    // Latency: from the pick call to its result (id pass + the point read back from its node), median of 20.
    const [x, y] = await page.evaluate((p) => window.__vantage.project(p), targets[2].p);
    latencies.push(...await page.evaluate(async ([a, b]) => {
      const out: number[] = [];
      const v = window.__vantage.viewer as unknown as { lastPickMs: { idPass: number; read: number } };
      const parts: number[][] = [];
      for (let i = 0; i < 20; i++) { const t0 = performance.now(); await window.__vantage.pick(a, b); out.push(performance.now() - t0); parts.push([v.lastPickMs.idPass, v.lastPickMs.read]); }
      const med = (k: number) => parts.map((q) => q[k]).sort((m, n) => m - n)[10];
      return [...out, med(0), med(1)];
    }, [x, y]));
    const [idPass, read] = latencies.splice(20, 2);
    latencies.sort((a, b) => a - b);
    console.log(`pick latency: median ${latencies[10].toFixed(1)} ms (id pass ${idPass.toFixed(1)}, point read ${read.toFixed(1)}), min ${latencies[0].toFixed(1)}, max ${latencies[19].toFixed(1)} (20 picks, SwiftShader)`);
    expect(latencies[10]).toBeLessThan(1000);
    // nothing under the cursor (looking down into the gap between the two sites): null
    const extent = describeScene({ points: POINTS }).extent, g: V3 = [500000 + extent + GAP / 2, cy, targets[0].p[2]];
    await page.evaluate(([p, q]) => window.__vantage.camera.set(p, q), [[g[0], g[1] - 0.1, g[2] + 10], g]);
    await settle(page);
    expect(await page.evaluate(() => window.__vantage.pick(480, 320))).toBeNull();
    await page.evaluate(() => window.__vantage.setStyle({ sizeMode: 'adaptive', size: 1.5, edl: true, ssao: false }));
  });

  it('zoom to extent keeps the data beside the open panel; SSAO shades the view, and a settled view draws no more frames', async () => {
    const corners = [ids.a, ids.b].flatMap((id) => {
      const st = Store.open(storeDir, { create: false });
      try { const d = st.listDatasets().find((x) => x.id === id)!; return [d.min, d.max]; } finally { st.close(); }
    });
    await page.click('#fit');
    await settle(page);
    const panel = await page.$eval('#panel', (e) => e.getBoundingClientRect().toJSON());
    // every dataset's footprint corner (mid height) left of the panel, inside the view; B's in UTM 33N, placed
    const from33 = proj4(UTM33, UTM32);
    const foot: V3[] = [];
    for (let k = 0; k < 2; k++) {
      const [lo, hi] = [corners[2 * k], corners[2 * k + 1]];
      for (const x of [lo[0], hi[0]]) for (const y of [lo[1], hi[1]]) {
        const p = k === 1 ? from33.forward([x, y]) : [x, y];
        foot.push([p[0], p[1], (lo[2] + hi[2]) / 2]);
      }
    }
    const px = await page.evaluate((ps) => ps.map((p) => window.__vantage.project(p)), foot);
    for (const [x, y] of px) { expect(x).toBeGreaterThan(0); expect(x).toBeLessThan(panel.x); expect(y).toBeGreaterThan(0); expect(y).toBeLessThan(640); }
    // SSAO: off / on, EDL off so that only SSAO differs
    await page.evaluate(() => window.__vantage.setStyle({ edl: false, ssao: false }));
    await settle(page);
    await hideChrome(page);
    const off = await shot(page, 'ssao-off.png');
    await page.evaluate(() => window.__vantage.setStyle({ ssao: true, ssaoStrength: 1.5, ssaoRadius: 2 }));
    await settle(page);
    const on = await shot(page, 'ssao-on.png');
    let changed = 0, darker = 0;
    for (let o = 0; o < on.data.length; o += 4) {
      const a = off.data[o] + off.data[o + 1] + off.data[o + 2], b = on.data[o] + on.data[o + 1] + on.data[o + 2];
      if (Math.abs(a - b) > 6) changed++;
      if (b < a - 6) darker++;
    }
    const drawn = countNonBackground(off.data, BG);
    expect(changed / drawn).toBeGreaterThan(0.05);
    expect(darker / changed).toBeGreaterThan(0.9); // occlusion only darkens
    // with EDL too, both combine (differs from EDL alone)
    await page.evaluate(() => window.__vantage.setStyle({ edl: true, ssao: false }));
    await settle(page);
    const edl = await shot(page, 'edl-only.png');
    await page.evaluate(() => window.__vantage.setStyle({ ssao: true }));
    await settle(page);
    const both = await shot(page, 'edl-ssao.png');
    let diff = 0;
    for (let o = 0; o < both.data.length; o += 4) if (Math.abs(both.data[o] - edl.data[o]) + Math.abs(both.data[o + 1] - edl.data[o + 1]) > 6) diff++;
    expect(diff / drawn).toBeGreaterThan(0.05);
    await showChrome(page);
    // settled: nobody touches it, nothing is drawn
    const f0 = await page.evaluate(() => window.__vantage.stats().frames);
    await page.waitForTimeout(1500);
    expect((await page.evaluate(() => window.__vantage.stats().frames)) - f0).toBeLessThanOrEqual(1);
    const url = await page.evaluate(() => window.__vantage.url());
    expect(url).toContain('ssao=1');
    expect(url).toContain('ssaoStrength=1.5');
    expect(url).toContain('ssaoRadius=2');
    expect(url).toContain(`ws=${wsId}`);
    expect(await page.isChecked('#ssao')).toBe(true);
    await page.evaluate(() => window.__vantage.setStyle({ ssao: false }));
  });

  it('on a phone: the panel starts folded, touch hints, thumb-sized controls, one finger orbits, pinch zooms; zoom to extent frames the data below the open panel', async () => {
    const ctx = await browser.newContext({ viewport: { width: 390, height: 844 }, hasTouch: true, isMobile: true, deviceScaleFactor: 1 });
    const p = await ctx.newPage();
    try {
      await openViewer(p, `${server.url}/#ds=${ids.a}&preset=phone`);
      await p.screenshot({ path: path.join(SHOTS, 'phone-open.png') });
      expect(await p.isHidden('#panel .body')).toBe(true);
      expect(await p.textContent('#panel-toggle')).toBe('☰ View');
      // the stats overlay waits for the panel's Stats box on a phone (it would cover the bottom of the view)
      expect(await p.isHidden('#stats')).toBe(true);
      // a notice line (e.g. access ended) is readable: not under the app's top bar or the panel's button
      await p.evaluate(() => (window.__vantage.viewer as unknown as { onNotice(l: string, d: string): void }).onNotice('This share link was revoked or has expired', 'test'));
      const covered = await p.$eval('#notice', (e) => {
        const r = e.getBoundingClientRect();
        return [0.05, 0.5, 0.95].filter((f) => { const at = document.elementFromPoint(r.left + r.width * f, r.top + r.height / 2); return !at || !e.contains(at); }).length;
      });
      expect(covered).toBe(0);
      await p.evaluate(() => document.querySelector('#notice')?.remove());
      const toggle = (await p.$eval('#panel-toggle', (e) => e.getBoundingClientRect().toJSON()));
      expect(toggle.height).toBeGreaterThanOrEqual(44);
      expect(toggle.width).toBeLessThan(200); // folded: the button alone, not a panel over the view
      const cdp = await ctx.newCDPSession(p);
      const touch = async (type: 'touchStart' | 'touchMove' | 'touchEnd', points: [number, number][]) =>
        cdp.send('Input.dispatchTouchEvent', { type, touchPoints: points.map(([x, y], id) => ({ x, y, id })) });
      const dist = (c: { position: V3; target: V3 }) => Math.hypot(...c.position.map((v, i) => v - c.target[i]));
      // one finger orbits: the camera moves around the same target at the same distance
      const c0 = await p.evaluate(() => window.__vantage.camera.get());
      await touch('touchStart', [[195, 600]]);
      for (let i = 1; i <= 8; i++) await touch('touchMove', [[195 + i * 10, 600]]);
      await touch('touchEnd', []);
      await settle(p);
      const c1 = await p.evaluate(() => window.__vantage.camera.get());
      expect(Math.hypot(...c1.position.map((v, i) => v - c0.position[i]))).toBeGreaterThan(1);
      expect(c1.target).toEqual(c0.target);
      expect(Math.abs(dist(c1) - dist(c0))).toBeLessThan(0.01 * dist(c0));
      // pinch (fingers apart) zooms in
      await touch('touchStart', [[150, 500], [240, 500]]);
      for (let i = 1; i <= 8; i++) await touch('touchMove', [[150 - i * 8, 500], [240 + i * 8, 500]]);
      await touch('touchEnd', []);
      await settle(p);
      const c2 = await p.evaluate(() => window.__vantage.camera.get());
      expect(dist(c2)).toBeLessThan(dist(c1) * 0.9);
      // two fingers moving together pan: the target moves
      await touch('touchStart', [[150, 500], [240, 500]]);
      for (let i = 1; i <= 8; i++) await touch('touchMove', [[150, 500 - i * 10], [240, 500 - i * 10]]);
      await touch('touchEnd', []);
      await settle(p);
      const c3 = await p.evaluate(() => window.__vantage.camera.get());
      expect(Math.hypot(...c3.target.map((v, i) => v - c2.target[i]))).toBeGreaterThan(0.5);
      // the panel opens by its button; its hint speaks of fingers, its controls are thumb-sized
      await p.tap('#panel-toggle');
      expect(await p.isVisible('#panel .body')).toBe(true);
      expect(await p.textContent('#hint')).toMatch(/one finger orbits.*pinch zooms.*two fingers pan/);
      for (const sel of ['#fit', '#copy', '#panel-toggle']) expect((await p.$eval(sel, (e) => e.getBoundingClientRect().height))).toBeGreaterThanOrEqual(44);
      expect(await p.$eval('#ssao', (e) => (e.closest('.row') as HTMLElement).getBoundingClientRect().height)).toBeGreaterThanOrEqual(44);
      expect(await p.isChecked('#show-stats')).toBe(false);
      await p.tap('#show-stats');
      expect(await p.isVisible('#stats')).toBe(true);
      await p.tap('#show-stats');
      expect(await p.isHidden('#stats')).toBe(true);
      await p.tap('#fit');
      await settle(p);
      // the open panel starts below the app's top bar, and its button stays in reach when its content scrolls
      const bar = await p.$eval('#brand', (e) => e.getBoundingClientRect().bottom).catch(() => 52);
      expect(await p.$eval('#panel', (e) => e.getBoundingClientRect().top)).toBeGreaterThanOrEqual(bar);
      expect(await p.$eval('#panel', (e) => e.scrollTop)).toBeGreaterThan(0); // #fit was scrolled to
      expect(await p.$eval('#panel-toggle', (e) => { const r = e.getBoundingClientRect(); return document.elementFromPoint(r.left + r.width / 2, r.top + r.height / 2) === e; })).toBe(true);
      const panel = await p.$eval('#panel', (e) => e.getBoundingClientRect().toJSON());
      expect(panel.height).toBeLessThan(844 * 0.6);
      const st = Store.open(storeDir, { create: false });
      const d = (() => { try { return st.listDatasets().find((x) => x.id === ids.a)!; } finally { st.close(); } })();
      const zm = (d.min[2] + d.max[2]) / 2;
      const foot: V3[] = [[d.min[0], d.min[1], zm], [d.max[0], d.min[1], zm], [d.min[0], d.max[1], zm], [d.max[0], d.max[1], zm]];
      const px = await p.evaluate((ps) => ps.map((q) => window.__vantage.project(q)), foot);
      for (const [x, y] of px) { expect(y).toBeGreaterThan(panel.bottom); expect(y).toBeLessThan(844); expect(x).toBeGreaterThan(0); expect(x).toBeLessThan(390); }
      await p.screenshot({ path: path.join(SHOTS, 'phone-fit.png') });
    } finally { await ctx.close(); }
  });
});
