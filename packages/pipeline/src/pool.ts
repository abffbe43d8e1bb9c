import fs from 'node:fs';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { Worker } from 'node:worker_threads';
import type { KernelOp, KernelReply, KernelRequest, KernelResult, KernelTask } from './kernel-ops.ts';

const here = path.dirname(fileURLToPath(import.meta.url));
const SOURCES = [here, path.join(here, '../../wasm-kernels/src'), path.join(here, '../../las/src')];

/** The esbuild bundle of the worker (scripts/build.mjs) when it is fresh, else a tsx-loading entry. */
function workerEntry(): URL {
  const bundle = path.join(here, '../dist/kernel-worker.mjs');
  try {
    const built = fs.statSync(bundle).mtimeMs;
    const fresh = SOURCES.every((d) => fs.readdirSync(d).every((f) => fs.statSync(path.join(d, f)).mtimeMs <= built));
    if (fresh) return new URL('../dist/kernel-worker.mjs', import.meta.url);
  } catch {
    // not bundled: fall back to TypeScript through tsx
  }
  return new URL('./kernel-worker-entry.mjs', import.meta.url);
}

interface Job { task: KernelTask; resolve: (r: unknown) => void; reject: (e: Error) => void }

/** Worker threads running kernel tasks one at a time each; payloads move as transferables both ways. */
export class KernelPool {
  private workers: Worker[] = [];
  private idle: Worker[] = [];
  private queue: Job[] = [];
  private pending = new Map<number, Job & { worker: Worker }>();
  private nextId = 1;
  private closed = false;

  constructor(readonly size: number) {
    const entry = workerEntry();
    for (let i = 0; i < size; i++) this.spawn(entry);
  }

  private spawn(entry: URL): void {
    const w = new Worker(entry, { env: process.env });
    w.unref();
    w.on('message', (m: KernelReply) => {
      const p = this.pending.get(m.id);
      if (!p) return;
      this.pending.delete(m.id);
      if (m.error !== undefined) p.reject(new Error(m.error)); else p.resolve(m.result);
      this.idle.push(w);
      this.pump();
    });
    const fail = (e: Error) => {
      if (this.closed) return;
      for (const [id, p] of this.pending) if (p.worker === w) { this.pending.delete(id); p.reject(e); }
      this.workers = this.workers.filter((x) => x !== w);
      this.idle = this.idle.filter((x) => x !== w);
      this.spawn(entry); // a crashed worker is replaced; its task failed
      this.pump();
    };
    w.on('error', fail);
    w.on('exit', (code) => fail(new Error(`kernel worker exited with code ${code}`)));
    this.workers.push(w);
    this.idle.push(w);
  }

  run<O extends KernelOp>(task: KernelTask<O>): Promise<KernelResult<O>> {
    if (this.closed) return Promise.reject(new Error('kernel pool is closed'));
    return new Promise<KernelResult<O>>((resolve, reject) => {
      this.queue.push({ task, resolve: resolve as (r: unknown) => void, reject });
      this.pump();
    });
  }

  private pump(): void {
    while (this.idle.length && this.queue.length) {
      const w = this.idle.pop()!;
      const job = this.queue.shift()!;
      const id = this.nextId++;
      this.pending.set(id, { ...job, worker: w });
      const { transfer, ...message } = job.task;
      w.postMessage({ id, ...message } satisfies KernelRequest, transfer ?? []);
    }
  }

  async close(): Promise<void> {
    this.closed = true;
    for (const j of this.queue.splice(0)) j.reject(new Error('kernel pool closed'));
    for (const p of this.pending.values()) p.reject(new Error('kernel pool closed'));
    this.pending.clear();
    await Promise.all(this.workers.map((w) => w.terminate()));
  }
}
