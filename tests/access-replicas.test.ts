/**
 * Two server processes' access services on one PostgreSQL and one Redis (cluster mode): nothing a request
 * needs is kept in one process. A session made through one replica is valid on the other, the login rate
 * limit counts the attempts of both, an element written through one reaches a change stream held by the
 * other at once (pub-sub) and after a reconnect (resume by seq from the `changes` table), and presence
 * heartbeats sent to one are seen on the other.
 */
import express from 'express';
import fs from 'node:fs';
import http from 'node:http';
import type { AddressInfo } from 'node:net';
import os from 'node:os';
import path from 'node:path';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { AccessControl } from '@vantage/access';
import { startPostgres, startRedis, type RunningPostgres, type RunningService } from '@vantage/cluster';
import { openPubSub } from '@vantage/queue';

const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-replicas-'));
let pg: RunningPostgres | undefined, redis: RunningService | undefined;
interface Replica { ac: AccessControl; server: http.Server; port: number }
const replicas: Replica[] = [];
let token = '';
let W = '';

async function replica(db: string, redisUrl: string): Promise<Replica> {
  // The hub's safety-net poll slowed to a minute: a change reaching the other replica's stream within the
  // test's 5 s went through pub-sub (a latency bound measured it before, and flaked under CI load).
  const ac = await AccessControl.open({ db, pubsub: openPubSub(redisUrl), datasetExists: () => false, changesPollMs: 60_000 });
  const app = express();
  app.use(ac.guard());
  app.use(ac.router());
  const server = http.createServer(app);
  await new Promise<void>((r) => server.listen(0, '127.0.0.1', r));
  return { ac, server, port: (server.address() as AddressInfo).port };
}

interface Answer { status: number; headers: http.IncomingHttpHeaders; body: any }
function call(r: Replica, method: string, p: string, o: { json?: unknown; headers?: Record<string, string> } = {}): Promise<Answer> {
  return new Promise((resolve, reject) => {
    const body = o.json === undefined ? undefined : Buffer.from(JSON.stringify(o.json));
    const req = http.request({ host: '127.0.0.1', port: r.port, path: p, method, agent: false,
      headers: { ...(body ? { 'content-type': 'application/json', 'content-length': String(body.length) } : {}), ...o.headers } }, (res) => {
      const chunks: Buffer[] = [];
      res.on('data', (c: Buffer) => chunks.push(c));
      res.on('end', () => {
        const text = Buffer.concat(chunks).toString('utf8');
        resolve({ status: res.statusCode!, headers: res.headers, body: text ? JSON.parse(text) : null });
      });
    });
    req.on('error', reject);
    req.end(body);
  });
}

/** An SSE client: the events as they come (name, id, data). */
function stream(r: Replica, p: string, headers: Record<string, string>) {
  const events: { event: string; id?: string; data: any }[] = [];
  let req!: http.ClientRequest;
  const ready = new Promise<void>((resolve, reject) => {
    req = http.get({ host: '127.0.0.1', port: r.port, path: p, headers, agent: false }, (res) => {
      if (res.statusCode !== 200) return reject(new Error(`stream: HTTP ${res.statusCode}`));
      let buf = '';
      res.setEncoding('utf8');
      res.on('data', (c: string) => {
        buf += c;
        let i: number;
        while ((i = buf.indexOf('\n\n')) >= 0) {
          const block = buf.slice(0, i);
          buf = buf.slice(i + 2);
          const f: Record<string, string> = {};
          for (const line of block.split('\n')) { const m = /^(event|id|data): (.*)$/.exec(line); if (m) f[m[1]] = m[2]; }
          if (f.event) events.push({ event: f.event, id: f.id, data: JSON.parse(f.data) });
        }
      });
      resolve();
    });
    req.on('error', reject);
  });
  const until = async (pred: (e: { event: string; data: any }) => boolean, ms: number) => {
    const end = Date.now() + ms;
    for (;;) {
      const hit = events.find(pred);
      if (hit) return hit;
      if (Date.now() > end) throw new Error(`no such event within ${ms} ms; got ${events.map((e) => e.event).join(', ')}`);
      await new Promise((res) => setTimeout(res, 10));
    }
  };
  return { events, ready, until, close: () => req.destroy() };
}

beforeAll(async () => {
  [pg, redis] = await Promise.all([startPostgres({ dir: path.join(tmp, 'pg') }), startRedis({ dir: path.join(tmp, 'redis') })]);
  const db = await pg.database('replicas');
  // Both open (and migrate) at once, as replicas starting together do.
  replicas.push(...await Promise.all([replica(db, redis.url), replica(db, redis.url)]));
  const [a] = replicas;
  const owner = await a.ac.users.create({ username: 'owner', password: 'owner password 42' });
  token = (await a.ac.users.createToken(owner.id, 'test')).token;
  W = (await call(a, 'POST', '/api/workspaces', { json: { name: 'shared' }, headers: { authorization: `Bearer ${token}` } })).body.id;
}, 120_000);

