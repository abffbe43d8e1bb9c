/**
 * The viewer's styles for analysis results, in Chromium against the real server: classes from a layer (the
 * classify plan's `classes.classification`, ASPRS palette, hidden classes), change_distance on the diverging
 * ramp (blue lowered, white unchanged, red raised; symmetric range), "significant only" (the
 * change_significant mask), and change-region outlines. The layers are written here by small test filters
 * through writers.attributes, so that what the screen must show is known exactly.
 */
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { z } from 'zod';
import type { Browser, Page } from 'playwright-core';
import { Engine, builtinRegistry, defineNode } from '@vantage/pipeline';
import { Store } from '@vantage/store';
import { countNonBackground, decodePng, launchChromium } from './support/launch.ts';
import { REPO, buildWebIfStale, makeStore, startServer } from './support/fixture.ts';

const BG: [number, number, number] = [0x16, 0x18, 0x1d];
const BUILDING: [number, number, number] = [255, 168, 0];
const HIGH_VEG: [number, number, number] = [0, 153, 0];
const SHOTS = path.join(REPO, '.tmp/playwright');
const W = 960, H = 640;

type Hook = {
  ready: Promise<void>; idle(): Promise<void>; error: string | null;
  stats(): { frames: number; pointsDrawn: number };
  setStyle(p: Record<string, unknown>): void; url(): string; layerRequests(): string[];
  regions(): { layer: string | null; regions: number; vertices: number; error: string | null };
};
declare const window: { __vantage: Hook };

let tmp: string, storeDir: string, server: Awaited<ReturnType<typeof startServer>>, browser: Browser, page: Page;
let ds: { id: string; min: number[]; max: number[] };

/** classes.classification: the dataset's classes with buildings (6) as high vegetation (5): a layer, not the dataset, is shown. */
const relabel = defineNode({
  type: 'filters.relabel', kind: 'filter', description: 'class 6 → 5 (test)', inputs: { in: 'points' }, outputs: { out: 'points' },
  requires: ['classification'], produces: ['classification'], options: z.object({}).strict(),
  create() {
    return {
      open: (i) => ({ out: i.in }),
      async run(io) {
        for await (const p of io.input()) {
          const c = p.attributes.classification as Uint8Array;
          for (let i = 0; i < p.count; i++) if (c[i] === 6) c[i] = 5;
          await io.emit(p);
        }
      },
    };
  },
});

/** change_distance = 3 (x - centre) / half-width: -3 west … +3 east; significant where |d| > 1; lod95 0.5. */
const fakeChange = defineNode({
  type: 'filters.fakechange', kind: 'filter', description: 'a known change field (test)', inputs: { in: 'points' }, outputs: { out: 'points' },
  requires: [], produces: ['change_distance', 'change_lod95', 'change_significant'],
  options: z.object({ cx: z.number(), half: z.number() }).strict(),
  create(o) {
    let sx = 1, ox = 0;
    return {
      open(i) {
        sx = i.in.scale[0]; ox = i.in.offset[0];
        return { out: { ...i.in, dimensions: [...i.in.dimensions, { name: 'change_distance', type: 'f32' as const }, { name: 'change_lod95', type: 'f32' as const }, { name: 'change_significant', type: 'u8' as const }] } };
      },
      async run(io) {
        for await (const p of io.input()) {
          const d = new Float32Array(p.count), l = new Float32Array(p.count).fill(0.5), s = new Uint8Array(p.count);
          for (let i = 0; i < p.count; i++) { d[i] = Math.max(-3, Math.min(3, (3 * (p.X[i] * sx + ox - o.cx)) / o.half)); s[i] = Math.abs(d[i]) > 1 ? 1 : 0; }
          Object.assign(p.attributes, { change_distance: d, change_lod95: l, change_significant: s });
          await io.emit(p);
        }
      },
    };
  },
});

