/**
 * The tools in the browser against the real server: every measurement tool on clicked (picked) points against
 * a direct computation from the stored coordinates (volume and profile against @vantage/measure run on the
 * store here), annotations (create, edit, a conflict with a second user: keep mine / discard mine), a second
 * user's presence (chip and frustum, gone when they leave) and live edits, and box, lasso, class and attribute
 * range selections exported as LAS, read back with @vantage/las and compared point by point with the store's points.
 */
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import zlib from 'node:zlib';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import type { Browser, BrowserContext, Page } from 'playwright-core';
import { decodeNode } from '@vantage/codec';
import { openPointFile } from '@vantage/las';
import { profile, volume } from '@vantage/measure';
import { Store } from '@vantage/store';
import { launchChromium } from './support/launch.ts';
import { REPO, apiRequest, buildWebIfStale, makeStore, startServer } from './support/fixture.ts';

type V3 = [number, number, number];
type El = { id: string; kind: string; version: number; data: any; result?: any };
declare const window: { __vantage: any };

const SHOTS = path.join(REPO, '.tmp/playwright');
let tmp: string, server: Awaited<ReturnType<typeof startServer>>, browser: Browser, ctx: BrowserContext, page: Page;
let store: Store, DS = '', W = '';
const users: Record<string, { id: string; token: string }> = {};
/** Every stored point (all levels: each point is in exactly one node), and a lookup by position. */
let points: { x: Float64Array; y: Float64Array; z: Float64Array; cls: Uint8Array; intensity: Float64Array; n: number };
const key = (p: readonly number[]) => p.map((v) => v.toFixed(4)).join(',');
let stored: Set<string>;
/** Points of the root node (always drawn): click targets. */
let rootPts: V3[] = [];

/** The API as another user (Bearer token), from the test process. */
const apiAs = (who: string, method: string, p: string, json?: unknown) => apiRequest(server.url, users[who].token, method, p, json);

function readStore(dir: string): void {
  store = Store.open(dir, { create: false });
  const ds = store.listDatasets()[0];
  DS = ds.id;
  const [sx, sy, sz] = ds.scale, [ox, oy, oz] = ds.offset;
  const x: number[] = [], y: number[] = [], z: number[] = [], cls: number[] = [], intensity: number[] = [];
  for (const node of store.nodes(ds.id)) {
    if (!node.numPoints) continue;
    const p = decodeNode(new Uint8Array(zlib.brotliDecompressSync(store.readNodePayload(ds.id, node))));
    for (let i = 0; i < p.count; i++) {
      x.push(p.X[i] * sx + ox); y.push(p.Y[i] * sy + oy); z.push(p.Z[i] * sz + oz); cls.push((p.attributes.classification as Uint8Array)[i]);
      intensity.push(Number((p.attributes.intensity as ArrayLike<number>)[i]));
      if (node.level === 0 && i % 97 === 0) rootPts.push([x[x.length - 1], y[y.length - 1], z[z.length - 1]]);
    }
  }
  points = { x: Float64Array.from(x), y: Float64Array.from(y), z: Float64Array.from(z), cls: Uint8Array.from(cls), intensity: Float64Array.from(intensity), n: x.length };
  stored = new Set();
  for (let i = 0; i < points.n; i++) stored.add(key([points.x[i], points.y[i], points.z[i]]));
}