afterAll(async () => {
  for (const r of replicas) {
    r.server.closeAllConnections();
    await new Promise((res) => r.server.close(res));
    await r.ac.close();
  }
  await redis?.stop();
  await pg?.stop();
  fs.rmSync(tmp, { recursive: true, force: true });
});

describe('two replicas on one PostgreSQL and one Redis', () => {
  it('a session made on one is valid on the other, and its logout ends it on both', async () => {
    const [a, b] = replicas;
    const login = await call(a, 'POST', '/api/auth/login', { json: { username: 'owner', password: 'owner password 42' } });
    expect(login.status).toBe(200);
    const cookie = String(login.headers['set-cookie']).split(';')[0];
    const me = await call(b, 'GET', '/api/auth/me', { headers: { cookie } });
    expect(me.body.user.username).toBe('owner');
    expect(me.body.csrfToken).toBe(login.body.csrfToken);
    expect((await call(b, 'POST', '/api/auth/logout', { headers: { cookie, 'x-csrf-token': login.body.csrfToken } })).status).toBe(200);
    expect((await call(a, 'GET', '/api/auth/me', { headers: { cookie } })).body.user).toBeNull();
  });

  it('the login rate limit counts the attempts made on both', async () => {
    const [a, b] = replicas;
    await a.ac.users.create({ username: 'guessed', password: 'guessed password 1' });
    const wrong = (r: Replica) => call(r, 'POST', '/api/auth/login', { json: { username: 'guessed', password: 'not the password' } });
    const statuses: number[] = [];
    for (let i = 0; i < 6; i++) statuses.push((await wrong(i % 2 ? b : a)).status);
    // 5 failures per name in 15 minutes, whichever replica saw them; the 6th is refused without a check.
    expect(statuses).toEqual([401, 401, 401, 401, 401, 429]);
    const right = await call(b, 'POST', '/api/auth/login', { json: { username: 'guessed', password: 'guessed password 1' } });
    expect(right.status).toBe(429);
    expect(Number(right.headers['retry-after'])).toBeGreaterThan(0);
  });

  it('an element written through one reaches a change stream on the other at once, and after a reconnect', async () => {
    const [a, b] = replicas;
    const auth = { authorization: `Bearer ${token}` };
    const s = stream(b, `/api/workspaces/${W}/events`, auth);
    await s.ready;
    const el = (await call(a, 'POST', `/api/workspaces/${W}/elements`, { json: { kind: 'annotation', data: { title: 'from a', target: { type: 'point', position: [1, 2, 3] } } }, headers: auth })).body;
    // Through pub-sub: the safety poll runs once a minute here (measured here: a few ms).
    const got = await s.until((e) => e.event === 'element.created' && e.data.element.id === el.id, 5_000);
    const lastId = got.id!;
    s.close();
    // Disconnected: two more changes through A; the reconnect to B resumes after the last id it saw.
    const e2 = (await call(a, 'POST', `/api/workspaces/${W}/elements`, { json: { kind: 'annotation', data: { title: 'while away', target: { type: 'point', position: [0, 0, 0] } } }, headers: auth })).body;
    expect((await call(a, 'DELETE', `/api/workspaces/${W}/elements/${el.id}?version=1`, { headers: auth })).status).toBe(200);
    const again = stream(b, `/api/workspaces/${W}/events`, { ...auth, 'last-event-id': lastId });
    await again.ready;
    await again.until((e) => e.event === 'element.deleted', 5_000);
    expect(again.events.filter((e) => e.id).map((e) => [e.event, e.data.element.id])).toEqual([['element.created', e2.id], ['element.deleted', el.id]]);
    again.close();
  });

  it('presence sent to one replica is on the other: in its list and on its streams', async () => {
    const [a, b] = replicas;
    const auth = { authorization: `Bearer ${token}` };
    const s = stream(b, `/api/workspaces/${W}/events`, auth);
    await s.ready;
    const camera = { position: [1, 2, 3], target: [4, 5, 6], fov: 60 };
    expect((await call(a, 'PUT', `/api/workspaces/${W}/presence`, { json: { camera }, headers: auth })).status).toBe(200);
    const join = await s.until((e) => e.event === 'presence' && e.data.action === 'join', 2_000);
    expect(join.data.camera).toEqual(camera);
    expect((await call(b, 'GET', `/api/workspaces/${W}/presence`, { headers: auth })).body.users.map((u: { displayName: string }) => u.displayName)).toEqual(['owner']);
    expect((await call(b, 'DELETE', `/api/workspaces/${W}/presence`, { headers: auth })).status).toBe(200);
    await s.until((e) => e.event === 'presence' && e.data.action === 'leave', 2_000);
    const left = Date.now() + 2_000;
    while ((await call(a, 'GET', `/api/workspaces/${W}/presence`, { headers: auth })).body.users.length && Date.now() < left) await new Promise((r) => setTimeout(r, 20));
    expect((await call(a, 'GET', `/api/workspaces/${W}/presence`, { headers: auth })).body.users).toEqual([]);
    s.close();
  });
});
