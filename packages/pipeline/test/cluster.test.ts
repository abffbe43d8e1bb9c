/**
 * Cluster mode of the pipeline over the real engines: Redis (BullMQ, @vantage/queue), SeaweedFS (S3,
 * @vantage/storage) and two `vantage worker` processes. A plan
 * of pipelines/ writes the same file byte for byte locally and with its kernel tasks run by the workers,
 * and again when one worker is SIGKILLed in the middle of a task (the task is taken over by the other).
 */
import { execFile } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { startRedis, startSeaweedfs, type RunningService, type SeaweedfsService } from '@vantage/cluster';
import { Engine, applySettings, builtinRegistry } from '../src/index.ts';
import { connectClusterKernels, type ClusterConnection } from '../src/cluster/index.ts';
import { REPO, spawnVantageWorker, writeScene, type WorkerChild } from './cluster-helpers.ts';

const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-pipeline-cluster-'));
const scene = path.join(tmp, 'scene.las');
const registry = builtinRegistry();
const plan = JSON.parse(fs.readFileSync(new URL('../../../pipelines/classify.json', import.meta.url), 'utf8'));
const POINTS = 300_000;
const cli = fileURLToPath(new URL('../../../apps/cli/bin/vantage.js', import.meta.url));
let redis: RunningService, s3: SeaweedfsService, storage: string;
let workers: WorkerChild[] = [];
let kernels: ClusterConnection | null = null;
let localFile = '';

/** The CLI as a child process, asynchronously (the worker children's output is read meanwhile). */
function vantage(args: string[], env: NodeJS.ProcessEnv): Promise<{ status: number; stdout: string; stderr: string }> {
  return new Promise((resolve) => {
    execFile(process.execPath, [cli, ...args], { encoding: 'utf8', env, cwd: REPO, timeout: 100_000, killSignal: 'SIGKILL', maxBuffer: 1 << 24 },
      (e, stdout, stderr) => resolve({ status: e ? (typeof e.code === 'number' ? e.code : -1) : 0, stdout, stderr }));
  });
}

const runPlan = async (engine: Engine, out: string) => {
  const raw = applySettings(plan, [`read.path=${scene}`, `write.path=${out}`], 'classify.json', registry);
  return engine.start(raw).done;
};

beforeAll(async () => {
  [redis, s3] = await Promise.all([startRedis({ dir: path.join(tmp, 'redis') }), startSeaweedfs({ dir: path.join(tmp, 's3') }), writeScene(scene, POINTS, 23)]) as [RunningService, SeaweedfsService, void];
  Object.assign(process.env, s3.env);
  storage = s3.storageUrl('pipeline-test');
  workers = [0, 1].map(() => spawnVantageWorker({ redis: redis.url, storage, env: s3.env, dir: tmp, concurrency: 1 }));
  localFile = path.join(tmp, 'local.las');
  const local = new Engine({ registry, threads: 2 });
  try { await runPlan(local, localFile); } finally { await local.close(); }
  await Promise.all(workers.map((w) => w.ready));
}, 150_000);

afterAll(async () => {
  await kernels?.close().catch(() => undefined);
  await Promise.allSettled(workers.map((w) => w.stop()));
  await Promise.allSettled([redis?.stop(), s3?.stop()]);
  fs.rmSync(tmp, { recursive: true, force: true });
});

describe('a plan of pipelines/ through two queue workers', () => {
  it('classify.json: every whole tile of SOR and of the objects runs on the workers, the file is the local run\'s byte for byte', async () => {
    // Smaller tasks than the default (20 k points, the smallest whole tile) go too: many of this small scene's
    // tiles are under it, and more jobs make the spreading over two workers and the kill below certain.
    kernels = await connectClusterKernels({ redis: redis.url, storage, minTaskPoints: 10_000, slots: 4 });
    const engine = new Engine({ registry, threads: 1, remote: kernels });
    const out = path.join(tmp, 'cluster.las');
    try { await runPlan(engine, out); } finally { await engine.close(); }
    const st = kernels.stats;
    expect(st.tasks).toBeGreaterThanOrEqual(20);
    expect(Object.keys(st.byWorker)).toHaveLength(2);
    expect(workers.reduce((a, w) => a + w.done().filter((l) => l.startsWith('pipeline ')).length, 0)).toBe(st.tasks);
    expect(fs.readFileSync(out).equals(fs.readFileSync(localFile))).toBe(true);
  }, 120_000);

  it('a worker SIGKILLed in the middle of a task: the other takes it over, the file is the same', async () => {
    const [doomed, survivor] = workers;
    const engine = new Engine({ registry, threads: 1, remote: kernels! });
    const out = path.join(tmp, 'killed.las');
    const before = doomed.lines.length;
    const run = runPlan(engine, out);
    // Its second task of this run: by then it is in the middle of the plan's first neighbourhood filter.
    await doomed.waitLine(/^task start: /);
    await doomed.waitLine(/^task start: /);
    // The process that runs the tasks, not its launcher (which would let it finish the task before it notices).
    process.kill(doomed.pid(), 'SIGKILL');
    await doomed.exited;
    const lost = doomed.unfinished();
    try { await run; } finally { await engine.close(); }
    expect(doomed.lines.length).toBeGreaterThan(before);
    // The task it had started and not finished was finished by the survivor.
    expect(lost).toHaveLength(1);
    expect(survivor.done()).toContain(lost[0]);
    expect(fs.readFileSync(out).equals(fs.readFileSync(localFile))).toBe(true);
  }, 120_000);

  it('vantage run --redis --storage: the plan\'s tiles go to the (surviving) worker, the same file; --redis alone is refused naming --storage', async () => {
    const out = path.join(tmp, 'cli.las');
    const survivor = workers[1];
    const doneBefore = survivor.done().length;
    const env: NodeJS.ProcessEnv = { ...process.env, ...s3.env };
    delete env.VANTAGE_REDIS;
    delete env.VANTAGE_STORAGE;
    const r = await vantage(['run', 'pipelines/classify.json', '--set', `read.path=${scene}`, '--set', `write.path=${out}`, '--redis', redis.url, '--storage', storage, '--json'], env);
    expect(r.status, r.stderr).toBe(0);
    const summary = JSON.parse(r.stdout);
    // With the default task size: the tiles of 20 k points or more.
    expect(summary.results.cluster.kernelTasks).toBeGreaterThan(0);
    expect(survivor.done().length - doneBefore).toBe(summary.results.cluster.kernelTasks);
    expect(summary.results.cluster.workers).toBe(1);
    expect(fs.readFileSync(out).equals(fs.readFileSync(localFile))).toBe(true);
    const bad = await vantage(['run', 'pipelines/outliers.json', '--set', `read.path=${scene}`, '--set', `write.path=${out}.2`, '--redis', redis.url], env);
    expect(bad.status).toBe(1);
    expect(bad.stderr).toContain('give --storage (VANTAGE_STORAGE) too');
    expect(bad.stderr).not.toMatch(/\n\s+at /);
  }, 120_000);
});