/** Root points whose projection lies in the middle of the view (clear of the panels), spread apart. */
async function targets(n: number): Promise<{ at: V3; sx: number; sy: number }[]> {
  // Where the canvas itself is under the cursor (no panel over it), in front of the camera.
  const proj: [number, number, number, boolean][] = await page.evaluate((pts) => pts.map((p: V3) => {
    const [x, y, z] = window.__vantage.project(p);
    return [x, y, z, (document as any).elementFromPoint(x, y) === window.__vantage.viewer.renderer.domElement];
  }), rootPts);
  const ok = rootPts.map((at, i) => ({ at, sx: proj[i][0], sy: proj[i][1], z: proj[i][2], free: proj[i][3] }))
    .filter((t) => t.free && t.z > -1 && t.z < 1 && t.sx > 300 && t.sx < 700 && t.sy > 160 && t.sy < 600);
  const out: { at: V3; sx: number; sy: number }[] = [];
  for (const t of ok) if (out.every((o) => Math.hypot(o.sx - t.sx, o.sy - t.sy) > 60)) out.push(t);
  expect(out.length).toBeGreaterThanOrEqual(n);
  // A convex order (by angle round their centre): polygons drawn through them do not cross themselves.
  const pick = out.slice(0, n);
  const cx = pick.reduce((s, t) => s + t.sx, 0) / n, cy = pick.reduce((s, t) => s + t.sy, 0) / n;
  return pick.sort((a, b) => Math.atan2(a.sy - cy, a.sx - cx) - Math.atan2(b.sy - cy, b.sx - cx));
}

/** Use a tool: click the targets, finish (Enter) unless it finishes itself, and return the saved element. */
async function measure(tool: string, n: number, finish: boolean | 'dblclick'): Promise<El> {
  // The last result's panel closed: it covers part of the view.
  const before = await page.evaluate(() => { const id = window.__vantage.tools.panel.shown?.element.id ?? null; window.__vantage.tools.panel.hide(); return id; });
  await page.click(`#tool-${tool}`);
  const ts = await targets(n);
  // A double-click on the last vertex finishes too (its two clicks make one vertex).
  for (const [i, t] of ts.entries()) await (finish === 'dblclick' && i === ts.length - 1 ? page.mouse.dblclick(t.sx, t.sy) : page.mouse.click(t.sx, t.sy));
  if (finish === true) await page.keyboard.press('Enter');
  // The result panel shows the new measurement (or an error line).
  await page.waitForFunction((b) => { const s = window.__vantage.tools.panel.shown; return (s && s.element.id !== b) || document.querySelector('#measure-result .vt-error'); }, before, { timeout: 20_000 });
  const el = await page.evaluate(() => window.__vantage.tools.panel.shown?.element ?? null);
  expect(el, await page.textContent('#measure-result') ?? '').not.toBeNull();
  expect((el as El).data.type).toBe(tool);
  await page.click(`#tool-${tool}`); // off again
  return el as El;
}

/** Each vertex is a stored point (exact: the pick returns the stored doubles). */
const expectStored = (pts: V3[]) => { for (const p of pts) expect(stored.has(key(p)), `picked ${p} is a stored point`).toBe(true); };

beforeAll(async () => {
  fs.mkdirSync(SHOTS, { recursive: true });
  buildWebIfStale();
  tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-tools-'));
  const storeDir = path.join(tmp, 'store');
  makeStore({ points: '120000', scene: path.join(tmp, 'scene.laz'), storeDir });
  readStore(storeDir);
  server = await startServer(storeDir);
  const a = server.access;
  for (const name of ['ann', 'bob']) {
    const u = await a.users.create({ username: name, password: `${name} password 42`, displayName: name === 'ann' ? 'Ann' : 'Bob Builder' });
    users[name] = { id: u.id, token: (await a.users.createToken(u.id, 'test')).token };
  }
  W = (await apiAs('ann', 'POST', '/api/workspaces', { name: 'Site', datasets: [DS] })).body.id;
  expect((await apiAs('ann', 'PUT', `/api/workspaces/${W}/members/${users.bob.id}`, { level: 'edit' })).status).toBe(200);
  browser = await launchChromium();
  ctx = await browser.newContext({ viewport: { width: 1000, height: 700 } });
  expect((await ctx.request.post(`${server.url}/api/auth/login`, { data: { username: 'ann', password: 'ann password 42' } })).status()).toBe(200);
  page = await ctx.newPage();
  page.on('pageerror', (e) => console.error('[pageerror]', e.message));
  page.on('console', (m) => { if (m.type() === 'error') console.error('[browser error]', m.text()); });
  await page.goto(`${server.url}/#ws=${W}`);
  await page.waitForFunction(() => window.__vantage?.tools || window.__vantage?.error, null, { timeout: 60_000 });
  expect(await page.evaluate(() => window.__vantage.error)).toBeNull();
  await page.evaluate(() => window.__vantage.ready);
  await page.evaluate(() => window.__vantage.idle());
}, 180_000);

