/**
 * Cluster mode end to end, every part a real process started by the test (packages/cluster/src/local.ts) in a
 * fresh temp folder on free loopback ports: SeaweedFS (S3), PostgreSQL, Redis, two `vantage serve` replicas
 * behind nginx and two `vantage worker` processes. `vantage ingest --storage --db --redis` (the coordinator) sends
 * its tasks through the queue to the workers and publishes into S3 + PostgreSQL; the nodes must be the same, byte
 * for byte, as a single-host ingest of the same file into a plain store folder, also when a worker is SIGKILLed in
 * the middle of the job. A pipeline run (`vantage run --redis --storage`) across the workers writes the same file as
 * a single-host run. A session made through one replica works through the other, and a change stream on one gets
 * the other's changes. A replica SIGKILLed in the middle of a burst of reads and writes through nginx costs the
 * clients nothing: every read succeeds (nginx passes it on), and every write the API acknowledged is there after.
 */
import { spawn, spawnSync } from 'node:child_process';
import fs from 'node:fs';
import net from 'node:net';
import os from 'node:os';
import path from 'node:path';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { AccessControl } from '@vantage/access';
import { freePort, startLocalCluster, type LocalCluster } from '@vantage/cluster';
import { Store } from '@vantage/store';
import { REPO_ROOT, sharedData } from './data.ts';

const CLI = path.join(REPO_ROOT, 'apps/cli/bin/vantage.js');
const REAL = sharedData('pdal/autzen_trim.laz');
/** The ingest settings of both sides (they plan the chunks: the same settings, the same nodes). */
const PLAN = ['--workers', '2', '--memory', '256M'];
const PASSWORD = 'ann cluster password 42';

/** One Redis command over a raw socket (RESP), for the queue's state: the test's own probe, not a client library. */
function redisCommand(port: number, ...args: string[]): Promise<string> {
  return new Promise((resolve, reject) => {
    const c = net.connect({ port, host: '127.0.0.1' });
    let got = '';
    c.setTimeout(2000, () => { c.destroy(); reject(new Error('redis: no answer')); });
    c.once('connect', () => c.write(`*${args.length}\r\n${args.map((a) => `$${Buffer.byteLength(a)}\r\n${a}\r\n`).join('')}`));
    c.on('data', (d) => {
      got += d.toString('latin1');
      if (got.endsWith('\r\n')) { c.destroy(); resolve(got.trim()); }
    });
    c.once('error', reject);
  });
}

/** The environment of a single-host command: none of the cluster settings, whatever the caller's. */
const SINGLE = Object.fromEntries(Object.entries(process.env).filter(([k]) => !/^VANTAGE_(STORAGE|DB|REDIS)$/.test(k))) as Record<string, string>;

/** `vantage ingest` of one file into the cluster (this process is the coordinator's host); resolves with its JSON. */
function clusterIngest(env: Record<string, string>, file: string, id: string, into: string): { child: ReturnType<typeof spawn>; done: Promise<any> } {
  const child = spawn(process.execPath, [CLI, 'ingest', file, '--into', into, '--dataset', id, ...PLAN, '--json'], { cwd: REPO_ROOT, env: { ...SINGLE, ...env }, stdio: ['ignore', 'pipe', 'pipe'] });
  let out = '';
  let err = '';
  child.stdout!.on('data', (d) => (out += d));
  child.stderr!.on('data', (d) => (err += d));
  const done = new Promise<any>((resolve, reject) => child.once('exit', (code) => (code === 0 ? resolve(JSON.parse(out)) : reject(new Error(`vantage ingest ${id} exited with ${code}: ${err.trim().split('\n').slice(-5).join(' | ')}`)))));
  return { child, done };
}

