/**
 * Cluster mode's task objects (src/cluster/codec.ts) and the kernel tasks routed through a queue: here the
 * queue and the storage are in-process test doubles (defined below, nothing else uses them), so what is
 * tested is the engine side: which tasks go, that they come back bit-exact, and that a plan's output is the
 * same file byte for byte. tests/pipeline-cluster.test.ts does the same over Redis, SeaweedFS and worker
 * processes.
 */
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { createPointWriter } from '@vantage/las';
import { describeScene, generateScene } from '@vantage/scene';
import { UnrecoverableError } from '@vantage/queue';
import { BlobNotFoundError, type BlobStore } from '@vantage/storage';
import { Engine, applySettings, builtinRegistry } from '../src/index.ts';
import { ClusterKernels, KERNEL_JOB, decodeObject, encodeObject, pipelineWorker, type TaskRunner } from '../src/cluster/index.ts';

/** Test double of a BlobStore: a Map (no other test or module uses it). */
function memoryBlobs(): BlobStore & { objects: Map<string, Buffer>; puts: number } {
  const objects = new Map<string, Buffer>();
  const get = async (k: string) => { const b = objects.get(k); if (!b) throw new BlobNotFoundError(k, 'memory'); return Buffer.from(b); };
  return {
    url: 'memory://', kind: 'file', objects, puts: 0,
    get, async getRange(k, o, l) { return (await get(k)).subarray(o, o + l); },
    async put(k, body) { this.puts++; objects.set(k, Buffer.from(body)); },
    async putFile() { throw new Error('unused'); }, async getFile() { throw new Error('unused'); },
    async head(k) { const b = objects.get(k); return b ? { size: b.length } : null; },
    async *list(prefix) { for (const [key, b] of objects) if (key.startsWith(prefix)) yield { key, size: b.length }; },
    async delete(k) { objects.delete(k); },
    async deletePrefix(p) { let n = 0; for (const k of [...objects.keys()]) if (k.startsWith(p)) { objects.delete(k); n++; } return n; },
    async close() {},
  };
}

/** Test double of @vantage/queue's TaskQueue.run: calls the handler in this process, failing the first `failFirst` attempts. */
function directQueue(handlers: Record<string, (p: any, c: { attempt: number }) => Promise<unknown>>, failFirst = 0): TaskRunner & { jobs: number; failures: number } {
  return {
    jobs: 0, failures: 0,
    async run<R>(kind: string, payload: unknown, opts?: { attempts?: number }): Promise<R> {
      this.jobs++;
      let last: Error | null = null;
      for (let attempt = 1; attempt <= (opts?.attempts ?? 5); attempt++) {
        try {
          if (this.failures < failFirst) { this.failures++; throw new Error('worker lost'); }
          return (await handlers[kind](payload, { attempt })) as R;
        } catch (e) { last = e as Error; }
      }
      throw last!;
    },
  };
}