afterAll(async () => {
  await browser?.close();
  await server?.close();
  store?.close();
  if (tmp) fs.rmSync(tmp, { recursive: true, force: true });
});

describe('measurement tools on picked points', () => {
  it('point, distance, area, height, angle: the stored points, and values computed from them', async () => {
    const pt = await measure('point', 1, false);
    expectStored([pt.data.position]);
    expect(Object.keys(pt.data.attributes)).toContain('classification');
    expect(pt.data.dataset).toBe(DS);
    const csv = await page.evaluate(() => window.__vantage.tools.panel.csvText());
    expect(csv.split('\r\n')[1].split(',').slice(0, 3).map(Number)).toEqual(pt.data.position);

    const d = await measure('distance', 3, true);
    const P: V3[] = d.data.points;
    expect(P).toHaveLength(3);
    expectStored(P);
    const seg = (a: V3, b: V3) => Math.hypot(b[0] - a[0], b[1] - a[1], b[2] - a[2]);
    expect(d.result.length3d).toBeCloseTo(seg(P[0], P[1]) + seg(P[1], P[2]), 9);
    expect(d.result.lengthXY).toBeCloseTo(Math.hypot(P[1][0] - P[0][0], P[1][1] - P[0][1]) + Math.hypot(P[2][0] - P[1][0], P[2][1] - P[1][1]), 9);
    expect(await page.textContent('#measure-result')).toContain(`${d.result.length3d.toLocaleString('en-US', { maximumFractionDigits: 3 })} m`);

    const ar = await measure('area', 4, 'dblclick');
    const Q: V3[] = ar.data.polygon;
    expect(Q).toHaveLength(4);
    expectStored(Q);
    let s = 0;
    // Shoelace relative to the first vertex (projected coordinates are large: products of them lose digits).
    const [x0, y0] = Q[0];
    for (let i = 0; i < Q.length; i++) { const p = Q[i], q = Q[(i + 1) % Q.length]; s += (p[0] - x0) * (q[1] - y0) - (q[0] - x0) * (p[1] - y0); }
    expect(ar.result.areaXY).toBeCloseTo(Math.abs(s) / 2, 6);

    const hd = await measure('height', 2, false);
    expectStored(hd.data.points);
    expect(hd.result.heightDifference).toBeCloseTo(hd.data.points[1][2] - hd.data.points[0][2], 9);

    const an = await measure('angle', 3, false);
    const [A, B, C] = an.data.points as V3[];
    expectStored([A, B, C]);
    const u = [A[0] - B[0], A[1] - B[1], A[2] - B[2]], v = [C[0] - B[0], C[1] - B[1], C[2] - B[2]];
    const deg = (Math.acos((u[0] * v[0] + u[1] * v[1] + u[2] * v[2]) / (Math.hypot(...u) * Math.hypot(...v))) * 180) / Math.PI;
    expect(an.result.angleDeg).toBeCloseTo(deg, 6);

    // Backspace takes the last vertex back, Esc drops the whole line: one 2-vertex line is all that is saved.
    const before = (await apiAs('bob', 'GET', `/api/workspaces/${W}/elements?kind=measurement`)).body.elements.length;
    await page.evaluate(() => window.__vantage.tools.panel.hide());
    await page.click('#tool-distance');
    const tt = await targets(3);
    for (const t of tt) await page.mouse.click(t.sx, t.sy);
    await page.waitForFunction(() => window.__vantage.tools.measures.get('distance').picker.vertices.length === 3);
    expect(await page.textContent('.vt-labels')).toMatch(/Length 3D: [\d,.]+ m/); // the length so far, at the last vertex
    await page.keyboard.press('Backspace');
    expect(await page.evaluate(() => window.__vantage.tools.measures.get('distance').picker.vertices.length)).toBe(2);
    await page.keyboard.press('Enter');
    await page.waitForFunction(() => window.__vantage.tools.panel.shown?.element.data.points.length === 2);
    await page.mouse.click(tt[0].sx, tt[0].sy); // the tool stays on for the next line
    await page.waitForFunction(() => window.__vantage.tools.measures.get('distance').picker.vertices.length === 1);
    await page.keyboard.press('Escape');
    expect(await page.evaluate(() => window.__vantage.tools.bar.active)).toBeNull();
    const after = (await apiAs('bob', 'GET', `/api/workspaces/${W}/elements?kind=measurement`)).body.elements;
    expect(after.length).toBe(before + 1);
    expect((await apiAs('bob', 'DELETE', `/api/workspaces/${W}/elements/${after[after.length - 1].id}?version=1`)).status).toBe(200);

    // Everyone in the workspace has them: the server stored five measurements.
    const list = await apiAs('bob', 'GET', `/api/workspaces/${W}/elements?kind=measurement`);
    expect(list.body.elements.map((e: El) => e.data.type).sort()).toEqual(['angle', 'area', 'distance', 'height', 'point']);
  }, 60_000);

  it('volume and profile: the server\'s values equal @vantage/measure on the store; the profile plots and exports', async () => {
    const meta = store.getDataset(DS)!;
    const vol = await measure('volume', 4, true);
    const direct = await volume(store, meta, vol.data.polygon, { type: 'lowest' });
    expect(vol.result.net).toBe(direct.net);
    expect(vol.result.points).toBe(direct.points);
    expect(vol.result.points).toBeGreaterThan(0);

    const pr = await measure('profile', 2, true);
    const pd = await profile(store, meta, pr.data.line, pr.data.width);
    expect(pr.result.points).toBe(pd.points);
    expect(pr.result.z).toEqual(pd.z);
    // A uPlot chart of distance × height, and the CSV of every point.
    expect(await page.locator('#profile-chart canvas').count()).toBeGreaterThan(0);
    const csv: string = await page.evaluate(() => window.__vantage.tools.panel.csvText());
    const rows = csv.trim().split('\r\n');
    expect(rows[0]).toBe('distance,offset,z');
    expect(rows).toHaveLength(pd.station.length + 1);
    expect(rows[1].split(',').map(Number)).toEqual([pd.station[0], pd.offset[0], pd.z[0]]);
    await page.screenshot({ path: path.join(SHOTS, 'tools-profile.png') });
  }, 60_000);
});

