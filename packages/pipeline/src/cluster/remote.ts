/**
 * Coordinator side of cluster mode: kernel tasks of the engine (kernel-ops.ts) as queue jobs. A task's
 * arguments are written as one object to the shared storage (codec.ts), the job carries its key, a
 * `vantage worker` on any host runs the same operation on its own kernel threads (handlers.ts) and writes
 * the result object, which comes back here. The nodes, their tiles and the order in which results are used
 * stay in this process, and a kernel is a pure function of its arguments: the outputs are those of a
 * single-host run byte for byte, whatever the number of workers or which of them ran (or re-ran) a task.
 *
 * Only coarse tasks go: a job costs two object writes, two reads and a queue round trip (measured in
 * docs/benchmarks.md "Cluster pipeline"), so tasks under `minTaskPoints` (the k-NN pilot, the second pass
 * over unsure points, small packages) run on the local threads as before.
 */
import crypto from 'node:crypto';
import os from 'node:os';
import type { BlobStore } from '@vantage/storage';
import type { KernelOp, KernelResult, KernelTask } from '../kernel-ops.ts';
import type { RemoteKernels } from '../resources.ts';
import { decodeObject, encodeObject } from './codec.ts';

/** The queue job kind of a kernel task (the handler `pipelineHandlers` registers). */
export const KERNEL_JOB = 'pipeline.kernel';

/** Where task objects live in the storage: one folder per coordinator session, removed when it closes. */
export const TASK_PREFIX = 'work/pipeline/';

/**
 * Operations that may run on another host: pure functions of typed arrays and scalars (no file paths, no
 * shared memory). lazDecode reads a local file; m3c2 and changeEpoch work on SharedArrayBuffers of whole
 * epochs (each task would carry both epochs); lasEncode / lazCompress are per LAZ chunk (≤ 50 k points).
 */
export const REMOTE_OPS: readonly KernelOp[] = ['knnMean', 'radiusCount', 'normals', 'eigenScales', 'voxel', 'c2c'];

/**
 * What goes by default: the tiles of the neighbourhood filters and of filters.c2c, which keep several in
 * flight. filters.voxel awaits each package's task before the next (its sums are accumulated in stream
 * order), so more workers cannot speed it up and each package would pay a round trip on top of its
 * ~200 ms of kernel (256 k points; `ops` can still name it, to take its CPU off the coordinating host).
 */
export const DEFAULT_REMOTE_OPS: readonly KernelOp[] = ['knnMean', 'radiusCount', 'normals', 'eigenScales', 'c2c'];

/** The part of @vantage/queue's TaskQueue this side uses. */
export interface TaskRunner {
  run<R>(kind: string, payload: unknown, opts?: { attempts?: number; backoffMs?: number; label?: string }): Promise<R>;
}

/** A job's payload: where its arguments are and where its result goes. */
export interface KernelJob { v: 1; input: string; output: string; op: KernelOp; points: number }
/** What the worker answers (the result itself is the object at `output`). */
export interface KernelJobReply { output: string; bytes: number; kernelMs: number; host: string; pid: number }

export interface ClusterKernelOptions {
  queue: TaskRunner;
  storage: BlobStore;
  /**
   * Smallest task (points in its xyz / query + reference) sent to the cluster. Default 20 k, the smallest
   * whole tile of the neighbourhood filters (their tiles are n / 16 points, 20 k–250 k, plus halo): whole
   * tiles go, the pilot (~8 k points) and the second passes over a tile's unsure points stay here. A task
   * costs ~4 storage requests and a queue round trip (~40 ms here, docs/benchmarks.md "Cluster pipeline"),
   * a 20 k-point k-NN tile ~30 ms of kernel: small streams gain nothing from a cluster, large ones have
   * large tiles (250 k points from 4 M).
   */
  minTaskPoints?: number;
  /** Tasks in flight at most (each holds its arguments in memory until its result is back). Default 8. */
  slots?: number;
  /** Default DEFAULT_REMOTE_OPS; any of REMOTE_OPS. */
  ops?: readonly KernelOp[];
  /** Queue attempts per task (default 5) and first backoff (ms). */
  attempts?: number;
  backoffMs?: number;
}

