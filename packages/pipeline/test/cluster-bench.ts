/**
 * Cluster pipeline benchmark (docs/benchmarks.md "Cluster pipeline"): a plan of pipelines/ on a generated
 * scene, locally and with its kernel tasks run by 1 and by 2 queue worker processes (Redis, SeaweedFS),
 * outputs compared byte for byte; then the cost of one task through the queue against the same task on the
 * local pool.
 *   node --import tsx packages/pipeline/test/cluster-bench.ts [points=1000000] [plan=outliers,classify]
 */
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { startRedis, startSeaweedfs } from '@vantage/cluster';
import { Engine, applySettings, builtinRegistry } from '../src/index.ts';
import { KernelPool } from '../src/pool.ts';
import { connectClusterKernels } from '../src/cluster/index.ts';
import { spawnVantageWorker, writeScene } from './cluster-helpers.ts';

const POINTS = Number(process.argv[2] ?? 1_000_000);
const PLANS = (process.argv[3] ?? 'outliers,classify').split(',');
const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-pipeline-bench-'));
const registry = builtinRegistry();
const scene = path.join(tmp, 'scene.las');
const ms = (t0: number) => Math.round(performance.now() - t0);

const [redis, s3] = await Promise.all([startRedis({ dir: path.join(tmp, 'redis') }), startSeaweedfs({ dir: path.join(tmp, 's3') }), writeScene(scene, POINTS, 7)]);
Object.assign(process.env, s3.env);
const storage = s3.storageUrl('pipeline-bench');
const rows: string[] = [];
try {
  for (const name of PLANS) {
    const plan = JSON.parse(fs.readFileSync(new URL(`../../../pipelines/${name}.json`, import.meta.url), 'utf8'));
    const run = async (engine: Engine, out: string) => {
      const t0 = performance.now();
      await engine.start(applySettings(plan, [`read.path=${scene}`, `write.path=${out}`], name, registry)).done;
      return ms(t0);
    };
    const localOut = path.join(tmp, `${name}-local.las`);
    const local = new Engine({ registry, threads: 2 });
    const localMs = await run(local, localOut);
    await local.close();
    rows.push(`| ${name} | local, 2 threads | ${localMs} | | | |`);
    console.log(name, 'local', localMs, 'ms');
    // 1 worker with 2 threads (--concurrency 2), 2 workers with 1 each: the same 2 kernel threads as the local run.
    for (const [count, threads] of [[1, 2], [2, 1]]) {
      const ws = Array.from({ length: count }, () => spawnVantageWorker({ redis: redis.url, storage, env: s3.env, dir: tmp, concurrency: threads }));
      await Promise.all(ws.map((w) => w.ready));
      const k = await connectClusterKernels({ redis: redis.url, storage, slots: 2 * count * threads });
      const engine = new Engine({ registry, threads: 1, remote: k });
      const out = path.join(tmp, `${name}-${count}w.las`);
      const t = await run(engine, out);
      await engine.close();
      const s = k.stats;
      await k.close();
      await Promise.all(ws.map((w) => w.stop()));
      const same = fs.readFileSync(out).equals(fs.readFileSync(localOut));
      const per = (x: number) => (x / Math.max(1, s.tasks)).toFixed(1);
      rows.push(`| ${name} | ${count} worker${count > 1 ? 's' : ''} × ${threads} thread${threads > 1 ? 's' : ''} | ${t} | ${s.tasks} (${Math.round(s.points / Math.max(1, s.tasks) / 1000)} k points, ${(s.bytesOut / Math.max(1, s.tasks) / 2 ** 20).toFixed(1)} MiB in) | ${per(s.putMs)} / ${per(s.jobMs - s.kernelMs)} / ${per(s.getMs)} (kernel ${per(s.kernelMs)}) | ${same ? 'yes' : 'NO'} |`);
      console.log(name, `${count}x${threads}`, t, 'ms', JSON.stringify(s), same ? 'identical' : 'DIFFERENT');
    }
  }

  // One small task (2 k points, knnMean k = 8) at a time: its round trip through the queue against the local pool.
  const xyz = new Float32Array(3 * 2000).map(() => Math.random() * 50);
  const pool = new KernelPool(1);
  await pool.run({ op: 'knnMean', args: { xyz: xyz.slice(), nCore: 2000, k: 8 } });
  let t0 = performance.now();
  for (let i = 0; i < 50; i++) await pool.run({ op: 'knnMean', args: { xyz: xyz.slice(), nCore: 2000, k: 8 } });
  const poolMs = (performance.now() - t0) / 50;
  await pool.close();
  const w = spawnVantageWorker({ redis: redis.url, storage, env: s3.env, dir: tmp, concurrency: 4 });
  await w.ready;
  const k = await connectClusterKernels({ redis: redis.url, storage, minTaskPoints: 0, slots: 1 });
  await k.run({ op: 'knnMean', args: { xyz: xyz.slice(), nCore: 2000, k: 8 } });
  t0 = performance.now();
  for (let i = 0; i < 50; i++) await k.run({ op: 'knnMean', args: { xyz: xyz.slice(), nCore: 2000, k: 8 } });
  const queueMs = (performance.now() - t0) / 50;
  const q = k.stats, n = q.tasks;
  const split = `put ${(q.putMs / n).toFixed(1)}, job ${(q.jobMs / n).toFixed(1)} (of which kernel ${(q.kernelMs / n).toFixed(1)}), get ${(q.getMs / n).toFixed(1)} ms`;
  await k.close();
  const k8 = await connectClusterKernels({ redis: redis.url, storage, minTaskPoints: 0, slots: 8 });
  t0 = performance.now();
  await Promise.all(Array.from({ length: 200 }, () => k8.run({ op: 'knnMean', args: { xyz: xyz.slice(), nCore: 2000, k: 8 } })));
  const perSecond = 200 / ((performance.now() - t0) / 1000);
  await k8.close();
  await w.stop();
  rows.push('', `one 2 k-point task: local pool ${poolMs.toFixed(2)} ms, through the queue ${queueMs.toFixed(1)} ms one at a time (${split}), ${perSecond.toFixed(0)} tasks/s with 8 in flight (1 worker, --concurrency 4)`);
} finally {
  await Promise.allSettled([redis.stop(), s3.stop()]);
  fs.rmSync(tmp, { recursive: true, force: true });
}
console.log(`\n${POINTS} points, ${os.cpus().length} cores, ${new Date().toISOString()}\n`);
console.log('| plan | where the kernels run | wall ms | remote tasks (mean size) | ms per task: put / queue+worker I/O / get | same bytes |');
console.log('|---|---|---|---|---|---|');
console.log(rows.join('\n'));
