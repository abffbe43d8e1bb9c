/**
 * npm run bench:cluster-ingest: what the work queue costs and what spreading an ingest over worker processes
 * gives on this machine.
 *
 * 1. The queue alone (Redis + BullMQ, @vantage/queue): enqueue rate (adds in flight at once, no worker), drain
 *    rate of no-op jobs (one worker, concurrency 16), and a no-op task's submit → result latency through
 *    TaskQueue.run (one at a time, median and p95), with Redis's AOF at `appendfsync everysec` (what
 *    startRedis uses) and at `always`.
 * 2. An ingest of a generated scene: single-host (this process's worker threads) and coordinated over 1, 2 and
 *    3 `vantage worker` processes (concurrency 1 each) with its files staged in SeaweedFS; the nodes of every
 *    cluster run are checked against the single-host ones. On 2 cores, more than 2 workers cannot run faster:
 *    the figure shows the queue and staging overhead rather than a speed-up.
 *
 * Options (env): BENCH_POINTS (default 4M), BENCH_JOBS (default 20000).
 */
import { createHash } from 'node:crypto';
import { spawnSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { Queue, QueueEvents, Worker } from 'bullmq';
import { Redis } from 'ioredis';
import { REPO_ROOT, startRedis, startSeaweedfs, startWorker, type RunningService } from '@vantage/cluster';
import { ingest, type IngestResult } from '@vantage/lod';
import { TaskQueue, startQueueWorker } from '@vantage/queue';
import { openBlobStore } from '@vantage/storage';
import { Store } from '@vantage/store';

const POINTS = Number(process.env.BENCH_POINTS ?? 4_000_000);
const JOBS = Number(process.env.BENCH_JOBS ?? 20_000);
const CLI = path.join(REPO_ROOT, 'apps/cli/bin/vantage.js');
const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-bench-cluster-ingest-'));
const load = (): string => os.loadavg().map((l) => l.toFixed(2)).join(' ');
const q = (xs: number[], p: number): number => [...xs].sort((a, b) => a - b)[Math.min(xs.length - 1, Math.floor(p * xs.length))];

async function queueBench(redisUrl: string, fsync: 'everysec' | 'always'): Promise<void> {
  const admin = new Redis(redisUrl);
  await admin.config('SET', 'appendfsync', fsync);
  const name = `bench-${fsync}`;
  const conn = new Redis(redisUrl, { maxRetriesPerRequest: null });
  const queue = new Queue(name, { connection: conn });
  // Enqueue: the adds TaskQueue.run makes (one job each, attempts and backoff set), all in flight at once.
  let t0 = performance.now();
  const batch = 1000;
  for (let i = 0; i < JOBS; i += batch) {
    await Promise.all(Array.from({ length: Math.min(batch, JOBS - i) }, (_, k) => queue.add('noop', { payload: { i: i + k }, label: 'noop' }, { attempts: 5, backoff: { type: 'exponential', delay: 1000 }, removeOnComplete: { age: 3600 } })));
  }
  const enqueue = JOBS / ((performance.now() - t0) / 1000);
  // Drain: one worker takes them all (no-op handler).
  const evConn = new Redis(redisUrl, { maxRetriesPerRequest: null });
  const wConn = new Redis(redisUrl, { maxRetriesPerRequest: null });
  const events = new QueueEvents(name, { connection: evConn });
  await events.waitUntilReady();
  t0 = performance.now();
  const w = new Worker(name, async () => null, { connection: wConn, concurrency: 16 });
  for (;;) {
    const c = await queue.getJobCounts('wait', 'active', 'completed');
    if (c.completed >= JOBS) break;
    await new Promise((r) => setTimeout(r, 20));
  }
  const drain = JOBS / ((performance.now() - t0) / 1000);
  await w.close();
  await events.close();
  await queue.obliterate({ force: true });
  await queue.close();
  for (const c of [conn, evConn, wConn]) c.disconnect();
  // Latency: submit → result of a no-op through TaskQueue.run, one at a time, one worker.
  const tq = await TaskQueue.open(redisUrl, `${name}-rt`);
  const worker = await startQueueWorker({ redis: redisUrl, name: `${name}-rt`, handlers: { noop: async () => ({ ok: 1 }) } });
  for (let i = 0; i < 20; i++) await tq.run('noop', {});
  const lat: number[] = [];
  for (let i = 0; i < 300; i++) {
    const s = performance.now();
    await tq.run('noop', { i });
    lat.push(performance.now() - s);
  }
  // Throughput of TaskQueue.run itself: 5000 no-op tasks in flight, one worker of concurrency 16.
  await worker.close();
  const wide = await startQueueWorker({ redis: redisUrl, name: `${name}-rt`, concurrency: 16, handlers: { noop: async () => ({ ok: 1 }) } });
  t0 = performance.now();
  await Promise.all(Array.from({ length: 5000 }, (_, i) => tq.run('noop', { i })));
  const runRate = 5000 / ((performance.now() - t0) / 1000);
  await wide.close();
  await tq.close();
  await admin.config('SET', 'appendfsync', 'everysec');
  admin.disconnect();
  console.log(`queue, appendfsync ${fsync}: enqueue ${Math.round(enqueue)} jobs/s, drain ${Math.round(drain)} no-op jobs/s (${JOBS} jobs), ` +
    `TaskQueue.run no-op latency median ${q(lat, 0.5).toFixed(2)} ms, p95 ${q(lat, 0.95).toFixed(2)} ms; 5000 run() in flight: ${Math.round(runRate)} tasks/s; load ${load()}`);
}

const hash = (b: Uint8Array): string => createHash('sha256').update(b).digest('hex');

async function nodesOf(store: Store, id: string): Promise<string[]> {
  return Promise.all(store.nodes(id).map(async (n) => `${n.key}:${n.numPoints}:${n.byteSize ? hash(await store.readNodePayloadAsync(id, n)) : ''}`));
}

function line(what: string, r: IngestResult, extra = ''): string {
  const ph = Object.entries(r.phases ?? {}).map(([k, v]) => `${k} ${(v as number).toFixed(1)}`).join(', ');
  return `${what}: ${r.seconds.toFixed(1)} s (${Math.round(r.dataset.pointCount / r.seconds).toLocaleString('en-US')} pts/s; ${ph})${extra}; load ${load()}`;
}

async function main(): Promise<void> {
  const services: RunningService[] = [];
  const workers: RunningService[] = [];
  try {
    console.log(`machine: ${os.cpus().length} cores (${os.cpus()[0]?.model}), ${Math.round(os.totalmem() / 2 ** 30)} GiB; load ${load()}`);
    const [redis, s3] = await Promise.all([startRedis({ dir: path.join(tmp, 'redis') }), startSeaweedfs({ dir: path.join(tmp, 's3') })]);
    services.push(redis, s3);
    for (const fsync of ['everysec', 'always'] as const) await queueBench(redis.url, fsync);

    for (const [k, v] of Object.entries(s3.env)) process.env[k] = v;
    const storage = s3.storageUrl('bench');
    const scene = path.join(tmp, 'scene.las');
    const g = spawnSync(process.execPath, [CLI, 'generate', '--points', String(POINTS), '--seed', '5', '--out', scene, '--json'], { encoding: 'utf8', cwd: REPO_ROOT });
    if (g.status !== 0) throw new Error(`generate: ${g.stderr}`);
    const opts = { workers: 2, memory: 512 * 2 ** 20 };
    const ref = await ingest(path.join(tmp, 'single'), [scene], { id: 'scene', ...opts });
    console.log(line(`single host, ${POINTS.toLocaleString('en-US')} points, 2 worker threads`, ref));
    const single = Store.open(path.join(tmp, 'single'), { create: false });
    const want = await nodesOf(single, 'scene');
    await single.close();
    const env = { ...s3.env, VANTAGE_REDIS: redis.url, VANTAGE_STORAGE: storage };
    const queue = await TaskQueue.open(redis.url);
    const blobs = openBlobStore(storage);
    const seen: number[] = [];
    for (let n = 1; n <= 3; n++) {
      while (workers.length < n) workers.push(await startWorker({ dir: path.join(tmp, 'workers', `w${workers.length + 1}`), name: `w${workers.length + 1}`, env, concurrency: 1 }));
      const dir = path.join(tmp, `coordinator-${n}`);
      const r = await ingest(dir, [scene], { id: `scene-${n}`, ...opts, cluster: { queue, blobs }, openStore: (d) => Store.connect(d, { create: true, storage }) });
      const store = await Store.connect(dir, { storage });
      const got = await nodesOf(store, `scene-${n}`);
      await store.close();
      const same = got.length === want.length && got.every((x, i) => x === want[i]);
      // What each worker did in this run: its log's task lines since the last run (count, and their time in ms,
      // which includes the staging: downloads of inputs, uploads of outputs).
      const done = workers.map((w) => fs.readFileSync(path.join(w.dir, `${w.name}.log`), 'utf8').split('\n').filter((l) => l.startsWith('task done:')));
      const tasks = done.map((d, i) => d.length - (seen[i] ?? 0));
      const taskMs = done.map((d, i) => d.slice(seen[i] ?? 0).reduce((a, l) => a + Number(/in (\d+) ms/.exec(l)?.[1] ?? 0), 0));
      done.forEach((d, i) => (seen[i] = d.length));
      console.log(line(`cluster, ${n} worker process${n > 1 ? 'es' : ''}`, r, `, speed-up ${(ref.seconds / r.seconds).toFixed(2)}x of single host, tasks per worker ${tasks.join('/')} (${taskMs.map((m) => (m / 1000).toFixed(1)).join('/')} s in tasks), nodes ${same ? 'identical' : 'DIFFERENT'}`));
      if (!same) process.exitCode = 1;
    }
    await queue.close();
    await blobs.close();
  } finally {
    for (const w of workers) await w.stop().catch(() => undefined);
    for (const s of services.reverse()) await s.stop().catch(() => undefined);
    fs.rmSync(tmp, { recursive: true, force: true });
  }
}

await main();