async function openViewer(p: Page, hash: string): Promise<void> {
  await p.goto(`${server.url}/${hash}`);
  await p.waitForFunction(() => window.__vantage && (window.__vantage.error || window.__vantage.stats().frames > 0), null, { timeout: 60_000 });
  expect(await p.evaluate(() => window.__vantage.error)).toBeNull();
  await p.evaluate(() => window.__vantage.ready);
  await settle(p);
  // the tools' bars mount after the viewer opens: wait for them, so that hiding what covers the canvas finds them
  await p.evaluate(() => (window.__vantage as unknown as { toolsReady?: Promise<unknown> | null }).toolsReady ?? null);
  // everything over the canvas (the panel, the stats, the app shell's and the tools' bars)
  await p.evaluate(() => { const c = document.querySelector('canvas'); for (let n: Element | null = c; n && n.parentElement && n !== document.body; n = n.parentElement) for (const s of Array.from(n.parentElement.children)) if (s !== n && s.tagName !== 'SCRIPT') (s as HTMLElement).style.visibility = 'hidden'; });
}

async function settle(p: Page): Promise<void> {
  await p.evaluate(() => window.__vantage.idle());
  await p.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
}

async function shot(p: Page, name: string) {
  return decodePng(await p.screenshot({ path: path.join(SHOTS, name) }));
}

const near = (d: Uint8Array, o: number, c: [number, number, number], tol = 24) => Math.abs(d[o] - c[0]) < tol && Math.abs(d[o + 1] - c[1]) < tol && Math.abs(d[o + 2] - c[2]) < tol;
function countColour(img: { data: Uint8Array }, c: [number, number, number], tol = 24): number {
  let k = 0;
  for (let o = 0; o < img.data.length; o += 4) if (near(img.data, o, c, tol)) k++;
  return k;
}

/** Mean colour of the drawn pixels in a band of screen columns [a, b) (fractions of the width). */
function bandColour(img: { width: number; height: number; data: Uint8Array }, a: number, b: number): [number, number, number] {
  const sum = [0, 0, 0];
  let n = 0;
  for (let y = 0; y < img.height; y++) {
    for (let x = Math.floor(a * img.width); x < Math.floor(b * img.width); x++) {
      const o = (y * img.width + x) * 4;
      if (near(img.data, o, BG, 12)) continue;
      for (let k = 0; k < 3; k++) sum[k] += img.data[o + k];
      n++;
    }
  }
  return sum.map((v) => v / Math.max(1, n)) as [number, number, number];
}

beforeAll(async () => {
  fs.mkdirSync(SHOTS, { recursive: true });
  buildWebIfStale();
  tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-web-analyses-'));
  storeDir = path.join(tmp, 'store');
  makeStore({ points: '400000', scene: path.join(tmp, 'scene.laz'), storeDir });
  const st = Store.open(storeDir, { create: false });
  try { const d = st.listDatasets()[0]; ds = { id: d.id, min: d.min, max: d.max }; } finally { st.close(); }
  const registry = builtinRegistry().register(relabel as never).register(fakeChange as never);
  const engine = new Engine({ registry, threads: 2 });
  const read = { id: 'read', type: 'readers.dataset', options: { store: storeDir, dataset: ds.id } };
  try {
    await engine.start({
      nodes: [read, { id: 'f', type: 'filters.relabel', options: {} }, { id: 'write', type: 'writers.attributes', options: { store: storeDir, layer: 'classes' } }],
      connections: [{ from: 'read', to: 'f' }, { from: 'f', to: 'write' }],
    }).done;
    await engine.start({
      nodes: [read, { id: 'f', type: 'filters.fakechange', options: { cx: (ds.min[0] + ds.max[0]) / 2, half: (ds.max[0] - ds.min[0]) / 2 } }, { id: 'write', type: 'writers.attributes', options: { store: storeDir, layer: 'change' } }],
      connections: [{ from: 'read', to: 'f' }, { from: 'f', to: 'write' }],
    }).done;
  } finally { await engine.close(); }
  server = await startServer(storeDir);
  browser = await launchChromium();
  page = await browser.newPage({ viewport: { width: W, height: H } });
  page.on('pageerror', (e) => console.error('[pageerror]', e.message));
}, 300_000);

