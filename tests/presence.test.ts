/**
 * Presence (who is in a workspace, their cameras: heartbeats, expiry, `presence` events on the change stream)
 * and the workspace GeoJSON export (annotations and measurements as features, the CRS named), on the real
 * server over a real file.
 */
import fs from 'node:fs';
import http from 'node:http';
import os from 'node:os';
import path from 'node:path';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { ingest } from '@vantage/lod';
import { Presence, colorOf } from '@vantage/access';
import { polygonArea, polylineLength } from '@vantage/measure';
import { createServer, type RunningServer, type VantageServer } from '@vantage/server';
import { accessDbFor, closeDbFixture } from './db-fixture.ts';
import { sharedData } from './data.ts';

const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-presence-'));
const storeDir = path.join(tmp, 'store');
let vs: VantageServer, srv: RunningServer;
const DS = 'mvk';
let W = '';
const tok: Record<string, string> = {};
const ids: Record<string, string> = {};
let viewLink = '';

function request(method: string, p: string, who: string | null, json?: unknown, extra: Record<string, string> = {}): Promise<{ status: number; headers: http.IncomingHttpHeaders; body: any; text: string }> {
  const headers: Record<string, string> = { ...extra };
  if (who) headers.authorization = `Bearer ${tok[who]}`;
  const payload = json === undefined ? undefined : Buffer.from(JSON.stringify(json));
  if (payload) { headers['content-type'] = 'application/json'; headers['content-length'] = String(payload.length); }
  return new Promise((resolve, reject) => {
    const req = http.request({ host: '127.0.0.1', port: srv.port, path: p, method, headers, agent: false }, (res) => {
      const chunks: Buffer[] = [];
      res.on('data', (c: Buffer) => chunks.push(c));
      res.on('end', () => {
        const text = Buffer.concat(chunks).toString('utf8');
        let body: any = null;
        try { body = JSON.parse(text); } catch { /* not JSON */ }
        resolve({ status: res.statusCode!, headers: res.headers, body, text });
      });
    });
    req.on('error', reject);
    req.end(payload);
  });
}

/** A change stream being read: its events so far (id when it had one), and a way to wait for one. */
function openStream(who: string): Promise<{ events: { id?: string; event: string; data: any }[]; next(pred: (e: { event: string; data: any }) => boolean, ms?: number): Promise<{ id?: string; event: string; data: any }>; close(): void }> {
  return new Promise((resolve, reject) => {
    const events: { id?: string; event: string; data: any }[] = [];
    const waiters: { pred: (e: { event: string; data: any }) => boolean; done: (e: any) => void }[] = [];
    let buf = '';
    const req = http.request({ host: '127.0.0.1', port: srv.port, path: `/api/workspaces/${W}/events`, headers: { authorization: `Bearer ${tok[who]}` }, agent: false }, (res) => {
      expect(res.statusCode).toBe(200);
      res.on('data', (c: Buffer) => {
        buf += c.toString('utf8');
        let i: number;
        while ((i = buf.indexOf('\n\n')) >= 0) {
          const block = buf.slice(0, i); buf = buf.slice(i + 2);
          const e: { id?: string; event: string; data: any } = { event: '', data: null };
          for (const line of block.split('\n')) {
            if (line.startsWith('id: ')) e.id = line.slice(4);
            else if (line.startsWith('event: ')) e.event = line.slice(7);
            else if (line.startsWith('data: ')) e.data = JSON.parse(line.slice(6));
          }
          if (!e.event) continue;
          events.push(e);
          for (const w of [...waiters]) if (w.pred(e)) { waiters.splice(waiters.indexOf(w), 1); w.done(e); }
        }
      });
      resolve({
        events,
        next: (pred, ms = 3000) => new Promise((done, fail) => {
          const had = events.find(pred);
          if (had) return done(had);
          const t = setTimeout(() => fail(new Error(`no such event within ${ms} ms; got ${JSON.stringify(events.map((x) => [x.event, x.data?.action]))}`)), ms);
          waiters.push({ pred, done: (e) => { clearTimeout(t); done(e); } });
        }),
        close: () => req.destroy(),
      });
    });
    req.on('error', (e) => { if (!req.destroyed) reject(e); });
    req.end();
  });
}

const cam = (x: number) => ({ position: [x, 200_000, 900] as [number, number, number], target: [x + 10, 200_010, 300] as [number, number, number], fov: 60 });