describe('annotations', () => {
  const titleOf = async (id: string) => (await apiAs('bob', 'GET', `/api/workspaces/${W}/elements/${id}`)).body;

  it('create on a point (text, not HTML, with the camera), edit, a conflict (keep mine, discard mine), an area, delete over a change, move, fly to', async () => {
    await page.evaluate(() => window.__vantage.tools.panel.hide());
    await page.click('#tool-annotate');
    const [t] = await targets(1);
    await page.mouse.click(t.sx, t.sy);
    await page.fill('#annotation-title', 'Crack <img src=x onerror=alert(1)>');
    await page.fill('#annotation-text', 'first look');
    await page.click('#annotation-save');
    await page.click('#tool-annotate');
    const el = await page.waitForFunction(() => window.__vantage.tools.elements.list('annotation')[0] ?? null).then((h) => h.jsonValue()) as El;
    expect(el.data.camera.position).toHaveLength(3);
    expectStored([el.data.target.position]);
    const pin = page.locator(`#annotations [data-id="${el.id}"] b`);
    expect(await pin.textContent()).toBe('Crack <img src=x onerror=alert(1)>');
    expect(await page.locator('#annotations img').count()).toBe(0);

    // Edit in the list.
    const row = page.locator(`#element-list li[data-id="${el.id}"]`);
    await row.locator('.vt-edit').click();
    await page.fill('#annotation-text', 'second look');
    await page.click('#annotation-save');
    await expect.poll(async () => (await titleOf(el.id)).version).toBe(2);

    // Bob edits while I have the dialog open: my save is stale.
    await row.locator('.vt-edit').click();
    await page.fill('#annotation-text', 'mine wins');
    const cur = await titleOf(el.id);
    expect((await apiAs('bob', 'PUT', `/api/workspaces/${W}/elements/${el.id}`, { version: cur.version, data: { ...cur.data, text: 'bob was here' } })).status).toBe(200);
    await page.click('#annotation-save');
    await page.waitForSelector('#conflict-dialog');
    expect(await page.textContent('#conflict-theirs')).toContain('bob was here');
    expect(await page.textContent('#conflict-mine')).toContain('mine wins');
    await page.click('#conflict-keep');
    await expect.poll(async () => (await titleOf(el.id)).data.text).toBe('mine wins');
    expect((await titleOf(el.id)).version).toBe(4);

    await row.locator('.vt-edit').click();
    await page.fill('#annotation-text', 'mine loses');
    const c2 = await titleOf(el.id);
    await apiAs('bob', 'PUT', `/api/workspaces/${W}/elements/${el.id}`, { version: c2.version, data: { ...c2.data, text: 'bob again' } });
    await page.click('#annotation-save');
    await page.waitForSelector('#conflict-dialog');
    await page.click('#conflict-discard');
    await page.waitForFunction((id) => window.__vantage.tools.elements.get(id)?.data.text === 'bob again', el.id);
    expect((await titleOf(el.id)).data.text).toBe('bob again');
    expect((await titleOf(el.id)).version).toBe(5);

    // Move: pick its place again.
    await row.locator('.vt-move').click();
    const [t2] = (await targets(2)).filter((x) => key(x.at) !== key(el.data.target.position));
    await page.mouse.click(t2.sx, t2.sy);
    await expect.poll(async () => (await titleOf(el.id)).version).toBe(6);
    const moved = await titleOf(el.id);
    expect(moved.data.target.position).not.toEqual(el.data.target.position);
    expectStored([moved.data.target.position]);

    // An area annotation: the polygon of picked points, drawn for everyone.
    await page.click('#tool-annotate-area');
    for (const t of await targets(3)) await page.mouse.click(t.sx, t.sy);
    await page.keyboard.press('Enter');
    await page.fill('#annotation-title', 'Pit');
    await page.click('#annotation-save');
    await page.click('#tool-annotate-area');
    const areaEl = await page.waitForFunction(() => window.__vantage.tools.elements.list('annotation').find((e: El) => e.data.title === 'Pit') ?? null).then((h) => h.jsonValue()) as El;
    expect(areaEl.data.target.type).toBe('area');
    expect(areaEl.data.target.polygon).toHaveLength(3);
    expectStored(areaEl.data.target.polygon);

    // Deleting what someone else changed meanwhile asks too: "Delete anyway" deletes their version.
    const stale = await page.evaluate((id) => window.__vantage.tools.elements.get(id), areaEl.id) as El;
    expect((await apiAs('bob', 'PUT', `/api/workspaces/${W}/elements/${areaEl.id}`, { version: stale.version, data: { ...stale.data, text: 'bob keeps this' } })).status).toBe(200);
    const removing = page.evaluate((e) => window.__vantage.tools.elements.remove(e), stale);
    await page.waitForSelector('#conflict-dialog');
    expect(await page.textContent('#conflict-theirs')).toContain('bob keeps this');
    await page.click('#conflict-keep');
    expect(await removing).toBe(true);
    expect((await apiAs('bob', 'GET', `/api/workspaces/${W}/elements/${areaEl.id}`)).status).toBe(404);

    // Fly to: the camera the annotation keeps.
    await page.evaluate(() => window.__vantage.camera.set([0, 0, 5000], [1, 1, 0]));
    await row.locator('.vt-go').click();
    await expect.poll(async () => {
      const c = await page.evaluate(() => window.__vantage.camera.get());
      return Math.hypot(...c.position.map((v: number, i: number) => v - moved.data.camera.position[i]));
    }, { timeout: 5000 }).toBeLessThan(0.01);
  }, 60_000);
});

