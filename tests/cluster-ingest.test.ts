/**
 * The distributed ingest: a coordinator (this process) sends the ingest's tasks through Redis to `vantage
 * worker` processes that stage their files in SeaweedFS; the dataset is published into S3 + PostgreSQL. The
 * nodes must be those of a single-host ingest with the same settings (every row and payload), and nodes.bin
 * the same bytes whatever the number of workers; a worker SIGKILLed mid-task changes nothing; the ingest's
 * temporary objects are gone at the end.
 */
import { createHash } from 'node:crypto';
import { spawnSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { REPO_ROOT, startPostgres, startRedis, startSeaweedfs, startWorker, type RunningService } from '@vantage/cluster';
import { ingest, type IngestOptions } from '@vantage/lod';
import { TaskQueue } from '@vantage/queue';
import { openBlobStore, type BlobStore } from '@vantage/storage';
import { Store } from '@vantage/store';
import { sharedData } from './data.ts';

const CLI = path.join(REPO_ROOT, 'apps/cli/bin/vantage.js');
const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-cluster-ingest-'));
const services: RunningService[] = [];
const workers: RunningService[] = [];
let env: Record<string, string>;
let storage: string, db: string;
let queue: TaskQueue, blobs: BlobStore;
let scene: string;

beforeAll(async () => {
  const [s3, pg, redis] = await Promise.all([
    startSeaweedfs({ dir: path.join(tmp, 's3') }), startPostgres({ dir: path.join(tmp, 'pg') }), startRedis({ dir: path.join(tmp, 'redis') }),
  ]);
  services.push(s3, pg, redis);
  for (const [k, v] of Object.entries(s3.env)) process.env[k] = v;
  storage = s3.storageUrl('vantage');
  db = await pg.database('vantage');
  env = { ...s3.env, VANTAGE_REDIS: redis.url, VANTAGE_STORAGE: storage };
  queue = await TaskQueue.open(redis.url);
  blobs = openBlobStore(storage);
  scene = path.join(tmp, 'scene.las');
  const g = spawnSync(process.execPath, [CLI, 'generate', '--points', '400k', '--seed', '3', '--out', scene, '--json'], { encoding: 'utf8', cwd: REPO_ROOT, timeout: 60_000 });
  if (g.status !== 0) throw new Error(`generate failed: ${g.stderr}`);
}, 120_000);

afterAll(async () => {
  await queue?.close();
  await blobs?.close();
  for (const w of workers) await w.stop().catch(() => undefined);
  for (const s of services.reverse()) await s.stop().catch(() => undefined);
  fs.rmSync(tmp, { recursive: true, force: true });
}, 60_000);

let nWorkers = 0;
async function addWorker(): Promise<RunningService> {
  const name = `worker-${++nWorkers}`;
  const w = await startWorker({ dir: path.join(tmp, 'workers', name), name, env, concurrency: 1 });
  workers.push(w);
  return w;
}
async function stopWorkers(): Promise<void> {
  for (const w of workers.splice(0)) await w.stop();
}

interface Snapshot {
  rows: Record<string, unknown>[];
  payloads: string[];
  nodesBin: string;
}

const hash = (b: Uint8Array): string => createHash('sha256').update(b).digest('hex');

/** Every node row and payload of a dataset; nodes.bin is the payloads back to back in byteOffset order. */
async function snapshot(store: Store, id: string): Promise<Snapshot> {
  const nodes = store.nodes(id);
  const payloads = await Promise.all(nodes.map(async (n) => (n.byteSize ? hash(await store.readNodePayloadAsync(id, n)) : '')));
  const byOffset = nodes.filter((n) => n.byteSize).sort((a, b) => a.byteOffset - b.byteOffset);
  const whole = createHash('sha256');
  let at = 0;
  for (const n of byOffset) {
    expect(n.byteOffset, `nodes.bin has no gap before ${n.key}`).toBe(at);
    whole.update(await store.readNodePayloadAsync(id, n));
    at += n.byteSize;
  }
  expect(at).toBe(store.getDataset(id)!.bytes);
  return { rows: nodes.map((n) => ({ ...n })), payloads, nodesBin: whole.digest('hex') };
}

const withoutOffsets = (s: Snapshot) => s.rows.map(({ byteOffset: _o, ...r }, i) => ({ ...r, payload: s.payloads[i] }));

async function single(id: string, file: string, opts: IngestOptions): Promise<Snapshot> {
  const dir = path.join(tmp, `single-${id}`);
  await ingest(dir, [file], { id, ...opts });
  const store = Store.open(dir, { create: false });
  try {
    return await snapshot(store, id);
  } finally {
    await store.close();
  }
}

async function clustered(id: string, file: string, opts: IngestOptions, during?: () => Promise<void>): Promise<Snapshot> {
  const dir = path.join(tmp, `coordinator-${id}`);
  const run = ingest(dir, [file], { id, ...opts, cluster: { queue, blobs }, openStore: (d) => Store.connect(d, { create: true, storage, db }) });
  await during?.();
  const res = await run;
  const reader = await Store.connect(path.join(tmp, `reader-${id}`), { create: true, storage, db });
  try {
    await reader.refresh();
    expect(reader.getDataset(id)?.pointCount).toBe(res.dataset.pointCount);
    return await snapshot(reader, id);
  } finally {
    await reader.close();
  }
}

async function tmpObjects(): Promise<string[]> {
  const keys: string[] = [];
  for await (const o of blobs.list('tmp/')) keys.push(o.key);
  return keys;
}

/** Resolves once a worker's log shows it started a task matching `re`. */
async function taskStarted(w: RunningService, re: RegExp, timeoutMs = 60_000): Promise<string> {
  const log = path.join(w.dir, `${w.name}.log`);
  const until = Date.now() + timeoutMs;
  while (Date.now() < until) {
    const line = (fs.existsSync(log) ? fs.readFileSync(log, 'utf8') : '').split('\n').find((l) => l.startsWith('task start:') && re.test(l));
    if (line) return line;
    await new Promise((r) => setTimeout(r, 50));
  }
  throw new Error(`${w.name} started no task matching ${re}`);
}

describe('distributed ingest (Redis queue, SeaweedFS staging, PostgreSQL catalog)', () => {
  // Many chunks, cells split by the coordinator, merges of the upper levels (a small budget).
  const real = { file: sharedData('pdal/las_with_several_extra_byte_bloc.laz'), opts: { workers: 2, memory: 24 * 2 ** 20, maxLeafPoints: 20_000, gridSize: 64 } };
  const gen = (): { file: string; opts: IngestOptions } => ({ file: scene, opts: { workers: 2, memory: 48 * 2 ** 20, maxLeafPoints: 20_000 } });

  it('gives the nodes of a single-host ingest, and the same nodes.bin with 1 or 2 workers (a real file and a generated scene)', async () => {
    for (const [name, c] of [['real', real], ['scene', gen()]] as const) {
      const ref = await single(name, c.file, c.opts);
      await addWorker();
      const one = await clustered(`${name}-w1`, c.file, c.opts);
      await addWorker();
      const two = await clustered(`${name}-w2`, c.file, c.opts);
      await stopWorkers();
      expect(ref.rows.length).toBeGreaterThan(20);
      expect(withoutOffsets(one)).toEqual(withoutOffsets(ref));
      expect(two.rows).toEqual(one.rows);
      expect(two.payloads).toEqual(one.payloads);
      expect(two.nodesBin).toBe(one.nodesBin);
    }
    expect(await tmpObjects()).toEqual([]);
  }, 240_000);

  it('still gives the same nodes when a worker is SIGKILLed in the middle of a chunk', async () => {
    const c = real;
    const ref = await single('kill-ref', c.file, c.opts);
    const [a, b] = [await addWorker(), await addWorker()];
    let killed = '';
    const got = await clustered('killed', c.file, c.opts, async () => {
      // Whichever of the two takes a chunk first is killed while it builds it.
      killed = await Promise.race([taskStarted(a, /: chunk /), taskStarted(b, /: chunk /)]);
      const victim = fs.readFileSync(path.join(a.dir, `${a.name}.log`), 'utf8').includes(killed) ? a : b;
      process.kill(victim.pid, 'SIGKILL');
    });
    await stopWorkers();
    expect(killed).toMatch(/chunk r/);
    expect(withoutOffsets(got)).toEqual(withoutOffsets(ref));
    expect(await tmpObjects()).toEqual([]);
  }, 150_000);

  it('stopped in the middle (its signal aborted), leaves no temporary object and publishes nothing', async () => {
    const w = await addWorker();
    const stop = new AbortController();
    const run = ingest(path.join(tmp, 'coordinator-stopped'), [real.file], {
      id: 'stopped', ...real.opts, signal: stop.signal, cluster: { queue, blobs }, openStore: (d) => Store.connect(d, { create: true, storage, db }),
    });
    await taskStarted(w, /: chunk /);
    stop.abort();
    await expect(run).rejects.toThrow();
    await stopWorkers();
    expect(await tmpObjects()).toEqual([]);
    const reader = await Store.connect(path.join(tmp, 'reader-stopped'), { create: true, storage, db });
    try {
      await reader.refresh();
      expect(reader.getDataset('stopped')).toBeUndefined();
    } finally {
      await reader.close();
    }
  }, 90_000);
});
