import fs from 'node:fs';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import v8 from 'node:v8';
import { Worker, type WorkerOptions } from 'node:worker_threads';

const here = path.dirname(fileURLToPath(import.meta.url));
const SOURCE_DIRS = ['.', '../../las/src', '../../laz-encode/src', '../../codec/src'].map((d) => path.join(here, d));

/**
 * Entry file of a worker: the bundle from scripts/build.mjs when it is newer than every
 * source it contains, else a small .mjs that loads the TypeScript through tsx (slower to start).
 */
export function workerEntry(name: 'worker'): URL {
  const bundle = path.join(here, '../dist', `${name}.mjs`);
  try {
    const built = fs.statSync(bundle).mtimeMs;
    const fresh = SOURCE_DIRS.every((d) => fs.readdirSync(d).every((f) => fs.statSync(path.join(d, f)).mtimeMs <= built));
    if (fresh) return new URL(`../dist/${name}.mjs`, import.meta.url);
  } catch {
    // no bundle: fall through to the TypeScript entry
  }
  return new URL('./worker-entry.mjs', import.meta.url);
}

/**
 * A worker thread for hot typed-array loops. With every core busy, V8's background optimising compiler
 * gets no CPU, and the loops run unoptimised for most of an ingest: the same build took 7.9–8.8 s with
 * it and 5.4–6.8 s without (2 cores, alternating runs). V8 reads the flag when an isolate is created,
 * so it applies to the workers started from now on, not to the main thread.
 */
function computeWorker(entry: URL, options?: WorkerOptions): Worker {
  v8.setFlagsFromString('--no-concurrent-recompilation');
  // Not the parent's `--import tsx` and the like: the entry brings its own loader if it needs one, and
  // running the parent's loader hooks for a bundle cost 0.3 s per worker start.
  return new Worker(entry, { execArgv: [], ...options });
}

/** A fixed pool of worker threads; the entry is a small .mjs that loads the TypeScript worker through tsx. */
export class WorkerPool<T, R> {
  private workers: Worker[] = [];
  private idle: Worker[] = [];
  private queue: { msg: T; resolve: (r: R) => void; reject: (e: Error) => void }[] = [];
  private pending = new Map<number, { resolve: (r: R) => void; reject: (e: Error) => void; worker: Worker }>();
  private nextId = 1;
  private closed = false;

  constructor(entry: URL, size: number) {
    for (let i = 0; i < size; i++) {
      const w = computeWorker(entry);
      w.on('message', (m: { id: number; result?: R; error?: string; stack?: string }) => {
        const p = this.pending.get(m.id);
        if (!p) return;
        this.pending.delete(m.id);
        if (m.error !== undefined) {
          const e = new Error(m.error);
          if (m.stack) e.stack = m.stack;
          p.reject(e);
        } else p.resolve(m.result as R);
        this.release(w);
      });
      w.on('error', (e) => this.fail(w, e));
      w.on('exit', (code) => { if (!this.closed) this.fail(w, new Error(`worker exited with code ${code}`)); });
      this.workers.push(w);
      this.idle.push(w);
    }
  }

  get size(): number {
    return this.workers.length;
  }

  run(msg: T): Promise<R> {
    return new Promise((resolve, reject) => {
      this.queue.push({ msg, resolve, reject });
      this.pump();
    });
  }

  private pump(): void {
    while (this.idle.length && this.queue.length) {
      const w = this.idle.pop()!;
      const job = this.queue.shift()!;
      const id = this.nextId++;
      this.pending.set(id, { resolve: job.resolve, reject: job.reject, worker: w });
      w.postMessage({ id, task: job.msg });
    }
  }

  private release(w: Worker): void {
    this.idle.push(w);
    this.pump();
  }

  private fail(w: Worker, e: Error): void {
    for (const [id, p] of this.pending) {
      if (p.worker === w) { this.pending.delete(id); p.reject(e); }
    }
    for (const j of this.queue.splice(0)) j.reject(e);
  }

  async close(): Promise<void> {
    this.closed = true;
    await Promise.all(this.workers.map((w) => w.terminate()));
  }
}
