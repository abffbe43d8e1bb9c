/**
 * The submitting side of the work queue: `run(kind, payload)` adds a BullMQ job and resolves with what the
 * worker's handler returned (rejects with the last attempt's error). One QueueEvents stream per TaskQueue
 * carries every job's completion; jobs get their ids here, registered before the add, so a completion that
 * arrives before the add's own reply is not missed. Events can still be lost (the stream is trimmed to
 * `EVENTS_MAX_LEN`, a QueueEvents reconnect skips what came meanwhile), so jobs waited on for long are
 * also looked up now and then (`sweep`).
 */
import crypto from 'node:crypto';
import { Queue, QueueEvents } from 'bullmq';
import type { Redis } from 'ioredis';
import { connectRedis } from './connection.ts';

export const DEFAULT_QUEUE = 'vantage';
/** The events stream's length: at ~5 events a job, room for ~40 k jobs in flight before the oldest go. */
const EVENTS_MAX_LEN = 200_000;
/** A job waited on this long without an event is looked up in Redis (one HGET-like call per such job). */
const SWEEP_AFTER_MS = 5_000;

export interface RunOptions {
  /** Attempts in all (first run and retries), default 5. */
  attempts?: number;
  /** First retry's delay; each next one doubles it (BullMQ's exponential backoff). Default 1000 ms. */
  backoffMs?: number;
  /** What the task is, for error messages (default: the kind). */
  label?: string;
  /**
   * Aborting takes the job out of the queue if no worker has it yet (the run rejects at once); a job already
   * running cannot be taken back: the run settles when it ends, so the caller knows nothing writes for it after.
   */
  signal?: AbortSignal;
}

/** What a job carries: the handler's payload and how to name the task in errors. */
export interface JobData {
  payload: unknown;
  label: string;
}

interface Waiter {
  resolve(v: unknown): void;
  reject(e: Error): void;
  since: number;
  label: string;
  attempts: number;
}

export class TaskQueue {
  private readonly waiting = new Map<string, Waiter>();
  private readonly prefix = crypto.randomBytes(6).toString('hex');
  private seq = 0;
  private sweeper: NodeJS.Timeout;
  private sweeping = false;
  private closed = false;

  private constructor(readonly name: string, private readonly queue: Queue, private readonly events: QueueEvents, private readonly conns: Redis[]) {
    events.on('completed', ({ jobId, returnvalue }) => this.settle(jobId, undefined, returnvalue));
    events.on('failed', ({ jobId, failedReason }) => this.settle(jobId, failedReason ?? 'failed'));
    this.sweeper = setInterval(() => void this.sweep(), SWEEP_AFTER_MS);
    this.sweeper.unref();
  }

  static async open(redisUrl: string, name = DEFAULT_QUEUE): Promise<TaskQueue> {
    const conn = await connectRedis(redisUrl, { blocking: false, name: `vantage-queue-${name}` });
    const evConn = await connectRedis(redisUrl, { blocking: true, name: `vantage-events-${name}` }).catch(async (e) => {
      conn.disconnect();
      throw e;
    });
    const queue = new Queue(name, { connection: conn, streams: { events: { maxLen: EVENTS_MAX_LEN } } });
    const events = new QueueEvents(name, { connection: evConn });
    queue.on('error', () => undefined);
    events.on('error', () => undefined);
    await events.waitUntilReady();
    return new TaskQueue(name, queue, events, [conn, evConn]);
  }

  /** Workers connected to this queue now (BullMQ names their connections). */
  workers(): Promise<number> {
    return this.queue.getWorkersCount();
  }

  run<R>(kind: string, payload: unknown, opts: RunOptions = {}): Promise<R> {
    if (this.closed) return Promise.reject(new Error(`task queue "${this.name}" is closed`));
    const attempts = Math.max(1, Math.floor(opts.attempts ?? 5));
    const label = opts.label ?? kind;
    const jobId = `${this.prefix}-${++this.seq}`;
    return new Promise<R>((resolve, reject) => {
      this.waiting.set(jobId, { resolve: resolve as (v: unknown) => void, reject, since: Date.now(), label, attempts });
      const data: JobData = { payload, label };
      this.queue.add(kind, data, {
        jobId, attempts, backoff: { type: 'exponential', delay: opts.backoffMs ?? 1000 },
        // Results are read from the completion event; the job's hash stays a while for `sweep`.
        removeOnComplete: { age: 3600 }, removeOnFail: { age: 24 * 3600 },
      }).then(() => {
        opts.signal?.addEventListener('abort', () => void this.cancel(jobId), { once: true });
        if (opts.signal?.aborted) void this.cancel(jobId);
      }, (e: Error) => this.settle(jobId, `could not be queued: ${e.message}`));
    });
  }

  /** Removes a job that no worker holds (BullMQ refuses to remove a locked, running one: it is waited for). */
  private async cancel(jobId: string): Promise<void> {
    if (!this.waiting.has(jobId)) return;
    try {
      const job = await this.queue.getJob(jobId);
      if (job && (await job.getState()) === 'active') return;
      await job?.remove();
      this.settle(jobId, 'cancelled before a worker took it');
    } catch {
      /* taken by a worker meanwhile: it settles when that worker is done */
    }
  }

  private settle(jobId: string, failure: string | undefined, value?: unknown): void {
    const w = this.waiting.get(jobId);
    if (!w) return;
    this.waiting.delete(jobId);
    if (failure === undefined) w.resolve(value);
    else w.reject(new Error(`${w.label} failed (${w.attempts} attempt${w.attempts > 1 ? 's' : ''}): ${failure}`));
  }

  /** Jobs without an event for a while, looked up: finished ones settle (their event was lost). */
  private async sweep(): Promise<void> {
    if (this.sweeping || this.closed) return;
    this.sweeping = true;
    try {
      const now = Date.now();
      const old = [...this.waiting].filter(([, w]) => now - w.since > SWEEP_AFTER_MS).slice(0, 500);
      for (const [id, w] of old) {
        const job = await this.queue.getJob(id);
        if (!job) {
          // Added (its add resolved) and gone: removed by someone, not waited on by anyone.
          if (this.waiting.has(id) && now - w.since > 60_000) this.settle(id, 'the job disappeared from Redis (removed or the Redis data was lost)');
          continue;
        }
        const state = await job.getState();
        if (state === 'completed') this.settle(id, undefined, job.returnvalue);
        else if (state === 'failed') this.settle(id, job.failedReason || 'failed');
      }
    } catch {
      /* Redis unreachable for now: the next sweep tries again */
    } finally {
      this.sweeping = false;
    }
  }

  async close(): Promise<void> {
    if (this.closed) return;
    this.closed = true;
    clearInterval(this.sweeper);
    for (const id of [...this.waiting.keys()]) this.settle(id, `task queue "${this.name}" was closed while waiting`);
    await this.events.close().catch(() => undefined);
    await this.queue.close().catch(() => undefined);
    for (const c of this.conns) c.disconnect();
  }
}