describe('presence and live edits', () => {
  it('a second user\'s chip and frustum appear with their heartbeat and go when they leave; their edits show live', async () => {
    // My heartbeats reach the server: at most one a second while the camera moves, one per 5 s while it rests.
    await expect.poll(async () => (await apiAs('bob', 'GET', `/api/workspaces/${W}/presence`)).body.users.map((u: { user: string }) => u.user)).toContain(users.ann.id);
    const sent0 = await page.evaluate(() => window.__vantage.tools.presence.sent);
    await page.waitForTimeout(2500);
    const sent1 = await page.evaluate(() => window.__vantage.tools.presence.sent);
    expect(sent1 - sent0).toBeLessThanOrEqual(1);
    const c0 = await page.evaluate(() => window.__vantage.camera.get());
    for (let i = 1; i <= 10; i++) {
      await page.evaluate(([p, t]) => window.__vantage.camera.set(p, t), [[c0.position[0] + i, c0.position[1], c0.position[2]], c0.target]);
      await page.waitForTimeout(100);
    }
    await expect.poll(async () => (await apiAs('bob', 'GET', `/api/workspaces/${W}/presence`)).body.users.find((u: { user: string }) => u.user === users.ann.id)?.camera.position[0], { timeout: 5000 }).toBeCloseTo(c0.position[0] + 10, 3);
    expect(await page.evaluate(() => window.__vantage.tools.presence.sent) - sent1).toBeLessThanOrEqual(3);
    await page.evaluate(([p, t]) => window.__vantage.camera.set(p, t), [c0.position, c0.target]);
    const cam = await page.evaluate(() => window.__vantage.camera.get());
    const eye: V3 = [cam.target[0] + 20, cam.target[1] - 20, cam.target[2] + 30];
    expect((await apiAs('bob', 'PUT', `/api/workspaces/${W}/presence`, { camera: { position: eye, target: cam.target, fov: 50 } })).status).toBe(200);
    const chip = page.locator(`#presence-${users.bob.id}`);
    await chip.waitFor();
    expect(await chip.textContent()).toBe('Bob Builder');
    const f = await page.evaluate(() => window.__vantage.tools.presence.drawn());
    expect(f).toHaveLength(1);
    expect(f[0].user).toBe(users.bob.id);
    f[0].apex.forEach((v: number, i: number) => expect(v).toBeCloseTo(eye[i], 2));

    // Bob measures: it appears here without a reload, and goes when he deletes it.
    const [a, b] = rootPts;
    const m = await apiAs('bob', 'POST', `/api/workspaces/${W}/elements`, { kind: 'measurement', data: { type: 'distance', name: 'Bob line', points: [a, b] } });
    expect(m.status).toBe(201);
    await page.locator(`#element-list li[data-id="${m.body.id}"]`).waitFor();
    await page.screenshot({ path: path.join(SHOTS, 'tools-presence.png') });
    expect((await apiAs('bob', 'DELETE', `/api/workspaces/${W}/elements/${m.body.id}?version=1`)).status).toBe(200);
    await page.locator(`#element-list li[data-id="${m.body.id}"]`).waitFor({ state: 'detached' });

    expect((await apiAs('bob', 'DELETE', `/api/workspaces/${W}/presence`)).status).toBe(200);
    await chip.waitFor({ state: 'detached' });
    expect(await page.evaluate(() => window.__vantage.tools.presence.drawn())).toEqual([]);

    // The workspace's annotations and measurements as a GeoJSON file, in the dataset's frame.
    const [dl] = await Promise.all([page.waitForEvent('download'), page.click('#export-geojson')]);
    const fc = JSON.parse(fs.readFileSync((await dl.path())!, 'utf8'));
    expect(fc.type).toBe('FeatureCollection');
    const kinds = fc.features.map((x: { properties: { kind: string; type: string } }) => `${x.properties.kind}:${x.properties.type}`);
    expect(kinds).toEqual(expect.arrayContaining(['measurement:point', 'measurement:distance', 'measurement:area', 'measurement:height', 'measurement:angle', 'measurement:volume', 'measurement:profile', 'annotation:point']));
  }, 30_000);
});

