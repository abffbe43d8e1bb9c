/**
 * End-to-end panorama figures on loopback: the real server (apps/server createServer, in this process, serving
 * the built viewer) over the bench store.
 *
 * - HTTP: `GET /api/panoramas` (ODS 2360×3200 and equirect 4096×2048, the API's defaults otherwise) timed from
 *   the request to the last byte of the image, the 303 to the content URL followed: the server's first render
 *   (cold: its renderer has no node cached), a new heading (warm), the same URL again (the disk cache).
 * - Phone viewer: `/thin` in Debian's Chromium (playwright-core), `window.__vantage.thin.goTo(position, heading)`
 *   to viewpoints nearby; its `ms` is from the call to the new viewpoint's full panorama on screen (H4's hook).
 */
import fs from 'node:fs';
import path from 'node:path';
import type { Page } from 'playwright-core';
import { launchChromium } from '../../../playwright/support/launch.ts';
import { buildWebIfStale, startServer } from '../../../playwright/support/fixture.ts';
import { panoramaSearch } from '@vantage/panorama/names';

type V3 = [number, number, number];
export interface HttpRow { what: string; projection: string; width: number; height: number; status: number; seconds: number; bytes: number; stats: string | null }
export interface ThinRow { what: string; ms: number; images: number; payloadRequests: number; /** What the viewer asked for last: projection and size. */ image: string }

type ThinHook = {
  ready: Promise<void>; goTo(p: V3, heading?: number): Promise<{ ms: number }>; loadedImages(): number;
  pointPayloadRequests(): number; panoramaUrl(): string | null; firstImageMs?(): number | null; error?(): string | null;
};
type W = { __vantage: { thin: ThinHook } };

async function get(url: string): Promise<{ status: number; seconds: number; bytes: number; stats: string | null }> {
  const t0 = performance.now();
  const r = await fetch(url);
  const body = new Uint8Array(await r.arrayBuffer());
  const seconds = (performance.now() - t0) / 1000;
  if (r.status !== 200) throw new Error(`GET ${url}: ${r.status} ${new TextDecoder().decode(body).slice(0, 300)}`);
  return { status: r.status, seconds, bytes: body.length, stats: r.headers.get('x-vantage-panorama') };
}

/** `http`: two viewpoints for the API requests; `thin`: where the phone viewer opens, then where it goes (others). */
export async function endToEnd(storeDir: string, dataset: string, at: { http: [V3, V3]; thin: V3[] }, log: (s: string) => void): Promise<{ http: HttpRow[]; thin: ThinRow[]; firstImageMs: number | null }> {
  buildWebIfStale();
  // The server's panorama disk cache outlives a run: without this a second run's "cold" would be a cache hit.
  fs.rmSync(path.join(storeDir, 'cache', 'panoramas'), { recursive: true, force: true });
  const server = await startServer(storeDir);
  const http: HttpRow[] = [];
  const thin: ThinRow[] = [];
  let firstImageMs: number | null = null;
  try {
    const [a, b] = at.http;
    const url = (projection: 'ods' | 'equirect', position: V3, heading: number) => {
      const [width, height] = projection === 'ods' ? [2360, 3200] : [4096, 2048];
      return { width, height, url: `${server.url}/api/panoramas?${panoramaSearch({ datasets: [dataset], position, heading, projection, width, height })}` };
    };
    const steps: [string, 'ods' | 'equirect', V3, number][] = [
      ['cold (server\'s first render)', 'ods', a, 0],
      ['warm: new heading', 'ods', a, 90],
      ['warm: new position', 'ods', b, 90],
      ['same URL again (disk cache)', 'ods', b, 90],
      ['warm: new heading', 'equirect', a, 180],
      ['warm: new position', 'equirect', b, 270],
    ];
    for (const [what, projection, p, h] of steps) {
      const u = url(projection, p, h);
      const r = await get(u.url);
      http.push({ what, projection, width: u.width, height: u.height, ...r });
      log(`http ${projection} ${what}: ${r.seconds.toFixed(3)} s, ${r.bytes} B`);
    }

    const browser = await launchChromium();
    try {
      // A phone-sized page (the thin viewer's audience); SwiftShader WebGL2 draws the image.
      const context = await browser.newContext({ viewport: { width: 390, height: 844 }, deviceScaleFactor: 2, isMobile: true, hasTouch: true });
      const page: Page = await context.newPage();
      const errors: string[] = [];
      page.on('pageerror', (e) => errors.push(e.message));
      const [start, ...next] = at.thin;
      await page.goto(`${server.url}/thin#ds=${dataset}&pos=${start.join(',')}&heading=0`);
      await page.waitForFunction(() => !!(globalThis as unknown as W).__vantage?.thin, null, { timeout: 60_000 });
      await page.evaluate(() => (globalThis as unknown as W).__vantage.thin.ready);
      firstImageMs = await page.evaluate(() => (globalThis as unknown as W).__vantage.thin.firstImageMs?.() ?? null);
      for (const [i, p] of next.entries()) {
        const heading = 30 + 70 * i;
        const r = await page.evaluate(([p, h]) => (globalThis as unknown as W).__vantage.thin.goTo(p as V3, h as number), [p, heading] as const);
        const images = await page.evaluate(() => (globalThis as unknown as W).__vantage.thin.loadedImages());
        const payloadRequests = await page.evaluate(() => (globalThis as unknown as W).__vantage.thin.pointPayloadRequests());
        const last = await page.evaluate(() => (globalThis as unknown as W).__vantage.thin.panoramaUrl());
        const q = new URL(last ?? '/', server.url).searchParams;
        const image = last ? `${q.get('projection') ?? 'equirect'} ${q.get('width') ?? '?'}×${q.get('height') ?? '?'}` : 'none';
        thin.push({ what: `goTo viewpoint ${i + 1} (new position, heading ${heading}°)`, ms: r.ms, images, payloadRequests, image });
        log(`thin goTo ${i + 1}: ${r.ms.toFixed(0)} ms`);
      }
      if (errors.length) throw new Error(`the phone viewer had page errors: ${errors.join('; ')}`);
      await context.close();
    } finally {
      await browser.close();
    }
  } finally {
    await server.close();
  }
  return { http, thin, firstImageMs };
}
