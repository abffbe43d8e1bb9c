/**
 * The web app shell in Debian's Chromium against the real server: sign in (a wrong password shows the error),
 * the library (cards, thumbnails when the server makes them, search), a workspace with a dataset, a share
 * link opened in a second browser context, an upload of a real LAZ file cut off mid-way, resumed after a
 * reload, ingested with visible progress and then in the library; a job (a test-only slow node) paused,
 * resumed and cancelled from its dialog; an upload over the user's quota refused with the quota message; sign out.
 */
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import type { Browser, BrowserContext, Page, Route } from 'playwright-core';
import { z } from 'zod';
import { builtinRegistry, defineNode } from '@vantage/pipeline';
import { Store } from '@vantage/store';
import { launchChromium } from './support/launch.ts';
import { REPO, buildWebIfStale, startServer, vantage } from './support/fixture.ts';

const SHARED = process.env.VANTAGE_SHARED_DATA ?? path.resolve(REPO, '../shared/data');
const LAZ = path.join(SHARED, 'pdal/autzen_trim.laz'); // 110,000 points, 600 kB, WKT CRS (MANIFEST.md)
const LAKE = path.join(SHARED, 'lastools/lake.laz'); // no CRS
const PASSWORD = 'correct horse battery';

type UploadInfo = { file: string; phase: string; sent: number; id: string | null; error: string | null; resumedAt: number | null; state: { status: string; dataset?: string } | null };
type Hook = {
  error: string | null; stats(): { frames: number };
  app: { uploads(): UploadInfo[]; uploadSettings: { chunkSize: number; retryDelays: number[] } };
};
declare const window: { __vantage: Hook };

let tmp: string, server: Awaited<ReturnType<typeof startServer>>, browser: Browser, ctx: BrowserContext, page: Page;
let alice: { id: string };

/**
 * Test only (registered in this file's server, never in the product): passes every point on, marked, after
 * waiting `waitMs` per package in 50 ms steps, each a checkpoint of the engine's contract (a paused run
 * waits there, a stopped one throws there): a job that runs long enough to be paused, resumed and cancelled.
 */
const slowFilter = defineNode({
  type: 'filters.slowtest',
  kind: 'filter',
  description: 'Test only: every point passed on with waited = 1, after a wait per package',
  options: z.object({ waitMs: z.number().int().min(0).max(600_000).default(60_000).describe('wait per package (ms)') }).strict(),
  inputs: { in: 'points' },
  outputs: { out: 'points' },
  requires: [],
  produces: ['waited'],
  create(o) {
    return {
      open(inputs) {
        const dims = inputs.in.dimensions.filter((d) => d.name !== 'waited');
        dims.push({ name: 'waited', type: 'u8', description: '1: passed the test filter' });
        return { out: { ...inputs.in, dimensions: dims } };
      },
      async run(io) {
        for await (const pkg of io.input()) {
          for (let t = 0; t < o.waitMs; t += 50) {
            io.report('waiting', t / o.waitMs);
            await new Promise((r) => setTimeout(r, 50));
            await io.checkpoint();
          }
          pkg.attributes.waited = new Uint8Array(pkg.count).fill(1);
          await io.emit(pkg);
        }
      },
    };
  },
});

/** The plan the slow node runs in (a process of the test's own pipelines folder). */
const SLOW_PLAN = {
  name: 'Slow test', description: 'Reads a dataset, waits, stores a layer (test only).',
  nodes: [
    { id: 'read', type: 'readers.las', options: {} },
    { id: 'slow', type: 'filters.slowtest', options: { waitMs: 60_000 } },
    { id: 'write', type: 'writers.las', options: {} },
  ],
  connections: [{ from: 'read', to: 'slow' }, { from: 'slow', to: 'write' }],
};