describe('task objects (codec)', () => {
  it('carries typed arrays bit-exact and scalars JSON cannot (NaN, ±Infinity, -0), nested', () => {
    const f = new Float32Array([1.5, NaN, -0, Infinity, 3.4028234663852886e38]);
    const nanBits = new Uint32Array([0x7fc00001]); // a NaN with a payload
    const v = {
      op: 'normals', args: { xyz: f, nCore: 2, k: 10, viewpoint: [0, -0, NaN], nanBits: new Float32Array(nanBits.buffer) },
      deep: [{ a: new BigInt64Array([-(2n ** 63n), 7n]), b: new Uint8Array([1, 2, 3]) }, null, 'text', true, -Infinity],
    };
    const back = decodeObject<typeof v>(encodeObject(v));
    expect(new Uint8Array(back.args.xyz.buffer)).toEqual(new Uint8Array(f.buffer));
    expect(back.args.xyz).toBeInstanceOf(Float32Array);
    expect(new Uint32Array(back.args.nanBits.buffer)[0]).toBe(0x7fc00001);
    expect(Object.is(back.args.viewpoint[1], -0)).toBe(true);
    expect(back.args.viewpoint[2]).toBeNaN();
    expect(back.deep[0]).toEqual(v.deep[0]);
    expect(back.deep.slice(1)).toEqual([null, 'text', true, -Infinity]);
    // Views into a larger buffer take only their own bytes.
    const big = new Float64Array(1000).map((_, i) => i);
    const sub = decodeObject<{ s: Float64Array }>(encodeObject({ s: big.subarray(10, 13) })).s;
    expect([...sub]).toEqual([10, 11, 12]);
    expect(sub.buffer.byteLength).toBe(24);
  });

  it('refuses what it cannot carry and what it did not make, naming the place', () => {
    expect(() => encodeObject({ a: { b: new Map() } })).toThrow('cannot encode $.a.b: a Map');
    expect(() => encodeObject({ x: 1n })).toThrow('cannot encode $.x: a bigint');
    expect(() => decodeObject(Buffer.from('not an object'), 'task t')).toThrow('task t: not a pipeline task object');
    const ok = encodeObject({ a: new Float32Array(100) });
    expect(() => decodeObject(ok.subarray(0, ok.length - 8), 'task t')).toThrow(/task t: array 0 \(Float32Array\[100\]\) runs past the end/);
  });
});