afterAll(async () => {
  await browser?.close();
  await server?.close();
  if (tmp) fs.rmSync(tmp, { recursive: true, force: true });
});

describe('viewer: analysis layers', () => {
  it('colours by the classes of a layer (its classification, not the dataset\'s), with the ASPRS palette and hidden classes', async () => {
    await openViewer(page, '#preset=phone&style=classification&edl=0');
    const own = await shot(page, 'classes-dataset.png');
    const ownBuilding = countColour(own, BUILDING);
    expect(ownBuilding).toBeGreaterThan(500);

    await page.evaluate(() => window.__vantage.setStyle({ classAttr: 'classes.classification' }));
    await settle(page);
    const layer = await shot(page, 'classes-layer.png');
    expect(await page.evaluate(() => window.__vantage.layerRequests().every((k) => k.startsWith('classes/')))).toBe(true);
    // The layer says buildings are high vegetation: the building colour is gone, that green gained as much.
    expect(countColour(layer, BUILDING)).toBeLessThan(ownBuilding * 0.05);
    expect(countColour(layer, HIGH_VEG) - countColour(own, HIGH_VEG)).toBeGreaterThan(ownBuilding * 0.5);
    expect(await page.evaluate(() => window.__vantage.url())).toContain('cls=classes.classification');

    // Hiding class 5 hides the layer's class 5: the former buildings and the trees.
    await page.evaluate(() => window.__vantage.setStyle({ hidden: [5] }));
    await settle(page);
    const hidden = await shot(page, 'classes-layer-hidden5.png');
    expect(countColour(hidden, HIGH_VEG, 10)).toBeLessThan(countColour(layer, HIGH_VEG, 10) * 0.1);
    await page.evaluate(() => window.__vantage.setStyle({ hidden: [] }));
  });

  it('colours change_distance on the diverging ramp: blue where lowered, white where unchanged, red where raised', async () => {
    await openViewer(page, '#preset=phone&style=attribute&attr=change.change_distance&ramp=diverging&edl=0');
    const img = await shot(page, 'change-distance.png');
    // The field runs -3 (west) … +3 (east); the default camera looks north, so west is left.
    const left = bandColour(img, 0.05, 0.25), mid = bandColour(img, 0.47, 0.53), right = bandColour(img, 0.75, 0.95);
    expect(left[2] - left[0], `left ${left}`).toBeGreaterThan(60);
    expect(right[0] - right[2], `right ${right}`).toBeGreaterThan(60);
    expect(Math.min(...mid), `middle ${mid}`).toBeGreaterThan(180);
    // Symmetric: equal drops and rises are equally strong colours.
    expect(Math.abs((left[2] - left[0]) - (right[0] - right[2]))).toBeLessThan(50);
  });

  it('"significant only" hides the points whose change_significant is not 1; the URL keeps it', async () => {
    const before = countNonBackground((await shot(page, 'change-all.png')).data, BG);
    await page.evaluate(() => window.__vantage.setStyle({ mask: 'change.change_significant' }));
    await settle(page);
    const img = await shot(page, 'change-significant.png');
    const after = countNonBackground(img.data, BG);
    expect(after).toBeLessThan(before * 0.85);
    expect(after).toBeGreaterThan(before * 0.4);
    // The unchanged middle third (white) is gone.
    let white = 0;
    for (let o = 0; o < img.data.length; o += 4) if (img.data[o] > 225 && img.data[o + 1] > 225 && img.data[o + 2] > 225) white++;
    expect(white).toBeLessThan(after * 0.02);
    expect(await page.evaluate(() => window.__vantage.url())).toContain('mask=change.change_significant');
  });

  it('outlines the change regions of the layer (GET …/layers/change/regions), red raised and blue lowered, with a toggle', async () => {
    const [x0, y0] = ds.min, [x1, y1] = ds.max;
    const sq = (cx: number, cy: number, r: number) => [[[cx - r, cy - r], [cx + r, cy - r], [cx + r, cy + r], [cx - r, cy + r], [cx - r, cy - r]]];
    const r = (x1 - x0) / 8;
    const regions = {
      type: 'FeatureCollection',
      features: [
        { type: 'Feature', properties: { id: 1, area: 4 * r * r, volumeGained: 900, volumeLost: 0 }, geometry: { type: 'Polygon', coordinates: sq(x0 + 0.75 * (x1 - x0), (y0 + y1) / 2, r) } },
        { type: 'Feature', properties: { id: 2, area: 4 * r * r, volumeGained: 0, volumeLost: 400 }, geometry: { type: 'Polygon', coordinates: sq(x0 + 0.25 * (x1 - x0), (y0 + y1) / 2, r) } },
      ],
    };
    // The route's document is the server's (tests/change-pipeline.test.ts); here the drawing is under test.
    const asked: string[] = [];
    await page.route('**/layers/change/regions', (route) => { asked.push(new URL(route.request().url()).pathname); return route.fulfill({ status: 200, contentType: 'application/geo+json', body: JSON.stringify(regions) }); });
    await page.evaluate(() => window.__vantage.setStyle({ mask: null, style: 'rgb' }));
    await settle(page);
    const plain = await shot(page, 'regions-off.png');
    await page.evaluate(() => { (document.querySelector('#panel') as HTMLElement).style.visibility = 'visible'; });
    // The panel's toggle (the dataset has a layer with change results).
    await page.click('#regions');
    await page.waitForFunction(() => window.__vantage.regions().vertices > 0, null, { timeout: 30_000 });
    await page.evaluate(() => { (document.querySelector('#panel') as HTMLElement).style.visibility = 'hidden'; });
    await settle(page);
    expect(asked).toEqual([expect.stringMatching(new RegExp(`^/api/datasets/${ds.id}/v/[^/]+/layers/change/regions$`))]);
    expect(await page.evaluate(() => window.__vantage.regions())).toMatchObject({ regions: 2, vertices: 16, error: null });
    const on = await shot(page, 'regions-on.png');
    const red = countColour(on, [255, 42, 42], 30) - countColour(plain, [255, 42, 42], 30);
    const blue = countColour(on, [42, 127, 255], 30) - countColour(plain, [42, 127, 255], 30);
    expect(red).toBeGreaterThan(100);
    expect(blue).toBeGreaterThan(100);
    // Raised on the east (right), lowered on the west (left).
    const side = (c: [number, number, number]) => {
      let l = 0, rr = 0;
      for (let o = 0; o < on.data.length; o += 4) if (near(on.data, o, c, 30)) ((o / 4) % W < W / 2 ? l++ : rr++);
      return rr - l;
    };
    expect(side([255, 42, 42])).toBeGreaterThan(0);
    expect(side([42, 127, 255])).toBeLessThan(0);
    const url = await page.evaluate(() => window.__vantage.url());
    expect(url).toContain('regions=change');

    // The link reopens with the outlines; the toggle off removes them.
    const p2 = await browser.newPage({ viewport: { width: W, height: H } });
    try {
      await p2.route('**/layers/change/regions', (route) => route.fulfill({ status: 200, contentType: 'application/geo+json', body: JSON.stringify(regions) }));
      await p2.goto(url);
      await p2.waitForFunction(() => window.__vantage?.regions?.().vertices > 0, null, { timeout: 60_000 });
    } finally { await p2.close(); }
    await page.evaluate(() => window.__vantage.setStyle({ regions: null }));
    await settle(page);
    expect(await page.evaluate(() => window.__vantage.regions().vertices)).toBe(0);
    expect(countColour(await shot(page, 'regions-toggled-off.png'), [255, 42, 42], 30)).toBeLessThanOrEqual(countColour(plain, [255, 42, 42], 30));
  });
});
