/**
 * The server in cluster mode does what the embedded server does, on any replica: a dataset ingested into a local
 * cluster (packages/cluster/src/local.ts: SeaweedFS, PostgreSQL, Redis, two `vantage serve` replicas behind nginx,
 * two `vantage worker` processes) and the same file ingested into a plain store folder served by the embedded
 * server. Through nginx, the routes that read a version's files synchronously (LAS/LAZ exports, 3D Tiles,
 * panoramas: the replica downloads the version first, `store.materialize`) answer what the embedded server answers,
 * byte for byte. An OGC job that writes a layer, submitted through one replica, sends its kernel tasks to the
 * workers, and its layer is visible through the other replica.
 */
import { spawnSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { AccessControl } from '@vantage/access';
import { freePort, startLocalCluster, type LocalCluster } from '@vantage/cluster';
import { createServer, type RunningServer, type VantageServer } from '@vantage/server';
import { REPO_ROOT } from './data.ts';

const CLI = path.join(REPO_ROOT, 'apps/cli/bin/vantage.js');
/** The ingest settings of both sides (the same settings, the same nodes). */
const PLAN = ['--workers', '2', '--memory', '256M'];
/** The environment of a single-host command: none of the cluster settings, whatever the caller's. */
const SINGLE = Object.fromEntries(Object.entries(process.env).filter(([k]) => !/^VANTAGE_(STORAGE|DB|REDIS)$/.test(k))) as Record<string, string>;

/** A process that flags statistical outliers of a stored dataset as a layer (its kNN tiles go to the workers). */
const SOR_LAYER = {
  name: 'SOR layer', description: 'flags statistical outliers of a stored dataset as a layer',
  nodes: [
    { id: 'read', type: 'readers.dataset', options: { store: '/nowhere', dataset: 'scene' } },
    { id: 'sor', type: 'filters.outliers', options: { action: 'flag' } },
    { id: 'write', type: 'writers.attributes', options: { store: '/nowhere', layer: 'sor' } },
  ],
  connections: [{ from: 'read', to: 'sor' }, { from: 'sor', to: 'write' }],
};

describe('cluster mode: the routes that read dataset files and OGC jobs, on any replica', () => {
  let tmp: string;
  let c: LocalCluster | null = null;
  let vs: VantageServer | null = null;
  let embedded: RunningServer | null = null;
  let clusterAuth: Record<string, string> = {};
  let embeddedAuth: Record<string, string> = {};

  beforeAll(async () => {
    tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-cluster-server-'));
    const scene = path.join(tmp, 'scene.laz');
    const g = spawnSync(process.execPath, [CLI, 'generate', '--points', '200k', '--seed', '11', '--out', scene, '--json'], { encoding: 'utf8', cwd: REPO_ROOT, env: SINGLE, timeout: 60_000 });
    expect(g.status, g.stderr).toBe(0);
    const single = spawnSync(process.execPath, [CLI, 'ingest', scene, '--into', path.join(tmp, 'single'), '--dataset', 'scene', ...PLAN, '--json'], { encoding: 'utf8', cwd: REPO_ROOT, env: SINGLE, timeout: 120_000 });
    expect(single.status, single.stderr).toBe(0);
    c = await startLocalCluster({ dir: path.join(tmp, 'cluster'), port: await freePort(), servers: 2, workers: 2 });
    const clustered = spawnSync(process.execPath, [CLI, 'ingest', scene, '--into', path.join(tmp, 'coordinator'), '--dataset', 'scene', ...PLAN, '--json'], { encoding: 'utf8', cwd: REPO_ROOT, env: { ...SINGLE, ...c.env }, timeout: 120_000 });
    expect(clustered.status, clustered.stderr).toBe(0);
    // The process every replica offers (plans are read from <store>/pipelines at each request).
    for (const s of c.servers) {
      fs.mkdirSync(path.join(s.dir, 'store', 'pipelines'), { recursive: true });
      fs.writeFileSync(path.join(s.dir, 'store', 'pipelines', 'sor-layer.json'), JSON.stringify(SOR_LAYER));
    }
    // An administrator on each side (the cluster's in the shared access database).
    const access = await AccessControl.open({ db: c.db, datasetExists: () => true });
    try {
      const ann = await access.users.create({ username: 'ann', password: 'ann cluster password 42', role: 'admin' });
      clusterAuth = { authorization: `Bearer ${(await access.users.createToken(ann.id, 'cluster server test')).token}` };
    } finally {
      await access.close();
    }
    vs = createServer({ storeDir: path.join(tmp, 'single'), webRoot: path.join(tmp, 'no-web'), pipelineThreads: 1 });
    await vs.access.ready;
    const bob = await vs.access.users.create({ username: 'bob', password: 'bob embedded password 42', role: 'admin' });
    embeddedAuth = { authorization: `Bearer ${(await vs.access.users.createToken(bob.id, 'embedded')).token}` };
    embedded = await vs.listen(0, '127.0.0.1');
    // Both replicas list the dataset ingested elsewhere (their catalog copies catch up within a second).
    for (const s of c.servers) {
      const until = Date.now() + 10_000;
      while ((await fetch(`${s.url}/api/datasets/scene`, { headers: clusterAuth })).status !== 200 && Date.now() < until) await new Promise((r) => setTimeout(r, 200));
    }
  }, 240_000);

  afterAll(async () => {
    await embedded?.close({ graceMs: 100 });
    if (!embedded) await vs?.close();
    await c?.stop();
    if (tmp) fs.rmSync(tmp, { recursive: true, force: true });
  }, 60_000);

  const both = async (p: string, init: RequestInit = {}): Promise<[Response, Response]> => [
    await fetch(`${c!.url}${p}`, { ...init, headers: { ...clusterAuth, ...(init.headers as Record<string, string>) } }),
    await fetch(`${embedded!.url}${p}`, { ...init, headers: { ...embeddedAuth, ...(init.headers as Record<string, string>) } }),
  ];
  const bytes = async (r: Response): Promise<Buffer> => Buffer.from(await r.arrayBuffer());

  it('a LAS and a LAZ export through nginx are the embedded server\'s bytes', async () => {
    for (const format of ['las', 'laz']) {
      const [a, b] = await both(`/api/datasets/scene/export?format=${format}`);
      expect(a.status, await a.clone().text().then((t) => t.slice(0, 300))).toBe(200);
      expect(b.status).toBe(200);
      expect(a.headers.get('x-vantage-points')).toBe(b.headers.get('x-vantage-points'));
      const [x, y] = [await bytes(a), await bytes(b)];
      expect(x.length).toBeGreaterThan(200_000 * (format === 'las' ? 20 : 2));
      expect(x.length).toBe(y.length);
      expect(x.equals(y), `${format} export differs`).toBe(true);
    }
  }, 60_000);

  it('a 3D Tiles tileset and a tile through nginx are the embedded server\'s', async () => {
    const [a, b] = await both('/api/datasets/scene/3dtiles/tileset.json');
    expect(a.status).toBe(200);
    expect(b.status).toBe(200);
    // The URLs carry each side's version token (the build ids differ); everything else is the same.
    const ta = await a.text(), tb = await b.text();
    const token = (t: string) => /\.\.\/v\/([^/]+)\/3dtiles\/tiles\//.exec(t)![1];
    expect(ta.split(token(ta)).join('V')).toBe(tb.split(token(tb)).join('V'));
    const uri = /"uri":"(\.\.\/v\/[^"]+\.glb)"/.exec(ta)![1];
    const key = uri.slice(uri.lastIndexOf('/') + 1);
    const ga = await fetch(`${c!.url}/api/datasets/scene/v/${token(ta)}/3dtiles/tiles/${key}`, { headers: { ...clusterAuth, 'accept-encoding': 'identity' } });
    const gb = await fetch(`${embedded!.url}/api/datasets/scene/v/${token(tb)}/3dtiles/tiles/${key}`, { headers: { ...embeddedAuth, 'accept-encoding': 'identity' } });
    expect(ga.status).toBe(200);
    expect(gb.status).toBe(200);
    expect(ga.headers.get('content-type')).toBe('model/gltf-binary');
    const [x, y] = [await bytes(ga), await bytes(gb)];
    expect(x.length).toBeGreaterThan(1000);
    expect(x.equals(y)).toBe(true);
  }, 60_000);

  it('a panorama renders through nginx: the embedded server\'s picture', async () => {
    const meta = await (await fetch(`${embedded!.url}/api/datasets/scene`, { headers: embeddedAuth })).json() as { bounds?: { min: number[]; max: number[] }; min?: number[]; max?: number[] };
    const min = meta.min ?? meta.bounds!.min, max = meta.max ?? meta.bounds!.max;
    const position = [(min[0] + max[0]) / 2, (min[1] + max[1]) / 2, (min[2] + max[2]) / 2].map((v) => v.toFixed(2)).join(',');
    const [a, b] = await both(`/api/panoramas?datasets=scene&position=${position}&width=512&height=256&format=png`, { redirect: 'manual' });
    expect(a.status, await a.clone().text().then((t) => t.slice(0, 300))).toBe(303);
    expect(b.status).toBe(303);
    // Round robin: the content request may reach the other replica, which answers from the shared tier.
    const ia = await fetch(`${c!.url}${a.headers.get('location')}`, { headers: clusterAuth });
    const ib = await fetch(`${embedded!.url}${b.headers.get('location')}`, { headers: embeddedAuth });
    expect(ia.status).toBe(200);
    expect(ib.status).toBe(200);
    expect(ia.headers.get('content-type')).toBe('image/png');
    const [x, y] = [await bytes(ia), await bytes(ib)];
    expect(x.length).toBeGreaterThan(1000);
    expect(x.equals(y), 'the rendered pictures differ').toBe(true);
  }, 60_000);

  it('an OGC job through one replica runs its kernels on the workers; its layer is visible through the other', async () => {
    const [a, b] = c!.servers;
    const logOf = (s: { dir: string; name: string }) => { try { return fs.readFileSync(path.join(s.dir, `${s.name}.log`), 'utf8'); } catch { return ''; } };
    const doneBefore = c!.workers.map((w) => (logOf(w).match(/^task done: /gm) ?? []).length);
    const r = await fetch(`${a.url}/processes/sor-layer/execution`, {
      method: 'POST', headers: { ...clusterAuth, 'content-type': 'application/json', prefer: 'respond-async' }, body: JSON.stringify({ inputs: {} }),
    });
    expect(r.status, await r.clone().text()).toBe(201);
    const { jobID } = await r.json() as { jobID: string };
    let job: { status: string; message?: string } = { status: 'accepted' };
    const until = Date.now() + 90_000;
    while (!['successful', 'failed', 'dismissed'].includes(job.status) && Date.now() < until) {
      await new Promise((res) => setTimeout(res, 300));
      // Any replica answers about the job (the jobs are in PostgreSQL).
      job = await (await fetch(`${b.url}/jobs/${jobID}`, { headers: clusterAuth })).json() as typeof job;
    }
    expect(job.status, job.message).toBe('successful');
    // The kernel tasks ran on the workers (each prints a line per task done).
    const doneAfter = c!.workers.map((w) => (logOf(w).match(/^task done: /gm) ?? []).length);
    expect(doneAfter.reduce((s, n) => s + n, 0) - doneBefore.reduce((s, n) => s + n, 0), c!.workers.map(logOf).join('\n').slice(-800)).toBeGreaterThan(0);
    // The layer, written through replica a, through replica b (its catalog copy catches up within a second).
    let layers: { name: string; version: string }[] = [];
    const seen = Date.now() + 10_000;
    while (!layers.some((l) => l.name === 'sor') && Date.now() < seen) {
      layers = (await (await fetch(`${b.url}/api/datasets/scene`, { headers: clusterAuth })).json() as { layers: { name: string; version: string }[] }).layers ?? [];
      if (!layers.some((l) => l.name === 'sor')) await new Promise((res) => setTimeout(res, 200));
    }
    const sor = layers.find((l) => l.name === 'sor');
    expect(sor, JSON.stringify(layers)).toBeDefined();
    // Its payload through b: the root node's layer columns (under the layer's version).
    const node = await fetch(`${b.url}/api/datasets/scene/v/${sor!.version}/layers/sor/nodes/r`, { headers: { ...clusterAuth, 'accept-encoding': 'br' } });
    expect(node.status, await node.clone().text().then((t) => t.slice(0, 300))).toBe(200);
    expect((await bytes(node)).length).toBeGreaterThan(0);
  }, 120_000);
});
