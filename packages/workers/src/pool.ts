import v8 from 'node:v8';
import { pathToFileURL } from 'node:url';
import { Worker, type WorkerOptions } from 'node:worker_threads';
import { bundleIsFresh, bundleOf } from './fresh.mjs';
import type { TaskReply, TaskRequest } from './protocol.ts';

export interface WorkerPoolOptions {
  /**
   * The worker's TypeScript source. Its esbuild bundle (`dist/<name>.mjs` beside `src/`, made by
   * scripts/build.mjs) runs instead while it is fresh: starting a thread from a bundle takes no TypeScript
   * loader (tsx in every thread cost about a second of CPU per ingest).
   */
  source: URL;
  size: number;
  /** Names the pool in its errors: "kernel" gives "kernel worker exited with code 1", "kernel pool closed". */
  name?: string;
  /** Idle workers do not keep the process alive. */
  unref?: boolean;
  /** V8 flags set before the workers start (V8 reads them when an isolate is created). */
  v8Flags?: string[];
  /** Options of each thread (execArgv, env, resourceLimits; workerData is the pool's). */
  worker?: Omit<WorkerOptions, 'workerData'>;
}

interface Job<T, R> { task: T; transfer: readonly ArrayBuffer[]; resolve: (r: R) => void; reject: (e: Error) => void }

/**
 * A fixed number of worker threads, each running one task at a time (worker side: serveTasks). A worker
 * that dies fails the task it was running and is replaced when there is work for it, so a thread that
 * cannot start fails the tasks given to it, one each, instead of restarting forever.
 */
export class WorkerPool<T extends object, R> {
  /** Whether the threads run the bundle (else the TypeScript source through tsx). */
  readonly fromBundle: boolean;
  private readonly entry: URL;
  private readonly workerOptions: WorkerOptions;
  private workers: Worker[] = [];
  private idle: Worker[] = [];
  private queue: Job<T, R>[] = [];
  private pending = new Map<number, Job<T, R> & { worker: Worker }>();
  private nextId = 1;
  private closed = false;
  private readonly prefix: string;

  constructor(private readonly opts: WorkerPoolOptions) {
    const bundle = bundleOf(opts.source);
    this.fromBundle = bundleIsFresh(bundle);
    this.entry = this.fromBundle ? pathToFileURL(bundle) : new URL('./tsx-entry.mjs', import.meta.url);
    this.workerOptions = this.fromBundle ? { ...opts.worker } : { ...opts.worker, workerData: { vantageWorkerSource: opts.source.href } };
    this.prefix = opts.name ? `${opts.name} ` : '';
    for (let i = 0; i < opts.size; i++) this.spawn();
  }

  get size(): number {
    return this.opts.size;
  }

  private spawn(): void {
    for (const f of this.opts.v8Flags ?? []) v8.setFlagsFromString(f);
    const w = new Worker(this.entry, this.workerOptions);
    if (this.opts.unref) w.unref();
    w.on('message', (m: TaskReply<R>) => {
      const p = this.pending.get(m.id);
      if (!p) return;
      this.pending.delete(m.id);
      if (m.error !== undefined) {
        const e = new Error(m.error);
        if (m.stack) e.stack = m.stack;
        p.reject(e);
      } else p.resolve(m.result);
      this.idle.push(w);
      this.pump();
    });
    let gone = false;
    const fail = (e: Error): void => {
      if (gone || this.closed) return;
      gone = true;
      for (const [id, p] of this.pending) if (p.worker === w) { this.pending.delete(id); p.reject(e); }
      this.workers = this.workers.filter((x) => x !== w);
      this.idle = this.idle.filter((x) => x !== w);
      this.pump();
    };
    w.on('error', fail);
    w.on('exit', (code) => fail(new Error(`${this.prefix}worker exited with code ${code}`)));
    this.workers.push(w);
    this.idle.push(w);
  }

  /** Runs a task on the next free worker; `transfer` lists buffers of the task to move rather than copy. */
  run(task: T, transfer: readonly ArrayBuffer[] = []): Promise<R> {
    if (this.closed) return Promise.reject(new Error(`${this.prefix}pool is closed`));
    return new Promise<R>((resolve, reject) => {
      this.queue.push({ task, transfer, resolve, reject });
      this.pump();
    });
  }

  private pump(): void {
    // Replace workers that died, now that there is work for them.
    while (!this.closed && this.queue.length > this.idle.length && this.workers.length < this.opts.size) this.spawn();
    while (this.idle.length && this.queue.length) {
      const w = this.idle.pop()!;
      const job = this.queue.shift()!;
      const id = this.nextId++;
      this.pending.set(id, { ...job, worker: w });
      w.postMessage({ ...job.task, id } as TaskRequest<T>, job.transfer as ArrayBuffer[]);
    }
  }

  /** Ends the threads; tasks still queued or running are rejected. */
  async close(): Promise<void> {
    if (this.closed) return;
    this.closed = true;
    const e = new Error(`${this.prefix}pool closed`);
    for (const j of this.queue.splice(0)) j.reject(e);
    for (const p of this.pending.values()) p.reject(e);
    this.pending.clear();
    await Promise.all(this.workers.map((w) => w.terminate()));
  }
}