/** Per-task timings, summed (for the benchmark and `stats()`). */
export interface ClusterKernelStats {
  tasks: number;
  points: number;
  bytesOut: number;
  bytesIn: number;
  /** Writing arguments, the job from enqueue to the worker's answer, reading the result (ms, summed). */
  putMs: number;
  jobMs: number;
  getMs: number;
  /** The kernel's own time on the workers (ms, summed): jobMs minus this is queue + worker I/O overhead. */
  kernelMs: number;
  /** Tasks per worker (host/pid). */
  byWorker: Record<string, number>;
}

export class ClusterKernels implements RemoteKernels {
  readonly slots: number;
  private readonly minPoints: number;
  private readonly ops: Set<KernelOp>;
  private readonly session = `${TASK_PREFIX}${os.hostname().replace(/[^A-Za-z0-9_-]/g, '_')}-${process.pid}-${crypto.randomUUID()}/`;
  private next = 0;
  private inflight = 0;
  private waiting: (() => void)[] = [];
  private cleanups = new Set<Promise<unknown>>();
  private closed = false;
  readonly stats: ClusterKernelStats = { tasks: 0, points: 0, bytesOut: 0, bytesIn: 0, putMs: 0, jobMs: 0, getMs: 0, kernelMs: 0, byWorker: {} };

  constructor(private readonly o: ClusterKernelOptions) {
    this.slots = Math.max(1, o.slots ?? 8);
    this.minPoints = o.minTaskPoints ?? 20_000;
    this.ops = new Set(o.ops ?? DEFAULT_REMOTE_OPS);
    for (const op of this.ops) if (!REMOTE_OPS.includes(op)) throw new Error(`kernel operation "${op}" cannot run on a worker (it can: ${REMOTE_OPS.join(', ')})`);
  }

  accepts(task: KernelTask): boolean {
    return !this.closed && this.ops.has(task.op) && taskPoints(task) >= this.minPoints;
  }

  async run<O extends KernelOp>(task: KernelTask<O>): Promise<KernelResult<O>> {
    if (this.closed) throw new Error('the cluster kernels are closed');
    while (this.inflight >= this.slots) await new Promise<void>((r) => this.waiting.push(r));
    this.inflight++;
    const id = this.next++;
    const job: KernelJob = { v: 1, input: `${this.session}${id}.in`, output: `${this.session}${id}.out`, op: task.op, points: taskPoints(task) };
    try {
      const t0 = performance.now();
      const body = encodeObject({ op: task.op, args: task.args });
      await this.o.storage.put(job.input, body);
      const t1 = performance.now();
      // The label names the task in the workers' logs and in the error after the last attempt.
      const label = `pipeline ${task.op} task ${id} (${job.points} points)`;
      const reply = await this.o.queue.run<KernelJobReply>(KERNEL_JOB, job, { attempts: this.o.attempts ?? 5, backoffMs: this.o.backoffMs ?? 1000, label });
      const t2 = performance.now();
      const bytes = await this.o.storage.get(reply.output);
      const result = decodeObject<KernelResult<O>>(bytes, `result of ${task.op} task ${id}`);
      const s = this.stats;
      s.tasks++; s.points += job.points; s.bytesOut += body.length; s.bytesIn += bytes.length;
      s.putMs += t1 - t0; s.jobMs += t2 - t1; s.getMs += performance.now() - t2; s.kernelMs += reply.kernelMs;
      const w = `${reply.host}/${reply.pid}`;
      s.byWorker[w] = (s.byWorker[w] ?? 0) + 1;
      return result;
    } finally {
      this.inflight--;
      this.waiting.shift()?.();
      // Off the result's path: the objects are this session's own, nobody else reads them.
      const c = Promise.allSettled([this.o.storage.delete(job.input), this.o.storage.delete(job.output)]);
      this.cleanups.add(c);
      void c.finally(() => this.cleanups.delete(c));
    }
  }

  /** Waits for the deletions and removes whatever this session left (tasks of a stopped run). */
  async close(): Promise<void> {
    this.closed = true;
    await Promise.allSettled([...this.cleanups]);
    await this.o.storage.deletePrefix(this.session).catch(() => undefined);
  }
}

/** The points a task carries (what its cost and its transfer grow with). */
export function taskPoints(task: KernelTask): number {
  const a = task.args as { xyz?: ArrayLike<number>; reference?: ArrayLike<number>; query?: ArrayLike<number> };
  if (a.xyz) return a.xyz.length / 3;
  return ((a.reference?.length ?? 0) + (a.query?.length ?? 0)) / 3;
}