beforeAll(async () => {
  await ingest(storeDir, [sharedData('pdal/mvk-thin.las')], { id: DS, workers: 1 });
  vs = createServer({ storeDir, webRoot: path.join(tmp, 'no-web'), accessDb: await accessDbFor('presence') });
  srv = await vs.listen(0, '127.0.0.1');
  for (const [name, display] of [['ann', 'Ann Surveyor'], ['bob', 'Bob'], ['eve', 'Eve']] as const) {
    const u = await vs.access.users.create({ username: name, password: `${name} password 42`, displayName: display });
    ids[name] = u.id;
    tok[name] = (await vs.access.users.createToken(u.id, 'test')).token;
  }
  await vs.access.datasets.set(DS, { owner: ids.ann, public: false });
  const r = await request('POST', '/api/workspaces', 'ann', { name: 'Quarry', datasets: [DS] });
  expect(r.status).toBe(201);
  W = r.body.id;
  expect((await request('PUT', `/api/workspaces/${W}/members/${ids.bob}`, 'ann', { level: 'view' })).status).toBe(200);
  viewLink = (await request('POST', `/api/workspaces/${W}/links`, 'ann', { scope: 'view' })).body.token;
}, 60_000);

afterAll(async () => {
  await srv?.close();
  await closeDbFixture();
  fs.rmSync(tmp, { recursive: true, force: true });
});

