/**
 * Cluster pipeline benchmark (docs/benchmarks.md "Cluster pipeline"): a plan of pipelines/ on a generated
 * scene, locally and with its kernel tasks run by 1 and by 2 `vantage worker` processes (Redis, SeaweedFS),
 * every output compared byte for byte with the local one; then the cost of one task through the queue
 * against the same task on the local pool. The VM is shared, so each configuration runs `rounds` times,
 * interleaved (local, 1 worker, 2 workers, then again), and the table gives the median and the range.
 *   node --import tsx packages/pipeline/test/cluster-bench.ts [points=1000000] [plans=outliers,classify] [rounds=3]
 */
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { startRedis, startSeaweedfs } from '@vantage/cluster';
import { Engine, applySettings, builtinRegistry } from '../src/index.ts';
import { KernelPool } from '../src/pool.ts';
import { connectClusterKernels, type ClusterKernelStats } from '../src/cluster/index.ts';
import { spawnVantageWorker, writeScene, type WorkerChild } from './cluster-helpers.ts';

const POINTS = Number(process.argv[2] ?? 1_000_000);
const PLANS = (process.argv[3] ?? 'outliers,classify').split(',');
const ROUNDS = Number(process.argv[4] ?? 3);
const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-pipeline-bench-'));
const registry = builtinRegistry();
const scene = path.join(tmp, 'scene.las');
const ms = (t0: number) => Math.round(performance.now() - t0);
const median = (a: number[]) => [...a].sort((x, y) => x - y)[Math.floor(a.length / 2)];

