import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { startRedis, type RunningService } from '@vantage/cluster';
import { LOCK_MS, STALLED_CHECK_MS, TaskQueue, UnrecoverableError, startQueueWorker, type QueueWorker } from '../src/index.ts';
import { spawnWorkerChild } from './helpers.ts';

const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-queue-'));
let redis: RunningService;
const closers: (() => Promise<void>)[] = [];

beforeAll(async () => {
  redis = await startRedis({ dir: path.join(tmp, 'redis') });
});

afterAll(async () => {
  for (const c of closers.reverse()) await c().catch(() => undefined);
  await redis?.stop();
  fs.rmSync(tmp, { recursive: true, force: true });
});

let queues = 0;
async function open(): Promise<{ q: TaskQueue; name: string }> {
  const name = `t${++queues}`;
  const q = await TaskQueue.open(redis.url, name);
  closers.push(() => q.close());
  return { q, name };
}
async function worker(o: Parameters<typeof startQueueWorker>[0]): Promise<QueueWorker> {
  const w = await startQueueWorker(o);
  closers.push(() => w.close());
  return w;
}

describe('TaskQueue and startQueueWorker on Redis', () => {
  it('gives each submitter the result of its own task', async () => {
    const { q, name } = await open();
    await worker({ redis: redis.url, name, concurrency: 4, handlers: { square: async (p: { n: number }) => ({ n: p.n, sq: p.n * p.n }) } });
    const results = await Promise.all(Array.from({ length: 50 }, (_, n) => q.run<{ n: number; sq: number }>('square', { n })));
    expect(results).toEqual(Array.from({ length: 50 }, (_, n) => ({ n, sq: n * n })));
    expect(await q.workers()).toBe(1);
  });

  it('retries a failing task with exponential backoff and gives the result of the attempt that worked', async () => {
    const { q, name } = await open();
    const times: number[] = [];
    await worker({
      redis: redis.url, name,
      handlers: {
        flaky: async (_p, ctx) => {
          times.push(Date.now());
          if (ctx.attempt < 3) throw new Error(`transient failure ${ctx.attempt}`);
          return { attempt: ctx.attempt };
        },
      },
    });
    expect(await q.run('flaky', {}, { attempts: 5, backoffMs: 200 })).toEqual({ attempt: 3 });
    expect(times.length).toBe(3);
    // 200 ms, then 400 ms (BullMQ's delayed jobs are promoted with some slack, never early).
    expect(times[1] - times[0]).toBeGreaterThanOrEqual(190);
    expect(times[2] - times[1]).toBeGreaterThanOrEqual(390);
  });

  it('rejects after the last attempt with an error naming the task, the worker host and the cause', async () => {
    const { q, name } = await open();
    await worker({ redis: redis.url, name, handlers: { broken: async () => { throw new Error('disk full'); } } });
    const err = await q.run('broken', {}, { attempts: 2, backoffMs: 50, label: 'chunk r0123 of ingest x' }).catch((e: Error) => e);
    expect(err).toBeInstanceOf(Error);
    const m = (err as Error).message;
    expect(m).toContain('chunk r0123 of ingest x');
    expect(m).toContain(os.hostname());
    expect(m).toContain('disk full');
    expect(m).toContain('2 attempts');
  });

  it('does not retry an unrecoverable error, nor a task no worker has a handler for', async () => {
    const { q, name } = await open();
    let runs = 0;
    await worker({ redis: redis.url, name, handlers: { bad: async () => { runs++; throw new UnrecoverableError('input file is corrupt'); } } });
    await expect(q.run('bad', {}, { attempts: 5, backoffMs: 50 })).rejects.toThrow(/input file is corrupt/);
    expect(runs).toBe(1);
    await expect(q.run('nosuch', {}, { attempts: 5, backoffMs: 50 })).rejects.toThrow(/no handler for tasks of kind "nosuch"/);
  });

  it('refuses a bad --redis URL, and an unreachable Redis, with a clear error', async () => {
    await expect(TaskQueue.open('http://127.0.0.1:1')).rejects.toThrow(/--redis "http:\/\/127.0.0.1:1": the scheme must be redis:\/\//);
    await expect(TaskQueue.open('not a url')).rejects.toThrow(/--redis "not a url" is not a URL/);
    await expect(TaskQueue.open('redis://127.0.0.1:1')).rejects.toThrow(/cannot reach Redis/);
  });

  it('gives the task of a SIGKILLed worker to another worker', async () => {
    const { q, name } = await open();
    const doomed = spawnWorkerChild(redis.url, name, 'hang');
    closers.push(async () => { doomed.child.kill('SIGKILL'); });
    await doomed.started;
    const t0 = Date.now();
    const result = q.run<{ echo: unknown; pid: number }>('echo', { x: 1 }, { attempts: 1 });
    await doomed.running;
    doomed.child.kill('SIGKILL');
    const tKill = Date.now();
    const survivor = spawnWorkerChild(redis.url, name, 'echo');
    closers.push(async () => { survivor.child.kill('SIGKILL'); });
    const r = await result;
    expect(r.echo).toEqual({ x: 1 });
    expect(r.pid).toBe(survivor.child.pid);
    // Taken over once the dead worker's lock expired and a stalled check ran (attempts: 1, so not a retry).
    expect(Date.now() - tKill).toBeLessThan(LOCK_MS + STALLED_CHECK_MS + 5_000);
    expect(Date.now() - t0).toBeGreaterThan(0);
  }, 40_000);
});