describe('presence', () => {
  it('a heartbeat joins, the next ones update, on the stream and in the list; a viewer may send one, a stranger may not', async () => {
    const s = await openStream('ann');
    try {
      const me = await request('PUT', `/api/workspaces/${W}/presence`, 'bob', { camera: cam(1) });
      expect(me.status).toBe(200);
      expect(me.body).toMatchObject({ user: ids.bob, displayName: 'Bob', color: colorOf(ids.bob), camera: cam(1) });
      const join = await s.next((e) => e.event === 'presence' && e.data.action === 'join' && e.data.user === ids.bob);
      // Not stored: no id, so a resume's position is not moved by presence.
      expect(join.id).toBeUndefined();
      expect(join.data.camera).toEqual(cam(1));
      await request('PUT', `/api/workspaces/${W}/presence`, 'bob', { camera: cam(2) });
      const upd = await s.next((e) => e.event === 'presence' && e.data.action === 'update' && e.data.camera.position[0] === 2);
      expect(upd.data.color).toBe(colorOf(ids.bob));
      const list = await request('GET', `/api/workspaces/${W}/presence`, 'ann');
      expect(list.body.users).toEqual([expect.objectContaining({ user: ids.bob, displayName: 'Bob', camera: cam(2) })]);
      expect(Date.parse(list.body.users[0].seenAt)).toBeGreaterThan(Date.now() - 5000);
      // Strangers do not see the workspace; bad cameras are named.
      expect((await request('PUT', `/api/workspaces/${W}/presence`, 'eve', { camera: cam(3) })).status).toBe(404);
      const bad = await request('PUT', `/api/workspaces/${W}/presence`, 'bob', { camera: { position: [1, 2], target: [1, 2, 3] } });
      expect(bad.status).toBe(400);
      expect(bad.body.error.message).toMatch(/body\.camera\.position/);
      // Leaving is at once.
      expect((await request('DELETE', `/api/workspaces/${W}/presence`, 'bob')).status).toBe(200);
      await s.next((e) => e.event === 'presence' && e.data.action === 'leave' && e.data.user === ids.bob);
      expect((await request('GET', `/api/workspaces/${W}/presence`, 'ann')).body.users).toEqual([]);
    } finally { s.close(); }
  });

  it('colours are per user, deterministic, and a chosen colour is kept', async () => {
    expect(colorOf(ids.ann)).toBe(colorOf(ids.ann));
    expect(colorOf(ids.ann)).toMatch(/^#[0-9a-f]{6}$/);
    const r = await request('PUT', `/api/workspaces/${W}/presence`, 'ann', { camera: cam(5), color: '#12AB34' });
    expect(r.body.color).toBe('#12ab34');
    expect((await request('PUT', `/api/workspaces/${W}/presence`, 'ann', { camera: cam(6) })).body.color).toBe('#12ab34');
    await request('DELETE', `/api/workspaces/${W}/presence`, 'ann');
    // A share-link guest has no user: the link is the entry.
    const g = await request('PUT', `/api/workspaces/${W}/presence`, null, { camera: cam(7) }, { 'x-vantage-share': viewLink });
    expect(g.status).toBe(200);
    expect(g.body.user).toMatch(/^link-/);
    expect(g.body.displayName).toBe('Guest (share link)');
    await request('DELETE', `/api/workspaces/${W}/presence`, null, undefined, { 'x-vantage-share': viewLink });
  });

  it('an entry without a heartbeat for 15 s leaves, with a leave event', async () => {
    let clock = Date.now();
    const real = vs.access.presence;
    // The same hub and routes, a clock the test moves.
    (vs.access as { presence: Presence }).presence = new Presence(vs.access.hub, 15_000, () => clock);
    const s = await openStream('ann');
    try {
      await request('PUT', `/api/workspaces/${W}/presence`, 'bob', { camera: cam(8) });
      await s.next((e) => e.event === 'presence' && e.data.action === 'join' && e.data.user === ids.bob);
      clock += 14_000;
      expect((await request('GET', `/api/workspaces/${W}/presence`, 'ann')).body.users.map((u: { user: string }) => u.user)).toEqual([ids.bob]);
      await request('PUT', `/api/workspaces/${W}/presence`, 'ann', { camera: cam(9) }); // ann arrives at t+14 s
      clock += 2_000; // bob's last beat is 16 s old, ann's 2 s
      expect((await request('GET', `/api/workspaces/${W}/presence`, 'ann')).body.users.map((u: { user: string }) => u.user)).toEqual([ids.ann]);
      const leave = await s.next((e) => e.event === 'presence' && e.data.action === 'leave' && e.data.user === ids.bob);
      expect(leave.data.displayName).toBe('Bob');
      clock += 20_000;
      vs.access.presence.sweep(); // the timer's work, without waiting for it
      await s.next((e) => e.event === 'presence' && e.data.action === 'leave' && e.data.user === ids.ann);
    } finally {
      s.close();
      vs.access.presence.close();
      (vs.access as { presence: Presence }).presence = real;
    }
  });
});

describe('workspace GeoJSON export', () => {
  it('annotations and measurements as features with their properties, in the dataset\'s CRS', async () => {
    const meta = vs.store.getDataset(DS)!;
    const [x0, y0] = meta.min, z0 = meta.min[2];
    const pt: [number, number, number] = [x0 + 10.25, y0 + 20.5, z0 + 1.125];
    const poly: [number, number, number][] = [[x0 + 5, y0 + 5, z0], [x0 + 45, y0 + 5, z0], [x0 + 45, y0 + 35, z0 + 2], [x0 + 5, y0 + 35, z0 + 1]];
    const line: [number, number, number][] = [[x0 + 1, y0 + 1, z0], [x0 + 31, y0 + 41, z0 + 3]];
    const post = (kind: string, data: unknown) => request('POST', `/api/workspaces/${W}/elements`, 'ann', { kind, data });
    const a = await post('annotation', { title: 'Crack <b>here</b>', text: 'look & see', target: { type: 'point', position: pt }, camera: cam(1) });
    const b = await post('annotation', { title: 'Pit', target: { type: 'area', polygon: poly } });
    const c = await post('measurement', { type: 'distance', name: 'Fence', points: line });
    const d = await post('measurement', { type: 'area', polygon: poly });
    // The profile crosses the whole dataset (a thin file: few points near a corner).
    const across: [number, number, number][] = [[meta.min[0], meta.min[1], z0], [meta.max[0], meta.max[1], z0]];
    const e = await post('measurement', { type: 'profile', dataset: DS, line: across, width: 20 });
    const f = await post('selection', { name: 'not exported', box: { min: poly[0], max: poly[2] } });
    for (const r of [a, b, c, d, e, f]) expect(r.status, r.text).toBe(201);

    const r = await request('GET', `/api/workspaces/${W}/elements.geojson`, 'bob');
    expect(r.status).toBe(200);
    expect(r.headers['content-type']).toMatch(/^application\/geo\+json/);
    const fc = r.body;
    expect(fc.type).toBe('FeatureCollection');
    expect(meta.crs.epsg).toBe(26995);
    expect(fc.crs).toEqual({ type: 'name', properties: { name: 'urn:ogc:def:crs:EPSG::26995' } });
    const byId = new Map(fc.features.map((x: { id: string }) => [x.id, x]));
    expect(fc.features).toHaveLength(5); // the selection is not a feature
    expect(byId.get(a.body.id)).toEqual(expect.objectContaining({
      type: 'Feature', geometry: { type: 'Point', coordinates: pt },
      properties: expect.objectContaining({ kind: 'annotation', type: 'point', title: 'Crack <b>here</b>', text: 'look & see', camera: cam(1), version: 1 }),
    }));
    expect((byId.get(b.body.id) as any).geometry).toEqual({ type: 'Polygon', coordinates: [[...poly, poly[0]]] });
    const dist = byId.get(c.body.id) as any;
    expect(dist.geometry).toEqual({ type: 'LineString', coordinates: line });
    expect(dist.properties).toMatchObject({ kind: 'measurement', type: 'distance', name: 'Fence' });
    expect(dist.properties.result.length3d).toBeCloseTo(polylineLength(line).length3d, 9);
    expect((byId.get(d.body.id) as any).properties.result.areaXY).toBeCloseTo(polygonArea(poly).areaXY, 9);
    const prof = byId.get(e.body.id) as any;
    expect(prof.properties).toMatchObject({ type: 'profile', dataset: DS, width: 20 });
    expect(prof.properties.result.points).toBe(e.body.result.points);
    expect(prof.properties.result.points).toBeGreaterThan(0);
    expect(prof.properties.result.station).toBeUndefined(); // per-point arrays stay in the API
    expect((await request('GET', `/api/workspaces/${W}/elements.geojson`, 'eve')).status).toBe(404);
    // A workspace frame named by the render configuration is the one named (the viewer places datasets in it).
    const rc = (await vs.access.db.get<{ render_config: string }>('SELECT render_config FROM workspaces WHERE id = ?', [W]))!.render_config;
    await vs.access.db.run('UPDATE workspaces SET render_config = ? WHERE id = ?', [JSON.stringify({ crs: 'EPSG:32632' }), W]);
    try {
      const named = (await request('GET', `/api/workspaces/${W}/elements.geojson`, 'bob')).body;
      expect(named.crs).toEqual({ type: 'name', properties: { name: 'urn:ogc:def:crs:EPSG::32632' } });
      expect(named.crsDataset).toBeNull();
    } finally {
      await vs.access.db.run('UPDATE workspaces SET render_config = ? WHERE id = ?', [rc, W]);
    }
    expect((await request('GET', `/api/workspaces/${W}/elements.geojson`, 'bob')).body.crsDataset).toBe(DS);
  });
});

describe('the measurement types of the web tools (point, height, angle)', () => {
  it('are stored with their result computed by the server', async () => {
    const post = (data: unknown) => request('POST', `/api/workspaces/${W}/elements`, 'ann', { kind: 'measurement', data });
    const a: [number, number, number] = [1000.5, 2000.25, 10], b: [number, number, number] = [1003.5, 2004.25, 10], c: [number, number, number] = [1003.5, 2004.25, 15];
    const p = await post({ type: 'point', position: a, dataset: DS, attributes: { intensity: 12, classification: 2, 'sor.outlier': 0 } });
    expect(p.status, p.text).toBe(201);
    expect(p.body.result).toEqual({ position: a });
    const h = await post({ type: 'height', points: [a, c] });
    expect(h.body.result).toEqual({ heightDifference: 5, lengthXY: 5, length3d: Math.hypot(5, 5), slopePercent: 100 });
    // a→b is horizontal (3, 4, 0), b→c vertical: a right angle at b.
    const g = await post({ type: 'angle', points: [a, b, c] });
    expect(g.body.result.angleDeg).toBeCloseTo(90, 12);
    const straight = await post({ type: 'angle', points: [a, b, [1006.5, 2008.25, 10]] });
    expect(straight.body.result.angleDeg).toBeCloseTo(180, 12);
    // They export as GeoJSON features too: a Point (with its attributes) and two LineStrings.
    const fc = (await request('GET', `/api/workspaces/${W}/elements.geojson`, 'ann')).body;
    const f = (id: string) => fc.features.find((x: { id: string }) => x.id === id);
    expect(f(p.body.id)).toMatchObject({ geometry: { type: 'Point', coordinates: a }, properties: { type: 'point', dataset: DS, attributes: { intensity: 12, classification: 2, 'sor.outlier': 0 } } });
    expect(f(h.body.id).geometry).toEqual({ type: 'LineString', coordinates: [a, c] });
    expect(f(g.body.id)).toMatchObject({ geometry: { type: 'LineString', coordinates: [a, b, c] }, properties: { type: 'angle', result: { angleDeg: g.body.result.angleDeg } } });
    const bad = await post({ type: 'angle', points: [a, b] });
    expect(bad.status).toBe(400);
    expect(bad.body.error.message).toMatch(/body\.data\.points/);
  });
});