describe('cluster mode: S3 + PostgreSQL + Redis, 2 replicas behind nginx', () => {
  let tmp: string;
  let c: LocalCluster | null = null;
  let scene: string;
  let token = '';
  let workspace = '';

  beforeAll(async () => {
    tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-cluster-'));
    scene = path.join(tmp, 'scene.laz');
    const g = spawnSync(process.execPath, [CLI, 'generate', '--points', '1M', '--seed', '7', '--out', scene, '--json'], { encoding: 'utf8', cwd: REPO_ROOT, env: SINGLE, timeout: 60_000 });
    expect(g.status, g.stderr).toBe(0);
    c = await startLocalCluster({ dir: path.join(tmp, 'cluster'), port: await freePort(), servers: 2, workers: 2 });
    // This process reads the cluster's objects as any host does: with the S3 credentials in its environment. The
    // cluster's VANTAGE_* settings go only to the commands meant to run in the cluster (cluster()).
    for (const [k, v] of Object.entries(c.env)) if (k.startsWith('AWS_')) process.env[k] = v;
    // A user, in the shared access database (every replica's).
    const access = await AccessControl.open({ db: c.db, datasetExists: () => true });
    try {
      const ann = await access.users.create({ username: 'ann', password: PASSWORD, role: 'admin' });
      token = (await access.users.createToken(ann.id, 'cluster test')).token;
    } finally {
      await access.close();
    }
  }, 150_000);

  afterAll(async () => {
    await c?.stop();
    if (tmp) fs.rmSync(tmp, { recursive: true, force: true });
  }, 60_000);

  it('every part answers and the replicas are behind nginx', async () => {
    expect(c!.servers).toHaveLength(2);
    expect(c!.storage).toMatch(/^s3:\/\/vantage\?endpoint=http:\/\/127\.0\.0\.1:\d+$/);
    expect(c!.db).toMatch(/^postgres:\/\//);
    expect(c!.redis).toMatch(/^redis:\/\/127\.0\.0\.1:\d+$/);
    expect(c!.nginx.upstreams).toEqual(c!.servers.map((s) => new URL(s.url).host));
    const r = await fetch(`${c!.url}/api/datasets`);
    expect(r.status).toBe(200);
  });

  it('ingests through the queue on 2 workers (one SIGKILLed mid-job) into S3 + PostgreSQL: the nodes of a single-host ingest, byte for byte', async () => {
    // The reference: the same files and settings into a plain store folder, in this one process.
    for (const [id, file] of [['autzen', REAL], ['scene', scene]] as const) {
      const r = spawnSync(process.execPath, [CLI, 'ingest', file, '--into', path.join(tmp, 'single'), '--dataset', id, ...PLAN, '--json'], { encoding: 'utf8', cwd: REPO_ROOT, env: SINGLE, timeout: 120_000 });
      expect(r.status, r.stderr).toBe(0);
    }
    const autzen = clusterIngest(c!.env, REAL, 'autzen', path.join(tmp, 'coordinator'));
    await autzen.done;
    // The scene's job: once both workers hold a task, one of them is SIGKILLed; its task is taken over once its
    // lock expires, and the job completes with the same nodes.
    const scenes = clusterIngest(c!.env, scene, 'scene', path.join(tmp, 'coordinator'));
    const redisPort = Number(new URL(c!.redis).port);
    const victim = c!.workers[0];
    let killed = false;
    const until = Date.now() + 60_000;
    while (!killed && Date.now() < until && scenes.child.exitCode === null) {
      if (Number((await redisCommand(redisPort, 'LLEN', 'bull:vantage:active')).replace(/^:/, '')) >= 2) {
        process.kill(victim.pid, 'SIGKILL');
        killed = true;
      } else await new Promise((r) => setTimeout(r, 50));
    }
    expect(killed, 'both workers never held a task at once').toBe(true);
    const result = await scenes.done;
    expect(result.datasets[0].id).toBe('scene');
    // A worker in the dead one's place (the later checks want two).
    await c!.addWorker();

    // A reader of its own (another host's view): catalog from PostgreSQL, payloads from S3.
    const single = Store.open(path.join(tmp, 'single'), { create: false });
    const reader = await Store.connect(path.join(tmp, 'reader'), { create: true, storage: c!.storage, db: c!.db });
    try {
      expect(reader.storage).not.toBeNull();
      expect(reader.listDatasets().map((d) => d.id).sort()).toEqual(['autzen', 'scene']);
      for (const id of ['autzen', 'scene']) {
        const want = single.nodes(id);
        const have = reader.nodes(id);
        expect(have.length).toBeGreaterThan(id === 'scene' ? 20 : 1);
        expect(have.map((n) => [n.key, n.numPoints, n.byteSize])).toEqual(want.map((n) => [n.key, n.numPoints, n.byteSize]));
        for (let i = 0; i < want.length; i++) {
          const a = single.readNodePayload(id, want[i]);
          const b = await reader.readNodePayloadAsync(id, have[i]);
          if (!a.equals(b)) throw new Error(`${id} node ${want[i].key}: the cluster's payload differs from the single-host one`);
        }
      }
      // The reader's folder holds no payload files: they came from object storage.
      const local = fs.readdirSync(path.join(tmp, 'reader', 'datasets'));
      expect(local.filter((d) => fs.existsSync(path.join(tmp, 'reader', 'datasets', d, 'nodes.bin')))).toEqual([]);
    } finally {
      single.close();
      await reader.close();
    }
  }, 200_000);

  it('a pipeline job across the workers writes the same file as a single-host run', async () => {
    const run = (out: string, env: Record<string, string>) => spawnSync(process.execPath,
      [CLI, 'run', 'pipelines/classify.json', '--set', `read.path=${REAL}`, '--set', `write.path=${out}`, '--no-progress', '--json'],
      { encoding: 'utf8', cwd: REPO_ROOT, env, timeout: 150_000 });
    const single = run(path.join(tmp, 'classified-single.laz'), SINGLE);
    expect(single.status, single.stderr).toBe(0);
    const clustered = run(path.join(tmp, 'classified-cluster.laz'), { ...SINGLE, ...c!.env });
    expect(clustered.status, clustered.stderr).toBe(0);
    // Its kernel tasks did go to the workers (not this host's threads).
    expect(JSON.parse(clustered.stdout).results.cluster.kernelTasks).toBeGreaterThan(0);
    const a = fs.readFileSync(path.join(tmp, 'classified-single.laz'));
    const b = fs.readFileSync(path.join(tmp, 'classified-cluster.laz'));
    expect(b.length).toBe(a.length);
    expect(b.equals(a)).toBe(true);
  }, 200_000);

  it('a session made through one replica works through the other; its change stream gets the other replica\'s changes', async () => {
    const [a, b] = c!.servers;
    const login = await fetch(`${a.url}/api/auth/login`, { method: 'POST', headers: { 'content-type': 'application/json' }, body: JSON.stringify({ username: 'ann', password: PASSWORD }) });
    expect(login.status).toBe(200);
    const cookie = String(login.headers.get('set-cookie')).split(';')[0];
    const { csrfToken } = await login.json() as { csrfToken: string };
    const me = await (await fetch(`${b.url}/api/auth/me`, { headers: { cookie } })).json() as { user: { username: string } | null };
    expect(me.user?.username).toBe('ann');
    const ws = await fetch(`${b.url}/api/workspaces`, { method: 'POST', headers: { cookie, 'x-csrf-token': csrfToken, 'content-type': 'application/json' }, body: JSON.stringify({ name: 'Cluster', datasets: ['autzen'] }) });
    expect(ws.status).toBe(201);
    workspace = (await ws.json() as { id: string }).id;
    // The other replica sees it at once (the same database), and the dataset ingested elsewhere.
    expect((await fetch(`${a.url}/api/workspaces/${workspace}`, { headers: { cookie } })).status).toBe(200);
    expect((await fetch(`${a.url}/api/datasets/autzen`, { headers: { cookie } })).status).toBe(200);
    // A change stream on one replica gets the change made through the other.
    const ac = new AbortController();
    const stream = await fetch(`${a.url}/api/workspaces/${workspace}/events`, { headers: { cookie }, signal: ac.signal });
    expect(stream.status).toBe(200);
    const reader = stream.body!.getReader();
    let text = '';
    const created = (async () => {
      for (;;) {
        const { value, done } = await reader.read();
        if (done) return false;
        text += new TextDecoder().decode(value);
        if (/event: element\.created\ndata: .*"title":"from b"/.test(text)) return true;
      }
    })();
    const el = await fetch(`${b.url}/api/workspaces/${workspace}/elements`, {
      method: 'POST', headers: { cookie, 'x-csrf-token': csrfToken, 'content-type': 'application/json' },
      body: JSON.stringify({ kind: 'annotation', data: { title: 'from b', target: { type: 'point', position: [0, 0, 0] } } }),
    });
    expect(el.status).toBe(201);
    const seen = await Promise.race([created, new Promise<boolean>((r) => setTimeout(() => r(false), 5000))]);
    ac.abort();
    expect(seen, `the stream on ${a.name} got: ${text.slice(0, 400)}`).toBe(true);
  });

  it('a replica SIGKILLed in the middle of a request burst: every read succeeds through nginx, no acknowledged write is lost', async () => {
    const victim = c!.servers[1];
    const auth = { authorization: `Bearer ${token}` };
    const reader = await Store.connect(path.join(tmp, 'reader'), { create: true, storage: c!.storage, db: c!.db });
    const meta = reader.getDataset('scene')!;
    const urls = reader.nodes('scene').map((n) => `/api/datasets/scene/v/${meta.dir.split('@')[1]}/nodes/${n.key}`);
    await reader.close();
    const N = 400;
    let started = 0;
    let killed = false;
    const reads: number[] = [];
    const acknowledged: string[] = [];
    const writes: number[] = [];
    const one = async (i: number): Promise<void> => {
      if (i % 8 === 0) {
        // A write: an annotation. 201 is an acknowledgement; a 502 (the replica died with it) is not one.
        const r = await fetch(`${c!.url}/api/workspaces/${workspace}/elements`, {
          method: 'POST', headers: { ...auth, 'content-type': 'application/json' },
          body: JSON.stringify({ kind: 'annotation', data: { title: `burst ${i}`, target: { type: 'point', position: meta.min } } }),
        });
        writes.push(r.status);
        if (r.status === 201) acknowledged.push((await r.json() as { id: string }).id);
        else await r.arrayBuffer();
      } else {
        const r = await fetch(`${c!.url}${urls[i % urls.length]}`, { headers: { ...auth, 'accept-encoding': 'br' } });
        await r.arrayBuffer();
        reads.push(r.status);
      }
    };
    const lanes = Array.from({ length: 12 }, async () => {
      while (started < N) {
        const i = started++;
        if (i === Math.floor(N / 3) && !killed) {
          killed = true;
          process.kill(victim.pid, 'SIGKILL');
        }
        await one(i);
      }
    });
    await Promise.all(lanes);
    expect(killed).toBe(true);
    // nginx did meet the dead replica (refused or cut connections) and passed those requests on.
    const met = new RegExp(`(connect\\(\\) failed|upstream prematurely closed|recv\\(\\) failed).*upstream: "http://${new URL(victim.url).host.replace(/\./g, '\\.')}`);
    expect(fs.readFileSync(path.join(c!.nginx.dir, 'error.log'), 'utf8')).toMatch(met);
    expect(reads.filter((s) => s !== 200)).toEqual([]);
    expect(writes.filter((s) => s !== 201 && s !== 502)).toEqual([]);
    expect(acknowledged.length).toBeGreaterThan(N / 8 / 2);
    const listed = await (await fetch(`${c!.url}/api/workspaces/${workspace}/elements`, { headers: auth })).json() as { elements: { id: string }[] };
    const have = new Set(listed.elements.map((e) => e.id));
    expect(acknowledged.filter((id) => !have.has(id))).toEqual([]);
    // A replica in its place, and nginx pointed at the replicas that answer.
    const fresh = await c!.addServer();
    expect(c!.nginx.upstreams).toContain(new URL(fresh.url).host);
    expect(c!.nginx.upstreams).not.toContain(new URL(victim.url).host);
  }, 120_000);
});
