/**
 * Worker side of cluster mode: the queue handlers a `vantage worker` registers for pipeline packages. A
 * kernel job (remote.ts) names an object of arguments in the shared storage; the handler runs that
 * operation on this process's own kernel threads (the same kernel-worker.ts and WASM as a local run) and
 * writes the result object. A retried job (its worker died, or the write failed) writes the same bytes to
 * the same key, so a task run twice is harmless.
 */
import os from 'node:os';
import { UnrecoverableError } from '@vantage/queue';
import { BlobNotFoundError, type BlobStore } from '@vantage/storage';
import { transferablesOf, type KernelOp, type KernelTask } from '../kernel-ops.ts';
import { KernelPool } from '../pool.ts';
import { decodeObject, encodeObject } from './codec.ts';
import { KERNEL_JOB, REMOTE_OPS, TASK_PREFIX, type KernelJob, type KernelJobReply } from './remote.ts';

export type QueueHandler = (payload: any, ctx: { attempt: number }) => Promise<unknown>;

export interface PipelineWorkerContext {
  /** The shared storage: a BlobStore, or its URL (`s3://…`, a folder) for @vantage/storage openBlobStore. */
  storage: BlobStore | string;
  /** Kernel threads of this worker (default: one per CPU). Jobs beyond it wait for a thread. */
  threads?: number;
}

export interface PipelineWorker {
  handlers: Record<string, QueueHandler>;
  /** Stops the kernel threads and closes a storage this opened. */
  close(): Promise<void>;
}

/** The handlers and what they hold (kernel threads, started on the first job; the storage). */
export function pipelineWorker(ctx: PipelineWorkerContext): PipelineWorker {
  let pool: KernelPool | null = null;
  let storage: Promise<BlobStore> | null = null;
  const own = typeof ctx.storage === 'string';
  const store = () => (storage ??= typeof ctx.storage === 'string'
    ? import('@vantage/storage').then((m) => m.openBlobStore(ctx.storage as string))
    : Promise.resolve(ctx.storage));
  const kernel: QueueHandler = async (payload: KernelJob) => {
    checkJob(payload);
    const blobs = await store();
    let bytes: Buffer;
    try {
      bytes = await blobs.get(payload.input);
    } catch (e) {
      // Its coordinator removed it (the run was stopped, or it closed): no retry can bring it back.
      if (e instanceof BlobNotFoundError) throw new UnrecoverableError(`task ${payload.input} is gone (its run was stopped or its coordinator closed)`);
      throw e;
    }
    const input = decodeObject<{ op: KernelOp; args: KernelTask['args'] }>(bytes, `task ${payload.input}`);
    if (input.op !== payload.op) throw new Error(`task ${payload.input} holds a ${input.op} task, the job says ${payload.op}`);
    checkArgs(input.op, input.args as unknown as Record<string, unknown>, payload.input);
    pool ??= new KernelPool(Math.max(1, ctx.threads ?? (os.availableParallelism?.() ?? os.cpus().length)));
    const t0 = performance.now();
    const result = await pool.run({ op: input.op, args: input.args, transfer: transferablesOf(input.args) } as KernelTask);
    const kernelMs = performance.now() - t0;
    const body = encodeObject(result);
    await blobs.put(payload.output, body);
    return { output: payload.output, bytes: body.length, kernelMs, host: os.hostname(), pid: process.pid } satisfies KernelJobReply;
  };
  return {
    handlers: { [KERNEL_JOB]: kernel },
    async close() {
      const p = pool;
      pool = null;
      await p?.close();
      if (own && storage) await (await storage).close();
    },
  };
}

/** `vantage worker`'s pipeline handlers (see pipelineWorker; its threads do not keep the process alive). */
export function pipelineHandlers(ctx: PipelineWorkerContext): Record<string, QueueHandler> {
  return pipelineWorker(ctx).handlers;
}

/** A job's payload comes from Redis: refuse anything but this coordinator's own kind of job, by field. */
function checkJob(p: KernelJob): void {
  if (!p || typeof p !== 'object') throw new Error(`${KERNEL_JOB} job: payload must be an object`);
  if (p.v !== 1) throw new Error(`${KERNEL_JOB} job: unknown version ${JSON.stringify(p.v)} (this worker knows 1)`);
  for (const k of ['input', 'output'] as const) {
    if (typeof p[k] !== 'string' || !p[k].startsWith(TASK_PREFIX) || p[k].includes('..')) throw new Error(`${KERNEL_JOB} job: ${k} must be a key under ${TASK_PREFIX}`);
  }
  if (!REMOTE_OPS.includes(p.op)) throw new Error(`${KERNEL_JOB} job: op "${String(p.op)}" is not one a worker runs (${REMOTE_OPS.join(', ')})`);
}

/**
 * The arguments' shapes, before a kernel reads them: what a wrong task object (another version's, a damaged
 * one) gets instead of a kernel reading past its arrays. The kernels check their scalars themselves.
 */
function checkArgs(op: KernelOp, a: Record<string, unknown>, where: string): void {
  const bad = (field: string, problem: string): never => { throw new Error(`task ${where} (${op}): args.${field} ${problem}`); };
  const coords = (field: string, Ctor: typeof Float32Array | typeof Float64Array): number => {
    const v = a[field];
    if (!(v instanceof Ctor)) bad(field, `must be a ${Ctor.name}`);
    if ((v as Float32Array).length % 3) bad(field, `must hold x, y, z triples (length ${(v as Float32Array).length})`);
    return (v as Float32Array).length / 3;
  };
  if (op === 'c2c') {
    coords('reference', Float64Array);
    coords('query', Float64Array);
    return;
  }
  const n = coords('xyz', Float32Array);
  if (op === 'voxel') return;
  const nCore = a.nCore;
  if (typeof nCore !== 'number' || !Number.isInteger(nCore) || nCore < 0 || nCore > n) bad('nCore', `must be an integer from 0 to the ${n} points of xyz`);
}
