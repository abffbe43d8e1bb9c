/**
 * The executing side of the work queue: a BullMQ Worker that runs each job with the handler of its kind
 * and gives the handler's result back (the job's return value, JSON: handlers with large results put them
 * in object storage and return a key).
 *
 * A worker killed mid-task (SIGKILL, a lost host) stops renewing its job's lock; once the lock has expired
 * (`LOCK_MS`) the stalled-job check of any other worker (every `STALLED_CHECK_MS`) puts the job back in the
 * queue, and another worker runs it from the start: a task is taken over at most LOCK_MS + STALLED_CHECK_MS
 * (15 s) after its worker died. The lock is renewed every LOCK_MS / 2 by this process's event loop, so the
 * handlers must keep it free: the ingest's tasks run in worker threads (packages/lod), never on the main
 * thread. 10 s rather than BullMQ's 30 s: a killed worker's task waits less, while a renewal would have to
 * be 5 s late (an event loop blocked 5 s) to be missed; a missed one only makes two workers run the same task,
 * whose outputs are the same (tasks are deterministic and write under their own keys).
 * A job whose worker dies MAX_STALLED times fails (a task that kills its worker must not kill them all).
 */
import os from 'node:os';
import { UnrecoverableError, Worker, type Job } from 'bullmq';
import type { Redis } from 'ioredis';
import { connectRedis } from './connection.ts';
import { DEFAULT_QUEUE, type JobData } from './queue.ts';

export const LOCK_MS = 10_000;
export const STALLED_CHECK_MS = 5_000;
export const MAX_STALLED = 3;

export interface HandlerContext {
  /** 1 for the first run, 2 for the first retry, … (a run taken over from a dead worker keeps its number). */
  attempt: number;
  /** The BullMQ job id (what the submitter's error messages do not show, but logs may). */
  jobId: string;
}

export type Handler = (payload: any, ctx: HandlerContext) => Promise<unknown>;

export interface QueueWorkerOptions {
  redis: string;
  name?: string;
  /** Jobs run at once by this process (default 1). */
  concurrency?: number;
  handlers: Record<string, Handler>;
  /** Called when a job fails an attempt (logging). */
  onFailed?: (label: string, attempt: number, error: Error) => void;
  /** Called when a job starts and when it ends (logging, tests). */
  onJob?: (e: { event: 'start' | 'done'; kind: string; label: string; jobId: string; attempt: number; ms?: number }) => void;
}

export interface QueueWorker {
  /** Stops taking jobs; waits for the running ones to finish. */
  close(): Promise<void>;
}

/** Who ran a task, for error messages: the host and the process. */
export const workerName = (): string => `worker ${os.hostname()} pid ${process.pid}`;

export async function startQueueWorker(o: QueueWorkerOptions): Promise<QueueWorker> {
  const name = o.name ?? DEFAULT_QUEUE;
  const concurrency = Math.max(1, Math.floor(o.concurrency ?? 1));
  const conn: Redis = await connectRedis(o.redis, { blocking: true, name: `vantage-worker-${os.hostname()}-${process.pid}` });
  const processor = async (job: Job<JobData>): Promise<unknown> => {
    const label = job.data?.label ?? job.name;
    const attempt = job.attemptsMade + 1;
    const handler = Object.hasOwn(o.handlers, job.name) ? o.handlers[job.name] : undefined;
    if (!handler) {
      throw new UnrecoverableError(`${label}: ${workerName()} has no handler for tasks of kind "${job.name}" (it knows ${Object.keys(o.handlers).join(', ') || 'none'})`);
    }
    const t0 = performance.now();
    o.onJob?.({ event: 'start', kind: job.name, label, jobId: job.id!, attempt });
    try {
      const r = await handler(job.data.payload, { attempt, jobId: job.id! });
      o.onJob?.({ event: 'done', kind: job.name, label, jobId: job.id!, attempt, ms: performance.now() - t0 });
      return r ?? null;
    } catch (e) {
      const err = e as Error;
      const msg = `${label} on ${workerName()}, attempt ${attempt}: ${err?.message ?? String(e)}`;
      o.onFailed?.(label, attempt, err);
      throw e instanceof UnrecoverableError ? new UnrecoverableError(msg) : new Error(msg);
    }
  };
  const worker = new Worker<JobData>(name, processor, {
    connection: conn, concurrency, lockDuration: LOCK_MS, stalledInterval: STALLED_CHECK_MS, maxStalledCount: MAX_STALLED,
    // The worker's identity in CLIENT LIST (TaskQueue.workers() counts them).
    name: `${os.hostname()}-${process.pid}`,
  });
  worker.on('error', () => undefined);
  await worker.waitUntilReady();
  return {
    close: async () => {
      await worker.close();
      conn.disconnect();
    },
  };
}

export { UnrecoverableError };