describe('kernel tasks through a queue (in-process doubles)', () => {
  const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-cluster-codec-'));
  const scene = path.join(tmp, 'scene.las');
  const registry = builtinRegistry();
  const plan = JSON.parse(fs.readFileSync(new URL('../../../pipelines/classify.json', import.meta.url), 'utf8'));
  const local = new Engine({ registry, threads: 2 });
  const blobs = memoryBlobs();
  const worker = pipelineWorker({ storage: blobs, threads: 1 });
  const queue = directQueue(worker.handlers, 2);
  // Tiles of this 120 k-point scene are 20 k points (the smallest tile): every whole tile goes.
  const remote = new ClusterKernels({ queue, storage: blobs, minTaskPoints: 15_000, slots: 3 });
  const clustered = new Engine({ registry, threads: 2, remote });

  beforeAll(async () => {
    const opts = { points: 120_000, seed: 11 };
    const sc = describeScene(opts);
    const w = await createPointWriter(scene, { pointFormat: sc.pointFormat, version: '1.4', scale: sc.scale, offset: sc.offset, crs: { ...sc.crs, source: 'wkt' } });
    for (const c of generateScene(opts)) await w.writeChunk(c);
    await w.close();
  });
  afterAll(async () => {
    await Promise.all([local.close(), clustered.close()]);
    await remote.close();
    await worker.close();
    fs.rmSync(tmp, { recursive: true, force: true });
  });

  const run = async (engine: Engine, out: string) => {
    const raw = applySettings(plan, [`read.path=${scene}`, `write.path=${out}`], 'classify.json', registry);
    return engine.start(raw).done;
  };

  it('pipelines/classify.json writes the same file byte for byte with its tiles run as queue jobs (two attempts failed and retried)', async () => {
    const a = path.join(tmp, 'local.las'), b = path.join(tmp, 'cluster.las');
    await run(local, a);
    const s = await run(clustered, b);
    // Both neighbourhood filters (SOR's knnMean, the objects' eigenScales) sent their larger tiles.
    expect(Object.keys(remote.stats.byWorker)).toHaveLength(1);
    expect(remote.stats.tasks).toBeGreaterThanOrEqual(4);
    expect(remote.stats.points).toBeGreaterThanOrEqual(4 * 15_000);
    expect(queue.jobs).toBe(remote.stats.tasks);
    expect(queue.failures).toBe(2);
    expect(s.results.outliers.tiles).toBeGreaterThanOrEqual(4);
    expect(fs.readFileSync(b).equals(fs.readFileSync(a))).toBe(true);
    // The task objects are removed once their result is back.
    await remote.close();
    expect([...blobs.objects.keys()]).toEqual([]);
  }, 120_000);

  it('normals with eigen-features and the voxel grid (named in `ops`) through the queue: the same files', async () => {
    const k = new ClusterKernels({ queue: directQueue(worker.handlers), storage: blobs, minTaskPoints: 10_000, ops: ['normals', 'voxel'] });
    const engine = new Engine({ registry, threads: 2, remote: k });
    try {
      for (const [id, filter] of [['normals', { type: 'filters.normals', options: { k: 12, features: true } }], ['voxel', { type: 'filters.voxel', options: { leaf: 2 } }]] as const) {
        const p = (out: string) => ({
          settings: { maxPackagePoints: 30_000 },
          nodes: [{ id: 'read', type: 'readers.las', options: { path: scene } }, { id, ...filter }, { id: 'write', type: 'writers.las', options: { path: out } }],
          connections: [{ from: 'read', to: id }, { from: id, to: 'write' }],
        });
        const a = path.join(tmp, `${id}-local.las`), b = path.join(tmp, `${id}-cluster.las`);
        const before = k.stats.tasks;
        await local.start(p(a)).done;
        await engine.start(p(b)).done;
        expect(k.stats.tasks - before, id).toBeGreaterThanOrEqual(3);
        expect(fs.readFileSync(b).equals(fs.readFileSync(a)), id).toBe(true);
      }
    } finally {
      await engine.close();
      await k.close();
    }
  }, 120_000);

  it('a task of an operation a worker does not run is refused by the worker, naming it', async () => {
    await expect(worker.handlers[KERNEL_JOB]({ v: 1, input: 'work/pipeline/x.in', output: 'work/pipeline/x.out', op: 'lazDecode', points: 1 }, { attempt: 1 }))
      .rejects.toThrow('op "lazDecode" is not one a worker runs');
    await expect(worker.handlers[KERNEL_JOB]({ v: 1, input: '../../etc/passwd', output: 'work/pipeline/x.out', op: 'knnMean', points: 1 }, { attempt: 1 }))
      .rejects.toThrow('input must be a key under work/pipeline/');
    // A task object whose arrays do not fit the operation is refused before a kernel reads them.
    await blobs.put('work/pipeline/s/2.in', encodeObject({ op: 'knnMean', args: { xyz: new Float32Array(9), nCore: 4, k: 2 } }));
    await expect(worker.handlers[KERNEL_JOB]({ v: 1, input: 'work/pipeline/s/2.in', output: 'work/pipeline/s/2.out', op: 'knnMean', points: 3 }, { attempt: 1 }))
      .rejects.toThrow('task work/pipeline/s/2.in (knnMean): args.nCore must be an integer from 0 to the 3 points of xyz');
    await blobs.put('work/pipeline/s/3.in', encodeObject({ op: 'normals', args: { xyz: new Float64Array(9), nCore: 1, k: 3 } }));
    await expect(worker.handlers[KERNEL_JOB]({ v: 1, input: 'work/pipeline/s/3.in', output: 'work/pipeline/s/3.out', op: 'normals', points: 3 }, { attempt: 1 }))
      .rejects.toThrow('args.xyz must be a Float32Array');
    await blobs.deletePrefix('work/pipeline/s/');
    // A task whose object its coordinator removed (a stopped run) fails at once: no retry can help.
    const gone = worker.handlers[KERNEL_JOB]({ v: 1, input: 'work/pipeline/s/1.in', output: 'work/pipeline/s/1.out', op: 'knnMean', points: 1 }, { attempt: 1 });
    await expect(gone).rejects.toThrow('task work/pipeline/s/1.in is gone (its run was stopped or its coordinator closed)');
    await expect(gone).rejects.toBeInstanceOf(UnrecoverableError);
  });
});
