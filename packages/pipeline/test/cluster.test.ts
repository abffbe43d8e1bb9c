/**
 * Cluster mode of the pipeline over the real engines: Redis (BullMQ, @vantage/queue), SeaweedFS (S3,
 * @vantage/storage) and two worker processes (cluster-worker-child.ts: what `vantage worker` runs). A plan
 * of pipelines/ writes the same file byte for byte locally and with its kernel tasks run by the workers,
 * and again when one worker is SIGKILLed in the middle of a task (the task is taken over by the other).
 */
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { startRedis, startSeaweedfs, type RunningService, type SeaweedfsService } from '@vantage/cluster';
import { Engine, applySettings, builtinRegistry } from '../src/index.ts';
import { connectClusterKernels, type ClusterConnection } from '../src/cluster/index.ts';
import { spawnPipelineWorker, writeScene, type WorkerChild } from './cluster-helpers.ts';

const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-pipeline-cluster-'));
const scene = path.join(tmp, 'scene.las');
const registry = builtinRegistry();
const plan = JSON.parse(fs.readFileSync(new URL('../../../pipelines/classify.json', import.meta.url), 'utf8'));
const POINTS = 300_000;
let redis: RunningService, s3: SeaweedfsService, storage: string;
let workers: WorkerChild[] = [];
let kernels: ClusterConnection | null = null;
let localFile = '';

const runPlan = async (engine: Engine, out: string) => {
  const raw = applySettings(plan, [`read.path=${scene}`, `write.path=${out}`], 'classify.json', registry);
  return engine.start(raw).done;
};

beforeAll(async () => {
  [redis, s3] = await Promise.all([startRedis({ dir: path.join(tmp, 'redis') }), startSeaweedfs({ dir: path.join(tmp, 's3') }), writeScene(scene, POINTS, 23)]) as [RunningService, SeaweedfsService, void];
  Object.assign(process.env, s3.env);
  storage = s3.storageUrl('pipeline-test');
  workers = [0, 1].map(() => spawnPipelineWorker(redis.url, storage, s3.env, 1, 1));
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
    // Tiles of a 300 k-point scene are ~20 k points; the default (50 k) is for streams of 0.8 M points or more.
    kernels = await connectClusterKernels({ redis: redis.url, storage, minTaskPoints: 10_000, slots: 4 });
    const engine = new Engine({ registry, threads: 1, remote: kernels });
    const out = path.join(tmp, 'cluster.las');
    try { await runPlan(engine, out); } finally { await engine.close(); }
    const st = kernels.stats;
    expect(st.tasks).toBeGreaterThanOrEqual(20);
    expect(Object.keys(st.byWorker)).toHaveLength(2);
    expect(workers.reduce((a, w) => a + w.done().length, 0)).toBe(st.tasks);
    expect(fs.readFileSync(out).equals(fs.readFileSync(localFile))).toBe(true);
  }, 120_000);

  it('a worker SIGKILLed in the middle of a task: the other takes it over, the file is the same', async () => {
    const [doomed, survivor] = workers;
    const engine = new Engine({ registry, threads: 1, remote: kernels! });
    const out = path.join(tmp, 'killed.las');
    const before = doomed.lines.length;
    const run = runPlan(engine, out);
    // Its second task of this run: by then it is in the middle of the plan's first neighbourhood filter.
    await doomed.waitLine(/^start /);
    await doomed.waitLine(/^start /);
    doomed.child.kill('SIGKILL');
    await new Promise((r) => doomed.child.once('exit', r));
    const lost = doomed.unfinished();
    try { await run; } finally { await engine.close(); }
    expect(doomed.lines.length).toBeGreaterThan(before);
    // The job it had started and not finished was finished by the survivor (a job keeps its id when taken over).
    expect(lost).toHaveLength(1);
    expect(survivor.done()).toContain(lost[0]);
    expect(fs.readFileSync(out).equals(fs.readFileSync(localFile))).toBe(true);
  }, 120_000);
});
