/**
 * Client benchmark: the web viewer in headless Chromium (SwiftShader WebGL2) on a 20 M-point generated scene,
 * served by the real server. Per point budget: time to first frame, mean frame time once loaded, and bytes
 * transferred (encoded, as on the wire) for a fixed flight path. `npm run bench:client`
 */
import fs from 'node:fs';
import path from 'node:path';
import type { Page } from 'playwright-core';
import { launchChromium } from '../../playwright/support/launch.ts';
import { REPO, buildWebIfStale, makeStore, startServer } from '../../playwright/support/fixture.ts';

type Stats = { pointsDrawn: number; nodesDrawn: number; nodesLoaded: number; maxLevelDrawn: number; memoryBytes: number; requests: number; bytesReceived: number; firstFrameMs: number };
type Hook = {
  ready: Promise<void>; idle(): Promise<void>; stats(): Stats; benchFrames(n: number): number;
  camera: { get(): { position: number[]; target: number[] }; set(p: number[], t: number[]): void };
  viewer: { cloud: { info: { min: number[]; max: number[] } } };
};
/** Page functions are serialised into the browser, so each reads the hook from its own global. */
type W = { __vantage: Hook };

const BENCH = path.join(REPO, '.tmp/bench');
const SCENE = fs.existsSync(path.join(BENCH, 'scene-20M.las')) ? path.join(BENCH, 'scene-20M.las') : path.join(BENCH, 'scene-20M.laz');
const STORE = path.join(BENCH, 'store-client');
const BUDGETS = [1e6, 2e6, 4e6, 8e6];
const FRAMES = Number(process.env.BENCH_FRAMES ?? 10);

fs.mkdirSync(BENCH, { recursive: true });
console.log(`scene ${path.relative(REPO, SCENE)} → ${path.relative(REPO, STORE)}`);
makeStore({ points: '20M', scene: SCENE, storeDir: STORE });
buildWebIfStale();
const server = await startServer(STORE);
const browser = await launchChromium();

/** Fixed flight: from the overview down towards the centre, along a street-level pass, and back up. */
function flightPath(min: number[], max: number[]): [number[], number[]][] {
  const cx = (min[0] + max[0]) / 2, cy = (min[1] + max[1]) / 2, w = max[0] - min[0], z = min[2];
  return [
    [[cx, cy - w * 0.6, z + w * 0.5], [cx, cy, z]],
    [[cx, cy - w * 0.25, z + w * 0.2], [cx, cy, z]],
    [[cx - w * 0.2, cy - w * 0.1, z + 60], [cx - w * 0.05, cy, z + 10]],
    [[cx + w * 0.1, cy - w * 0.1, z + 60], [cx + w * 0.25, cy, z + 10]],
    [[cx + w * 0.3, cy + w * 0.2, z + 120], [cx + w * 0.1, cy + w * 0.3, z]],
  ];
}

interface Row { budget: number; ttff: number; frameMs: number; points: number; nodes: number; depth: number; overviewMB: number; flightMB: number; flightS: number; requests: number; seen: number; memMB: number }
const rows: Row[] = [];

for (const budget of BUDGETS) {
  const context = await browser.newContext({ viewport: { width: 1280, height: 720 } });
  const page: Page = await context.newPage();
  let bytes = 0, seen = 0;
  const sizes: Promise<void>[] = [];
  page.on('requestfinished', (req) => {
    sizes.push(req.sizes().then((s) => { bytes += s.responseBodySize + s.responseHeadersSize; if (req.url().includes('/nodes/')) seen++; }).catch(() => {}));
  });
  const t0 = Date.now();
  await page.goto(`${server.url}/#preset=custom&budget=${budget}&mem=4096&sse=0.5`);
  await page.waitForFunction(() => !!(globalThis as unknown as W).__vantage?.ready, null, { timeout: 120_000 });
  await page.evaluate(() => (globalThis as unknown as W).__vantage.ready);
  const ttff = await page.evaluate(() => (globalThis as unknown as W).__vantage.stats().firstFrameMs);
  await page.evaluate(() => (globalThis as unknown as W).__vantage.idle());
  void t0;
  const frameMs = await page.evaluate((n) => (globalThis as unknown as W).__vantage.benchFrames(n), FRAMES);
  const s = await page.evaluate(() => (globalThis as unknown as W).__vantage.stats());
  await Promise.all(sizes.splice(0));
  const overviewBytes = bytes;
  const info = await page.evaluate(() => ({ min: (globalThis as unknown as W).__vantage.viewer.cloud.info.min, max: (globalThis as unknown as W).__vantage.viewer.cloud.info.max }));
  const tf = Date.now();
  for (const [p, t] of flightPath(info.min, info.max)) {
    await page.evaluate(([p, t]) => { (globalThis as unknown as W).__vantage.camera.set(p, t); }, [p, t]);
    await page.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
    await page.evaluate(() => (globalThis as unknown as W).__vantage.idle());
  }
  const flightS = (Date.now() - tf) / 1000;
  await Promise.all(sizes.splice(0));
  const end = await page.evaluate(() => (globalThis as unknown as W).__vantage.stats());
  rows.push({
    budget, ttff, frameMs, points: s.pointsDrawn, nodes: s.nodesDrawn, depth: s.maxLevelDrawn, overviewMB: overviewBytes / 1e6,
    flightMB: (bytes - overviewBytes) / 1e6, flightS, requests: end.requests, seen, memMB: end.memoryBytes / 2 ** 20,
  });
  console.log(`budget ${budget / 1e6} M done`);
  await context.close();
}

await browser.close();
await server.close();

const f = (x: number, d = 1) => x.toFixed(d);
console.log('\nclient benchmark — 20 M-point scene, headless Chromium (SwiftShader WebGL2), 1280×720, max SSE 0.5 px');
console.log('| budget | first frame ms | mean frame ms | points drawn | nodes | depth | MB overview | MB flight | MB total | flight s | node requests (seen on wire) | memory MB |');
console.log('|---|---|---|---|---|---|---|---|---|---|---|---|');
for (const r of rows) {
  console.log(`| ${r.budget / 1e6} M | ${f(r.ttff, 0)} | ${f(r.frameMs)} | ${r.points.toLocaleString('en-US')} | ${r.nodes} | ${r.depth} | ${f(r.overviewMB)} | ${f(r.flightMB)} | ${f(r.overviewMB + r.flightMB)} | ${f(r.flightS)} | ${r.requests} (${r.seen}) | ${f(r.memMB, 0)} |`);
}