/** Fetch an export link in the page (its session cookie), read the LAS back with @vantage/las: point keys. */
async function exported(href: string, name: string): Promise<string[]> {
  const b64: string = await page.evaluate(async (u) => {
    const r = await fetch(u);
    if (!r.ok) throw new Error(`export: HTTP ${r.status} ${await r.text()}`);
    const buf = new Uint8Array(await r.arrayBuffer());
    let s = '';
    for (let i = 0; i < buf.length; i += 0x8000) s += String.fromCharCode(...buf.subarray(i, i + 0x8000));
    return btoa(s);
  }, href);
  const file = path.join(tmp, name);
  fs.writeFileSync(file, Buffer.from(b64, 'base64'));
  const rd = await openPointFile(file);
  const got: string[] = [];
  const [sx, sy, sz] = rd.header.scale, [ox, oy, oz] = rd.header.offset;
  for await (const c of rd.chunks()) for (let i = 0; i < c.count; i++) got.push(key([c.X[i] * sx + ox, c.Y[i] * sy + oy, c.Z[i] * sz + oz]));
  await rd.close();
  return got.sort();
}

describe('selection export', () => {
  it('a box selection exported as LAS holds exactly the stored points in the box', async () => {
    await page.click('#tool-select');
    const sel = await page.evaluate(() => window.__vantage.tools.select.box(420, 260, 600, 420));
    expect(sel.box).toBeTruthy();
    const href = await page.getAttribute('#export-las', 'href');
    expect(href).toContain(`/api/datasets/${DS}/export?format=las&bbox=`);
    const got = await exported(href!, 'box.las');
    const { min, max } = sel.box as { min: V3; max: V3 };
    const want: string[] = [];
    for (let i = 0; i < points.n; i++) {
      const x = points.x[i], y = points.y[i], z = points.z[i];
      if (x >= min[0] && x <= max[0] && y >= min[1] && y <= max[1] && z >= min[2] && z <= max[2]) want.push(key([x, y, z]));
    }
    expect(want.length).toBeGreaterThan(100);
    expect(got).toEqual(want.sort());
    // Saved as a selection element of the workspace.
    await page.fill('#selection-name', 'Yard');
    await page.click('#selection-save');
    await expect.poll(async () => (await apiAs('bob', 'GET', `/api/workspaces/${W}/elements?kind=selection`)).body.elements.map((e: El) => e.data.name)).toEqual(['Yard']);
    const saved = (await apiAs('bob', 'GET', `/api/workspaces/${W}/elements?kind=selection`)).body.elements[0];
    expect(saved.data).toEqual({ name: 'Yard', dataset: DS, box: sel.box });
  }, 30_000);

  it('a lasso (picked outline, extruded over the data\'s heights) exported as LAS holds exactly the stored points inside', async () => {
    await page.selectOption('#select-mode', 'lasso');
    for (const t of await targets(4)) await page.mouse.click(t.sx, t.sy);
    await page.keyboard.press('Enter');
    await page.waitForFunction(() => window.__vantage.tools.select.current?.polygon);
    const sel = await page.evaluate(() => window.__vantage.tools.select.current);
    const poly: V3[] = sel.polygon;
    expect(poly).toHaveLength(4);
    const href = await page.getAttribute('#export-las', 'href');
    expect(href).toContain('&polygon=');
    const [x0, y0] = poly[0];
    const rel = poly.map((p) => [p[0] - x0, p[1] - y0]);
    const inside = (x: number, y: number) => {
      let c = false;
      for (let i = 0, j = rel.length - 1; i < rel.length; j = i++) {
        const [xi, yi] = rel[i], [xj, yj] = rel[j];
        if ((yi > y) !== (yj > y) && x < ((xj - xi) * (y - yi)) / (yj - yi) + xi) c = !c;
      }
      return c;
    };
    const want: string[] = [];
    for (let i = 0; i < points.n; i++) {
      if (points.z[i] < sel.box.min[2] || points.z[i] > sel.box.max[2]) continue;
      if (inside(points.x[i] - x0, points.y[i] - y0)) want.push(key([points.x[i], points.y[i], points.z[i]]));
    }
    expect(want.length).toBeGreaterThan(100);
    expect(await exported(href!, 'lasso.las')).toEqual(want.sort());
    await page.selectOption('#select-mode', 'box');
  }, 30_000);

  it('a class selection (buildings) exported as LAS holds exactly the stored points of that class', async () => {
    await page.fill('#select-classes', '6');
    await page.click('#select-by-classes');
    const href = await page.getAttribute('#export-las', 'href');
    expect(href).toBe(`/api/datasets/${DS}/export?format=las&classes=6`);
    // The highlight: every other class hidden in the view.
    expect((await page.evaluate(() => window.__vantage.view().hidden)).length).toBe(255);
    const want: string[] = [];
    for (let i = 0; i < points.n; i++) if (points.cls[i] === 6) want.push(key([points.x[i], points.y[i], points.z[i]]));
    expect(want.length).toBeGreaterThan(100);
    expect(await exported(href!, 'classes.las')).toEqual(want.sort());
    await page.click('#selection-clear');
    expect(await page.evaluate(() => window.__vantage.view().hidden)).toEqual([]);
    await page.click('#tool-select');
  }, 30_000);

  it('an attribute range (intensity) exported as LAS holds exactly the stored points in that range', async () => {
    await page.click('#tool-select');
    // The middle third of the stored intensities: neither none nor all.
    const sorted = Float64Array.from(points.intensity).sort();
    const lo = sorted[Math.floor(points.n / 3)], hi = sorted[Math.floor((2 * points.n) / 3)];
    await page.fill('#select-attr', 'intensity');
    await page.fill('#select-min', String(lo));
    await page.fill('#select-max', String(hi));
    await page.click('#select-by-range');
    const href = await page.getAttribute('#export-las', 'href');
    expect(href).toBe(`/api/datasets/${DS}/export?format=las&range=intensity:${lo}:${hi}`);
    // The highlight: the view clips to the range.
    expect(await page.evaluate(() => { const v = window.__vantage.view(); return [v.style, v.attribute, v.clip]; })).toEqual(['attribute', 'intensity', true]);
    const want: string[] = [];
    for (let i = 0; i < points.n; i++) if (points.intensity[i] >= lo && points.intensity[i] <= hi) want.push(key([points.x[i], points.y[i], points.z[i]]));
    expect(want.length).toBeGreaterThan(100);
    expect(want.length).toBeLessThan(points.n);
    expect(await exported(href!, 'range.las')).toEqual(want.sort());
    await page.click('#selection-clear');
    await page.click('#tool-select');
  }, 30_000);
});

describe('the list panel', () => {
  it('starts folded in a viewer without a workspace while empty (List opens it), open in a workspace', async () => {
    // The workspace page: who is here and its elements are listed from the start.
    expect(await page.isVisible('#tools-side')).toBe(true);
    const p = await ctx.newPage();
    try {
      await p.goto(`${server.url}/#ds=${DS}`);
      await p.waitForFunction(() => window.__vantage?.tools || window.__vantage?.error, null, { timeout: 60_000 });
      expect(await p.evaluate(() => window.__vantage.error)).toBeNull();
      // Nothing to list: no "None yet." panel over the left of the view.
      expect(await p.isHidden('#tools-side')).toBe(true);
      await p.click('#tool-list');
      expect(await p.isVisible('#tools-side')).toBe(true);
      expect(await p.textContent('#element-list')).toContain('None yet.');
      await p.click('#tool-list');
      expect(await p.isHidden('#tools-side')).toBe(true);
    } finally { await p.close(); }
  }, 60_000);
});
