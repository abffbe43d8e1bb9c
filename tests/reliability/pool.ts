/**
 * The worker threads of the fuzz campaign: a fixed number of case workers, each running one case at a time
 * under a timeout. A case over its time is given a second chance in a fresh worker with a longer timeout (a
 * busy machine must not be reported as a hang); over that too, it is a hang. A worker that dies during a
 * case (uncaught exception, out of memory, process.exit) makes that case a crash; it is replaced. A case that
 * takes longer than the timeout in the fresh worker too is a hang (its time is measured up to the longer one).
 */
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { Worker } from 'node:worker_threads';
import type { CaseReply, CaseRequest } from './case-worker.ts';
import type { Verdict } from './verdict.ts';

export interface PoolOptions {
  workers?: number;
  /** Per-case timeout (ms); default 5000. */
  timeoutMs?: number;
  /** The second chance (ms); default 30000. */
  retryTimeoutMs?: number;
  /** V8 old-space limit of each worker (MiB); default 512. */
  maxOldMb?: number;
}

export interface CaseResult {
  verdict: Verdict; parts: Record<string, Verdict>; ms: number; slow: boolean;
  /** The worker's heap + external after the case (bytes), when it answered. */
  memory?: number;
  /** How much that grew during the case. */
  grew?: number;
}

type Req = CaseRequest extends infer R ? (R extends { id: number } ? Omit<R, 'id'> : never) : never;

interface Job { req: Req; retry: boolean; resolve: (r: CaseResult) => void }

interface Slot {
  worker: Worker;
  ready: boolean;
  job?: Job & { id: number; timer: NodeJS.Timeout; t0: number };
}

const tmpRoot = (): string => (fs.existsSync('/dev/shm') ? '/dev/shm' : os.tmpdir());

export class CasePool {
  readonly dir = fs.mkdtempSync(path.join(tmpRoot(), 'vantage-fuzz-'));
  private slots: Slot[] = [];
  private queue: Job[] = [];
  private nextId = 1;
  private generation = 0;
  private closed = false;
  private readonly sampler: NodeJS.Timeout;
  /** Peak RSS of this process (the campaign and its worker threads), bytes. */
  peakRss = 0;
  /** Peak heap + external of one worker isolate after a case, bytes. */
  peakWorkerMemory = 0;
  restarts = 0;
  private readonly timeoutMs: number;
  private readonly retryTimeoutMs: number;
  private readonly maxOldMb: number;

  constructor(opts: PoolOptions = {}) {
    this.timeoutMs = opts.timeoutMs ?? 5_000;
    this.retryTimeoutMs = opts.retryTimeoutMs ?? 30_000;
    this.maxOldMb = opts.maxOldMb ?? 512;
    for (let i = 0; i < (opts.workers ?? 2); i++) this.slots.push(this.spawn());
    this.sampler = setInterval(() => { this.peakRss = Math.max(this.peakRss, process.memoryUsage.rss()); }, 100);
    this.sampler.unref();
  }

  private spawn(): Slot {
    const worker = new Worker(new URL('./case-worker.mjs', import.meta.url), {
      workerData: { dir: path.join(this.dir, `w${this.generation++}`) },
      resourceLimits: { maxOldGenerationSizeMb: this.maxOldMb },
      execArgv: [],
    });
    const slot: Slot = { worker, ready: false };
    worker.on('message', (m: CaseReply | { ready: true }) => {
      if ('ready' in m) { slot.ready = true; this.pump(); return; }
      const job = slot.job;
      if (!job || job.id !== m.id) return;
      clearTimeout(job.timer);
      slot.job = undefined;
      this.peakWorkerMemory = Math.max(this.peakWorkerMemory, m.memory);
      // Over the timeout a second time, alone in a fresh worker: slow for real, a hang by this campaign's rule.
      const verdict = job.retry && m.ms > this.timeoutMs
        ? { outcome: 'hang' as const, detail: `took ${m.ms.toFixed(0)} ms in a fresh worker (timeout ${this.timeoutMs} ms; first try timed out); it would have said: ${m.verdict.outcome} ${m.verdict.detail}`.slice(0, 400) }
        : m.verdict;
      job.resolve({ verdict, parts: m.parts, ms: m.ms, slow: job.retry, memory: m.memory, grew: m.grew });
      this.pump();
    });
    const died = (why: string) => {
      if (this.closed || !this.slots.includes(slot)) return;
      const job = slot.job;
      slot.job = undefined;
      if (job) clearTimeout(job.timer);
      this.replace(slot);
      if (job) job.resolve({ verdict: { outcome: 'crash', detail: `worker died: ${why}`.slice(0, 400) }, parts: {}, ms: performance.now() - job.t0, slow: false });
      this.pump();
    };
    worker.on('error', (e) => died(`${e.name}: ${e.message}`));
    worker.on('exit', (code) => died(`exit code ${code}`));
    return slot;
  }

  private replace(slot: Slot): void {
    const i = this.slots.indexOf(slot);
    if (i < 0) return;
    this.restarts++;
    slot.worker.removeAllListeners('exit');
    slot.worker.removeAllListeners('error');
    slot.worker.on('error', () => undefined);
    void slot.worker.terminate();
    this.slots[i] = this.spawn();
  }

  run(req: Req): Promise<CaseResult> {
    return new Promise((resolve) => {
      this.queue.push({ req, retry: false, resolve });
      this.pump();
    });
  }

  /** Cases queued or running. */
  get pending(): number {
    return this.queue.length + this.slots.filter((s) => s.job).length;
  }

  private pump(): void {
    for (const slot of this.slots) {
      if (!slot.ready || slot.job || !this.queue.length) continue;
      const job = this.queue.shift()!;
      const id = this.nextId++;
      const t0 = performance.now();
      const timer = setTimeout(() => this.timedOut(slot), job.retry ? this.retryTimeoutMs : this.timeoutMs);
      slot.job = { ...job, id, timer, t0 };
      slot.worker.postMessage({ ...job.req, id });
    }
  }

  private timedOut(slot: Slot): void {
    const job = slot.job;
    if (!job) return;
    slot.job = undefined;
    this.replace(slot);
    if (job.retry) {
      job.resolve({ verdict: { outcome: 'hang', detail: `no answer within ${this.timeoutMs} ms, nor within ${this.retryTimeoutMs} ms in a fresh worker` }, parts: {}, ms: performance.now() - job.t0, slow: true });
    } else {
      this.queue.unshift({ req: job.req, retry: true, resolve: job.resolve });
    }
    this.pump();
  }

  async close(): Promise<void> {
    this.closed = true;
    clearInterval(this.sampler);
    await Promise.all(this.slots.map((s) => s.worker.terminate()));
    fs.rmSync(this.dir, { recursive: true, force: true });
  }
}