beforeAll(async () => {
  buildWebIfStale();
  tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-app-'));
  const store = path.join(tmp, 'store');
  for (const name of ['harbour', 'quarry']) {
    const scene = path.join(tmp, `${name}.laz`);
    vantage(['generate', '--points', '60000', '--seed', name === 'harbour' ? '1' : '2', '--out', scene]);
    vantage(['ingest', scene, '--into', store, '--dataset', name, '--workers', '1']);
  }
  const procDir = path.join(tmp, 'pipelines');
  fs.mkdirSync(procDir);
  fs.writeFileSync(path.join(procDir, 'slow.json'), JSON.stringify(SLOW_PLAN));
  server = await startServer(store, { registry: builtinRegistry().register(slowFilter as never), pipelineDirs: [path.join(REPO, 'pipelines'), procDir] });
  alice = await server.access.users.create({ username: 'alice', password: PASSWORD, displayName: 'Alice' });
  // harbour: Alice's and private; quarry: public (what a visitor sees before signing in).
  await server.access.datasets.set('harbour', { owner: alice.id, public: false });
  await server.access.datasets.set('quarry', { public: true });
  browser = await launchChromium();
  ctx = await browser.newContext({ viewport: { width: 1100, height: 760 } });
  page = await ctx.newPage();
  page.on('pageerror', (e) => console.error('[pageerror]', e.message));
}, 180_000);

afterAll(async () => {
  await browser?.close();
  await server?.close();
  if (tmp) fs.rmSync(tmp, { recursive: true, force: true });
});

const csrf = async (p: Page) => (await (await p.request.get(`${server.url}/api/auth/me`)).json()).csrfToken as string;
const wsId = async () => ((await (await page.request.get(`${server.url}/api/workspaces`)).json()).workspaces as { id: string }[])[0].id;
const cardIds = (p: Page) => p.$$eval('#dataset-cards .vt-card', (cs) => cs.map((c) => (c as HTMLElement).dataset.id));