const [redis, s3] = await Promise.all([startRedis({ dir: path.join(tmp, 'redis') }), startSeaweedfs({ dir: path.join(tmp, 's3') }), writeScene(scene, POINTS, 7)]);
Object.assign(process.env, s3.env);
const storage = s3.storageUrl('pipeline-bench');
// 1 worker with 2 threads (--concurrency 2), 2 workers with 1 each: the same 2 kernel threads as the local
// run. Each set on a queue of its own, so that both sets stay up between rounds.
const sets: { name: string; queue: string; workers: WorkerChild[] }[] = [
  { name: '1 worker × 2 threads', queue: 'bench-1', workers: [spawnVantageWorker({ redis: redis.url, storage, env: s3.env, dir: tmp, concurrency: 2, queue: 'bench-1' })] },
  { name: '2 workers × 1 thread', queue: 'bench-2', workers: [0, 1].map(() => spawnVantageWorker({ redis: redis.url, storage, env: s3.env, dir: tmp, concurrency: 1, queue: 'bench-2' })) },
];
const rows: string[] = [];
try {
  await Promise.all(sets.flatMap((s) => s.workers.map((w) => w.ready)));
  for (const name of PLANS) {
    const plan = JSON.parse(fs.readFileSync(new URL(`../../../pipelines/${name}.json`, import.meta.url), 'utf8'));
    const run = async (engine: Engine, out: string) => {
      const t0 = performance.now();
      await engine.start(applySettings(plan, [`read.path=${scene}`, `write.path=${out}`], name, registry)).done;
      return ms(t0);
    };
    const localOut = path.join(tmp, `${name}-local.las`);
    const times: Record<string, number[]> = { local: [] };
    const stats: Record<string, ClusterKernelStats> = {};
    let same = true;
    for (let r = 0; r < ROUNDS; r++) {
      const local = new Engine({ registry, threads: 2 });
      times.local.push(await run(local, localOut));
      await local.close();
      for (const set of sets) {
        const k = await connectClusterKernels({ redis: redis.url, storage, queueName: set.queue, slots: 4 });
        const engine = new Engine({ registry, threads: 1, remote: k });
        const out = path.join(tmp, `${name}-${set.queue}.las`);
        (times[set.name] ??= []).push(await run(engine, out));
        await engine.close();
        stats[set.name] = k.stats;
        await k.close();
        same &&= fs.readFileSync(out).equals(fs.readFileSync(localOut));
      }
      console.log(name, 'round', r + 1, JSON.stringify(times));
    }
    const fmt = (t: number[]) => `${(median(t) / 1000).toFixed(2)} (${(Math.min(...t) / 1000).toFixed(2)}–${(Math.max(...t) / 1000).toFixed(2)})`;
    rows.push(`| ${name} | local, 2 threads | ${fmt(times.local)} | | | |`);
    for (const set of sets) {
      const s = stats[set.name], per = (x: number) => (x / Math.max(1, s.tasks)).toFixed(0);
      rows.push(`| ${name} | ${set.name} | ${fmt(times[set.name])} | ${(median(times[set.name]) / median(times.local)).toFixed(2)} | ${s.tasks} (${Math.round(s.points / Math.max(1, s.tasks) / 1000)} k points, ${(s.bytesOut / Math.max(1, s.tasks) / 2 ** 20).toFixed(1)} MiB out, ${(s.bytesIn / Math.max(1, s.tasks) / 2 ** 20).toFixed(1)} MiB back) | ${per(s.putMs)} / ${per(s.jobMs - s.kernelMs)} / ${per(s.getMs)} (${per(s.kernelMs)}) |`);
    }
    rows.push(`| ${name} | outputs identical to the local run's | ${same ? 'yes, every run' : 'NO'} | | | |`);
  }

  // One small task (2 k points, knnMean k = 8) at a time: its round trip through the queue against the local pool.
  const xyz = new Float32Array(3 * 2000).map(() => Math.random() * 50);
  const task = () => ({ op: 'knnMean' as const, args: { xyz: xyz.slice(), nCore: 2000, k: 8 } });
  const pool = new KernelPool(1);
  await pool.run(task());
  let t0 = performance.now();
  for (let i = 0; i < 50; i++) await pool.run(task());
  const poolMs = (performance.now() - t0) / 50;
  await pool.close();
  const q1 = sets[0].queue;
  const warm = await connectClusterKernels({ redis: redis.url, storage, queueName: q1, minTaskPoints: 0, slots: 2 });
  await Promise.all([warm.run(task()), warm.run(task())]); // both of the worker's threads started
  await warm.close();
  const k = await connectClusterKernels({ redis: redis.url, storage, queueName: q1, minTaskPoints: 0, slots: 1 });
  t0 = performance.now();
  for (let i = 0; i < 50; i++) await k.run(task());
  const queueMs = (performance.now() - t0) / 50;
  const q = k.stats, n = q.tasks;
  await k.close();
  const k8 = await connectClusterKernels({ redis: redis.url, storage, queueName: q1, minTaskPoints: 0, slots: 8 });
  t0 = performance.now();
  await Promise.all(Array.from({ length: 200 }, () => k8.run(task())));
  const perSecond = 200 / ((performance.now() - t0) / 1000);
  await k8.close();
  rows.push('', `one 2 k-point task: local pool ${poolMs.toFixed(2)} ms; through the queue ${queueMs.toFixed(1)} ms one at a time (put ${(q.putMs / n).toFixed(1)}, job ${(q.jobMs / n).toFixed(1)} of which kernel ${(q.kernelMs / n).toFixed(1)}, get ${(q.getMs / n).toFixed(1)} ms); ${perSecond.toFixed(0)} tasks/s with 8 in flight (1 worker, --concurrency 2)`);
} finally {
  await Promise.allSettled(sets.flatMap((s) => s.workers.map((w) => w.stop())));
  await Promise.allSettled([redis.stop(), s3.stop()]);
  fs.rmSync(tmp, { recursive: true, force: true });
}
console.log(`\n${POINTS} points, ${ROUNDS} rounds, ${os.cpus().length} cores, load ${os.loadavg().map((l) => l.toFixed(1)).join(' ')}, ${new Date().toISOString()}\n`);
console.log('| plan | where the kernels run | wall s, median (range) | × local | remote tasks per run (mean size) | ms per task: put / job − kernel / get (kernel) |');
console.log('|---|---|---|---:|---|---|');
console.log(rows.join('\n'));