describe('web app', () => {
  it('signs in: a wrong password shows the error, the right one the user menu and her datasets', async () => {
    await page.goto(`${server.url}/#library`);
    await page.waitForSelector('#library:not([hidden]) .vt-card');
    expect(await cardIds(page)).toEqual(['quarry']);
    await page.click('#user-button');
    await page.fill('#signin-user', 'alice');
    await page.fill('#signin-password', 'wrong password!');
    await page.click('#signin-submit');
    await page.waitForFunction(() => document.querySelector('#signin-dialog .vt-dialog-msg')?.textContent === 'Wrong username or password.');
    expect(await page.inputValue('#signin-password')).toBe('');
    await page.fill('#signin-password', PASSWORD);
    await page.keyboard.press('Enter');
    await page.waitForSelector('#signin-dialog', { state: 'detached' });
    expect(await page.textContent('#user-button')).toContain('Alice');
    await page.waitForFunction(() => document.querySelectorAll('#dataset-cards .vt-card').length === 2);
    expect((await cardIds(page)).sort()).toEqual(['harbour', 'quarry']);
    await page.click('#user-button');
    expect(await page.isVisible('#menu-signout')).toBe(true);
    expect(await page.isVisible('#menu-users')).toBe(false); // not an administrator
    await page.keyboard.press('Escape');
  });

  it('library cards show the dataset facts, thumbnails where the server has them, and the search filters', async () => {
    const card = await page.$eval('.vt-card[data-id="harbour"]', (c) => c.textContent);
    expect(card).toContain('harbour');
    expect(card).toMatch(/Points\s*60 k/);
    expect(card).toMatch(/Owner\s*Alice/);
    // Every card says who may see it; a public dataset nobody owns shows no empty owner.
    const badge = (id: string) => page.$eval(`.vt-card[data-id="${id}"] .vt-badge`, (b) => b.textContent);
    expect(await badge('harbour')).toBe('Private');
    expect(await badge('quarry')).toBe('Public');
    const quarry = await page.$eval('.vt-card[data-id="quarry"]', (c) => c.textContent);
    expect(quarry).not.toContain('Owner');
    // The thumbnail rendered at ingest: the image loads (decoded, with a size).
    await page.waitForFunction(() => { const i = document.querySelector<HTMLImageElement>('.vt-card[data-id="harbour"] img.vt-thumb'); return !!i && i.complete && i.naturalWidth > 0; });
    await page.fill('#lib-search', 'alice');
    expect(await cardIds(page)).toEqual(['harbour']); // the owner is searched too
    await page.fill('#lib-search', 'quar');
    expect(await cardIds(page)).toEqual(['quarry']);
    await page.fill('#lib-search', 'nothing like it');
    expect(await cardIds(page)).toEqual([]);
    expect(await page.textContent('#lib-status')).toContain('No dataset matches');
    await page.fill('#lib-search', '');
    await page.selectOption('#lib-sort', 'name');
    expect(await cardIds(page)).toEqual(['harbour', 'quarry']);
  });

  let shareUrl = '';
  it('creates a workspace, adds a dataset, and makes a view link', async () => {
    await page.fill('#ws-new-name', 'Survey 2026');
    await page.click('#ws-create');
    await page.waitForSelector('.vt-ws-item:has-text("Survey 2026")');
    await page.click('.vt-card[data-id="harbour"] .vt-add-ws');
    await page.click('#add-ws-submit');
    await page.waitForSelector('.vt-ws-item:has-text("Survey 2026") li[data-dataset="harbour"]');
    const ws = (await (await page.request.get(`${server.url}/api/workspaces`)).json()).workspaces as { name: string; datasets: string[] }[];
    expect(ws.map((w) => [w.name, w.datasets])).toEqual([['Survey 2026', ['harbour']]]);
    await page.click('.vt-ws-item:has-text("Survey 2026") .vt-ws-share');
    await page.fill('#share-days', '7');
    await page.click('#share-create');
    shareUrl = await (await page.waitForSelector('#share-url')).inputValue();
    expect(shareUrl).toMatch(new RegExp(`^${server.url}/#share=vl_`));
    expect(await page.$$eval('#share-links li[data-id]', (l) => l.length)).toBe(1);
    await page.keyboard.press('Escape');
    await page.waitForSelector('#share-dialog', { state: 'detached' });
  });

  it('the share link opens the private dataset\'s workspace in another browser context', async () => {
    const other = await browser.newContext({ viewport: { width: 800, height: 600 } });
    try {
      const p = await other.newPage();
      await p.goto(shareUrl);
      await p.waitForFunction(() => window.__vantage && (window.__vantage.error || window.__vantage.stats().frames > 0), null, { timeout: 60_000 });
      expect(await p.evaluate(() => window.__vantage.error)).toBeNull();
      expect(await p.textContent('#nav-workspace')).toBe('Survey 2026');
      expect(await p.textContent('#user-button')).toBe('Sign in');
      // Without the link the dataset stays private.
      expect((await p.request.get(`${server.url}/api/datasets/harbour`)).status()).toBe(404);
    } finally { await other.close(); }
  });

  it('an edit link opened by a signed-in user joins the workspace', async () => {
    await server.access.users.create({ username: 'carol', password: PASSWORD });
    const r = await page.request.post(`${server.url}/api/workspaces/${await wsId()}/links`, {
      headers: { 'X-CSRF-Token': await csrf(page) }, data: { scope: 'edit' },
    });
    expect(r.status()).toBe(201);
    const { token } = await r.json() as { token: string };
    const other = await browser.newContext({ viewport: { width: 800, height: 600 } });
    try {
      expect((await other.request.post(`${server.url}/api/auth/login`, { data: { username: 'carol', password: PASSWORD } })).status()).toBe(200);
      const p = await other.newPage();
      await p.goto(`${server.url}/#share=${token}`);
      await p.waitForFunction(() => window.__vantage && (window.__vantage.error || window.__vantage.stats().frames > 0), null, { timeout: 60_000 });
      expect(await p.evaluate(() => window.__vantage.error)).toBeNull();
      expect(await p.textContent('#user-button')).toContain('carol');
      await p.click('#nav-library');
      await p.waitForSelector('.vt-ws-item:has-text("Survey 2026")');
      expect(await p.textContent('.vt-ws-item:has-text("Survey 2026")')).toContain('(edit)');
    } finally { await other.close(); }
  });

  it('the rights dialog makes a dataset public and private again', async () => {
    await page.click('.vt-card[data-id="harbour"] .vt-rights');
    await page.waitForFunction(() => /Owner: /.test(document.querySelector('#rights-dialog')?.textContent ?? ''));
    expect(await page.isChecked('#rights-public')).toBe(false);
    const anonymous = async () => (await fetch(`${server.url}/api/datasets/harbour`)).status;
    expect(await anonymous()).toBe(404);
    await page.check('#rights-public');
    await page.waitForSelector('.vt-toast:has-text("harbour.laz is public")');
    expect(await anonymous()).toBe(200);
    await page.uncheck('#rights-public');
    await page.waitForSelector('.vt-toast:has-text("harbour.laz is private")');
    expect(await anonymous()).toBe(404);
    expect(await page.textContent('#rights-owner')).toBe('Owner: alice');
    // A grant by username: a name nobody has is said so; carol's grant lists her and can be taken away.
    await page.fill('#grant-user', 'nobody-here');
    await page.click('#grant-add');
    await page.waitForFunction(() => document.querySelector('#rights-dialog .vt-dialog-msg')?.textContent === 'There is no user named “nobody-here”.');
    await page.fill('#grant-user', 'carol');
    await page.selectOption('#grant-level', 'view');
    await page.click('#grant-add');
    await page.waitForSelector('#rights-grants li[data-user="carol"]');
    const carol = (await server.access.users.byName('carol'))!.id;
    expect((await server.access.datasets.acl('harbour')).grants).toEqual([{ user: carol, username: 'carol', level: 'view' }]);
    await page.click('#rights-grants li[data-user="carol"] button');
    await page.waitForSelector('#rights-grants li[data-user="carol"]', { state: 'detached' });
    expect((await server.access.datasets.acl('harbour')).grants).toEqual([]);
    await page.keyboard.press('Escape');
    await page.waitForSelector('#rights-dialog', { state: 'detached' });
  });

  it('runs a process on a dataset from its description and opens the result layer in the viewer', async () => {
    await page.click('.vt-card[data-id="harbour"] .vt-process');
    await page.waitForSelector('#proc-select option[value="outliers"]', { state: 'attached' });
    await page.selectOption('#proc-select', 'outliers');
    // The twin inputs: the dataset preselected, the layer named; the file paths and the store are not asked.
    expect(await page.inputValue('#proc-read-dataset')).toBe('harbour');
    expect(await page.inputValue('#proc-write-layer')).toBe('outliers');
    expect(await page.$('#proc-read-path')).toBeNull();
    expect(await page.$('#proc-write-store')).toBeNull();
    expect(await page.inputValue('#proc-outliers-k')).toBe('8'); // the plan's default
    await page.fill('#proc-write-layer', 'sor');
    await page.click('#proc-run');
    await page.waitForSelector('#job-dialog[data-status="successful"]', { timeout: 60_000 }).catch(async (e) => { console.log('JOB', await page.textContent('#job-dialog').catch(() => null), await page.textContent('#process-dialog').catch(() => null)); throw e; });
    expect(await page.getAttribute('#job-progress', 'value')).toBe('100');
    await page.click('#job-open');
    await page.waitForFunction(() => window.__vantage.error || window.__vantage.stats().frames > 0, null, { timeout: 30_000 });
    expect(await page.evaluate(() => window.__vantage.error)).toBeNull();
    const view = await page.evaluate(() => (window.__vantage as unknown as { view(): { ds: string; style: string; classAttr: string; attribute: string } }).view());
    expect(view.ds).toBe('harbour');
    expect(view.style === 'classification' ? view.classAttr : view.attribute).toMatch(/^sor\./);
    expect(await page.isHidden('#library')).toBe(true);
    await page.click('#nav-library');
    await page.waitForSelector('#library:not([hidden]) .vt-card');
    // Back to the same dataset: the viewer as it was (no new page, the layer's colouring kept).
    await page.evaluate(() => { (window as unknown as { marker: number }).marker = 1; });
    await page.click('.vt-card[data-id="harbour"] .vt-open');
    await page.waitForSelector('#library', { state: 'hidden' });
    const again = await page.evaluate(() => (window.__vantage as unknown as { view(): { style: string; classAttr: string; attribute: string } }).view());
    expect(again.style === 'classification' ? again.classAttr : again.attribute).toMatch(/^sor\./);
    expect(await page.evaluate(() => (window as unknown as { marker?: number }).marker)).toBe(1);
    expect(page.url()).toContain('ds=harbour');
    await page.click('#nav-library');
    await page.waitForSelector('#library:not([hidden]) .vt-card');
    // The job stays listed under the user's recent jobs.
    await page.click('.vt-card[data-id="harbour"] .vt-process');
    await page.waitForSelector('#proc-jobs li[data-job]', { state: 'attached' });
    expect(await page.textContent('#proc-jobs li[data-job]')).toMatch(/^outliers: successful/);
    await page.keyboard.press('Escape');
  });

  it('pauses, resumes and cancels a job from its dialog', async () => {
    await page.click('.vt-card[data-id="harbour"] .vt-process');
    await page.waitForSelector('#proc-select option[value="slow"]', { state: 'attached' });
    await page.selectOption('#proc-select', 'slow');
    await page.waitForSelector('#proc-write-layer');
    expect(await page.inputValue('#proc-read-dataset')).toBe('harbour');
    await page.fill('#proc-write-layer', 'slowtest');
    await page.click('#proc-run');
    await page.waitForSelector('#job-dialog[data-status="running"]', { timeout: 30_000 });
    const job = async () => {
      const jobs = (await (await page.request.get(`${server.url}/jobs?limit=10`)).json()).jobs as { jobID: string; processID: string }[];
      const id = jobs.find((j) => j.processID === 'slow')!.jobID;
      return (await (await page.request.get(`${server.url}/jobs/${id}`)).json()) as { status: string; 'vantage:state'?: string };
    };
    await page.click('#job-pause');
    await page.waitForSelector('#job-dialog[data-status="paused"]');
    expect(await page.textContent('#job-status')).toMatch(/^paused/);
    expect((await job())['vantage:state']).toBe('paused');
    expect(await page.isVisible('#job-resume')).toBe(true);
    expect(await page.isHidden('#job-pause')).toBe(true);
    await page.click('#job-resume');
    await page.waitForSelector('#job-dialog[data-status="running"]');
    expect((await job())['vantage:state']).not.toBe('paused');
    await page.click('#job-cancel');
    await page.waitForSelector('#job-dialog[data-status="dismissed"]', { timeout: 20_000 });
    expect(await page.textContent('#job-status')).toMatch(/^dismissed/);
    expect((await job()).status).toBe('dismissed');
    expect(await page.isHidden('#job-cancel')).toBe(true);
    expect(await page.isHidden('#job-open')).toBe(true);
    // Nothing stored: the cancelled job's layer was never committed.
    const info = await (await page.request.get(`${server.url}/api/datasets/harbour`)).json() as { layers?: { name: string }[] };
    expect((info.layers ?? []).map((l) => l.name)).not.toContain('slowtest');
    await page.keyboard.press('Escape');
  }, 60_000);

  it.skipIf(!fs.existsSync(LAZ))('an upload over the quota ends with the quota message in the dialog and nothing in the library', async () => {
    // A server of its own with a 100 kB quota over an empty store (the file is 600 kB).
    const dir = path.join(tmp, 'quota-store');
    Store.open(dir, { create: true }).close();
    const small = await startServer(dir, { quotaBytes: 100_000 });
    const c = await browser.newContext({ viewport: { width: 1100, height: 760 } });
    try {
      await small.access.users.create({ username: 'carol', password: PASSWORD, displayName: 'Carol' });
      expect((await c.request.post(`${small.url}/api/auth/login`, { data: { username: 'carol', password: PASSWORD } })).status()).toBe(200);
      const p = await c.newPage();
      await p.goto(`${small.url}/#library`);
      await p.waitForSelector('#library:not([hidden])');
      await p.click('#lib-upload');
      await p.setInputFiles('#upload-input', LAZ);
      await p.waitForSelector('#upload-pending .vt-up-found');
      await p.click('#upload-start');
      await p.waitForFunction(() => window.__vantage.app.uploads().some((u) => u.phase === 'failed' || u.phase === 'published'), null, { timeout: 20_000 });
      const u = await p.evaluate(() => window.__vantage.app.uploads()[0]);
      expect(u.phase).toBe('failed');
      const line = await p.textContent('#upload-list li[data-file="autzen_trim.laz"] .vt-up-error');
      expect(line).toBe(u.error);
      expect(line).toMatch(new RegExp(`^Over your storage quota: uploading ${fs.statSync(LAZ).size} bytes would take you over your quota of 100000 bytes`));
      await p.keyboard.press('Escape');
      // Nothing published, nothing kept.
      expect(await p.$$('#dataset-cards .vt-card')).toHaveLength(0);
      expect((await (await c.request.get(`${small.url}/api/datasets`)).json()).datasets).toEqual([]);
      expect(fs.existsSync(path.join(dir, 'files', 'carol')) ? fs.readdirSync(path.join(dir, 'files', 'carol')) : []).toEqual([]);
    } finally {
      await c.close();
      await small.close();
    }
  }, 40_000);

  it.skipIf(!fs.existsSync(LAZ))('uploads a LAZ file cut off mid-way, resumes it after a reload, shows the ingest and the new dataset', async () => {
    const chunk = 64 * 1024;
    const setSmallChunks = () => page.evaluate((c) => { const s = window.__vantage.app.uploadSettings; s.chunkSize = c; s.retryDelays = [200]; }, chunk);
    await setSmallChunks();
    // The network goes away after three chunks: every later PATCH fails as a lost connection would.
    let patches = 0, cut = 0;
    const cutter = (route: Route) => {
      if (route.request().method() !== 'PATCH') return route.continue();
      if (++patches <= 3) return route.continue();
      cut++;
      return route.abort('internetdisconnected');
    };
    await page.route('**/api/uploads/*', cutter);
    await page.click('#lib-upload');
    await page.setInputFiles('#upload-input', LAZ);
    await page.waitForSelector('#upload-pending .vt-up-found');
    expect(await page.textContent('#upload-pending .vt-up-found')).toContain('CRS in the file');
    await page.click('#upload-start');
    await page.waitForFunction(() => window.__vantage.app.uploads().some((u) => u.phase === 'offline'), null, { timeout: 20_000 });
    expect(cut).toBeGreaterThan(0);
    const before = await page.evaluate(() => window.__vantage.app.uploads()[0]);
    expect(before.sent).toBe(3 * chunk);
    expect(await page.textContent('#upload-list .vt-up-status')).toContain('Connection lost');
    expect(await page.textContent('#nav-upload')).toMatch(/^Upload \d+ %$/); // seen with the dialog closed too
    await page.unroute('**/api/uploads/*', cutter);

    // A reload: the upload is listed as unfinished; picking the file again resumes it at the server's offset.
    // Leaving with an upload unfinished asks first (beforeunload): leave.
    let asked = '';
    page.once('dialog', (d) => { asked = d.type(); void d.accept(); });
    await page.reload();
    expect(asked).toBe('beforeunload');
    await page.waitForSelector('#library:not([hidden])');
    await setSmallChunks();
    await page.click('#lib-upload');
    await page.waitForSelector('#upload-resumable li[data-file="autzen_trim.laz"]');
    await page.setInputFiles('#upload-input', LAZ);
    await page.waitForSelector('#upload-pending .vt-up-found');
    await page.click('#upload-start');
    await page.waitForFunction(() => window.__vantage.app.uploads().some((u) => u.phase !== 'waiting' && u.phase !== 'uploading'), null, { timeout: 30_000 });
    const resumed = await page.evaluate(() => window.__vantage.app.uploads()[0]);
    expect(resumed.error).toBeNull();
    expect(resumed.resumedAt).toBe(3 * chunk); // nothing sent twice
    // Ingest progress shows (stage / points), then the dataset is published and appears in the library.
    const seen = new Set<string>();
    const deadline = Date.now() + 40_000;
    for (;;) {
      const u = await page.evaluate(() => window.__vantage.app.uploads()[0]);
      const line = await page.textContent('#upload-list .vt-up-status');
      if (line) seen.add(line);
      if (u.phase === 'published' || u.phase === 'failed' || Date.now() > deadline) break;
      await page.waitForTimeout(100);
    }
    const done = await page.evaluate(() => window.__vantage.app.uploads()[0]);
    expect(done.error).toBeNull();
    expect(done.phase).toBe('published');
    expect([...seen].some((l) => l !== 'Published' && !l.startsWith('Uploading'))).toBe(true);
    const id = done.state!.dataset!;
    await page.keyboard.press('Escape');
    await page.waitForSelector(`.vt-card[data-id="${id}"]`);
    const card = await page.$eval(`.vt-card[data-id="${id}"]`, (c) => c.textContent);
    expect(card).toMatch(/Points\s*110 k/);
    expect(card).toMatch(/Area\s*[\d,.]+ (m²|km²)/); // its CRS (WKT, US feet) gives the area
    expect(card).not.toContain('no CRS');
    await page.waitForSelector('.vt-toast:has-text("published")');
  }, 90_000);

  it.skipIf(!fs.existsSync(LAZ))('refuses a file that is not LAS/LAZ and a bad EPSG code at once, and shows a failed ingest per file', async () => {
    await page.click('#lib-upload');
    await page.setInputFiles('#upload-input', [
      { name: 'notes.laz', mimeType: 'application/octet-stream', buffer: Buffer.from('these are my notes, not a point cloud') },
      // A LAZ file cut after its header: the browser reads a sound header, the server's check finds the points missing.
      { name: 'cut.laz', mimeType: 'application/octet-stream', buffer: fs.readFileSync(LAZ).subarray(0, 200_000) },
    ]);
    await page.waitForSelector('#upload-pending li[data-file="notes.laz"] .vt-up-error');
    expect(await page.textContent('#upload-pending li[data-file="notes.laz"] .vt-up-error')).toMatch(/^Not a LAS\/LAZ file: notes\.laz: signature: expected "LASF"/);
    await page.waitForSelector('#upload-pending li[data-file="cut.laz"] .vt-up-found');
    if (fs.existsSync(LAKE)) {
      // A file without a CRS: said so, with the EPSG field to give one (then taken out of this batch).
      await page.setInputFiles('#upload-input', LAKE);
      await page.waitForSelector('#upload-pending li[data-file="lake.laz"] .vt-up-missing');
      expect(await page.getAttribute('#upload-pending li[data-file="lake.laz"] .vt-up-crs', 'placeholder')).toMatch(/^EPSG code/);
      await page.click('#upload-pending li[data-file="lake.laz"] button:has-text("Remove")');
    }
    await page.fill('#upload-pending li[data-file="cut.laz"] .vt-up-crs', 'Lambert');
    await page.click('#upload-start');
    expect(await page.textContent('#upload-dialog .vt-dialog-msg')).toBe('cut.laz: “Lambert” is not an EPSG code (a number such as 25832).');
    await page.fill('#upload-pending li[data-file="cut.laz"] .vt-up-crs', '');
    await page.click('#upload-start');
    await page.waitForFunction(() => window.__vantage.app.uploads().some((u) => u.file === 'cut.laz' && (u.phase === 'failed' || u.phase === 'published')), null, { timeout: 30_000 });
    const u = await page.evaluate(() => window.__vantage.app.uploads().find((x) => x.file === 'cut.laz')!);
    expect(u.phase).toBe('failed');
    expect(await page.textContent('#upload-list li[data-file="cut.laz"] .vt-up-error')).toBe(u.error);
    expect(u.error!.length).toBeGreaterThan(10);
    expect(await page.$('#upload-list li[data-file="notes.laz"]')).toBeNull(); // never sent
    await page.keyboard.press('Escape');
  }, 40_000);

  it('changes the password (the wrong current one is refused)', async () => {
    await page.click('#user-button');
    await page.click('#menu-password');
    await page.fill('#pw-current', 'not my password');
    await page.fill('#pw-new', 'a much longer secret');
    await page.fill('#pw-again', 'a much longer secret');
    await page.click('#pw-submit');
    await page.waitForFunction(() => document.querySelector('#password-dialog .vt-dialog-msg')?.textContent === 'The current password is wrong.');
    await page.fill('#pw-current', PASSWORD);
    await page.click('#pw-submit');
    await page.waitForSelector('#password-dialog', { state: 'detached' });
    expect(await server.access.users.authenticate('alice', 'a much longer secret')).toBeTruthy();
  });

  it('an administrator creates and disables a user', async () => {
    await server.access.users.create({ username: 'root', password: PASSWORD, role: 'admin' });
    const admin = await browser.newContext({ viewport: { width: 1000, height: 700 } });
    try {
      const p = await admin.newPage();
      await p.goto(`${server.url}/#library`);
      await p.click('#user-button');
      await p.fill('#signin-user', 'root');
      await p.fill('#signin-password', PASSWORD);
      await p.click('#signin-submit');
      await p.waitForSelector('#signin-dialog', { state: 'detached' });
      await p.click('#user-button');
      await p.click('#menu-users');
      await p.waitForSelector('#users-table tr[data-user="alice"]');
      await p.fill('#nu-name', 'bob');
      await p.fill('#nu-password', 'short');
      await p.click('#nu-create');
      await p.waitForFunction(() => /password/.test(document.querySelector('#users-dialog .vt-dialog-msg')?.textContent ?? ''));
      await p.fill('#nu-password', 'bobs long password');
      await p.click('#nu-create');
      await p.waitForSelector('#users-table tr[data-user="bob"]');
      expect(await p.isDisabled('#users-table tr[data-user="root"] select.vt-role')).toBe(true); // not one's own
      await p.selectOption('#users-table tr[data-user="carol"] select.vt-role', 'admin');
      await p.waitForSelector('.vt-toast:has-text("carol is now an administrator")');
      expect((await server.access.users.byName('carol'))!.role).toBe('admin');
      await p.click('#users-table tr[data-user="bob"] button');
      await p.click('#confirm-yes');
      await p.waitForSelector('#users-table tr[data-user="bob"]', { state: 'detached' }); // the list holds active users
      expect(await server.access.users.authenticate('bob', 'bobs long password')).toBeFalsy();
    } finally { await admin.close(); }
  });

  it('renames a workspace, removes its dataset and deletes it', async () => {
    const item = '.vt-ws-item:has-text("Survey 2026")';
    await page.click(`${item} .vt-ws-rename`);
    await page.fill('#ws-rename-input', 'Survey final');
    await page.click('#ws-rename-submit');
    await page.waitForSelector('.vt-ws-item:has-text("Survey final")');
    const final = '.vt-ws-item:has-text("Survey final")';
    await page.click(`${final} li[data-dataset="harbour"] button`);
    await page.waitForSelector(`${final} li[data-dataset="harbour"]`, { state: 'detached' });
    expect(await page.isDisabled(`${final} .vt-ws-open`)).toBe(true); // nothing to show
    await page.click(`${final} .vt-ws-delete`);
    await page.click('#confirm-yes');
    await page.waitForSelector(final, { state: 'detached' });
    expect((await (await page.request.get(`${server.url}/api/workspaces`)).json()).workspaces).toEqual([]);
  });

  it('on a phone the top bar folds to its Vantage button', async () => {
    const phone = await browser.newContext({ viewport: { width: 390, height: 844 }, isMobile: true, hasTouch: true });
    try {
      const p = await phone.newPage();
      await p.goto(`${server.url}/#library`);
      await p.waitForSelector('#library:not([hidden]) .vt-card');
      expect(await p.isHidden('#topbar-items')).toBe(true);
      expect(await p.getAttribute('#brand', 'aria-expanded')).toBe('false');
      await p.tap('#brand');
      expect(await p.isVisible('#nav-library')).toBe(true);
      expect(await p.getAttribute('#brand', 'aria-expanded')).toBe('true');
      const box = (await p.$('#user-button'))!.boundingBox();
      expect((await box)!.height).toBeGreaterThanOrEqual(36); // thumb-sized
      // The viewer's tools fold behind one thumb-sized Tools button; the list is a bottom sheet that closes.
      await p.goto(`${server.url}/#ds=quarry`);
      await p.waitForFunction(() => (window.__vantage as unknown as { tools: unknown }).tools, null, { timeout: 30_000 });
      expect(await p.isHidden('#tool-point')).toBe(true);
      const toggle = (await (await p.$('#tools-toggle'))!.boundingBox())!;
      expect(Math.min(toggle.height, toggle.width)).toBeGreaterThanOrEqual(44);
      expect(await p.getAttribute('#tools-toggle', 'aria-expanded')).toBe('false');
      await p.tap('#tools-toggle');
      expect(await p.isVisible('#tool-point')).toBe(true);
      expect(await p.getAttribute('#tools-toggle', 'aria-expanded')).toBe('true');
      await p.tap('#tool-list');
      const sheet = (await (await p.$('#tools-side'))!.boundingBox())!;
      expect(sheet.y + sheet.height).toBeGreaterThan(844 - 2); // at the bottom, full width
      expect(sheet.width).toBeGreaterThan(380);
      expect(sheet.height).toBeLessThanOrEqual(844 * 0.45 + 1);
      await p.screenshot({ path: path.join(REPO, '.tmp/playwright/phone-tools-sheet.png') });
      expect(await p.getAttribute('#tools-toggle', 'aria-expanded')).toBe('false'); // the bar folded under the sheet
      await p.tap('#tools-side-close');
      expect(await p.isHidden('#tools-side')).toBe(true);
      await p.screenshot({ path: path.join(REPO, '.tmp/playwright/phone-tools.png') });
    } finally { await phone.close(); }
  });

  it('signs out', async () => {
    await page.click('#user-button');
    await page.click('#menu-signout');
    await page.waitForFunction(() => document.querySelector('#user-button')?.textContent === 'Sign in');
    await page.waitForFunction(() => document.querySelectorAll('#dataset-cards .vt-card').length === 1);
    expect(await cardIds(page)).toEqual(['quarry']);
    expect(await page.isHidden('#workspaces')).toBe(true);
    expect((await (await page.request.get(`${server.url}/api/auth/me`)).json()).user).toBeNull();
  });
});
