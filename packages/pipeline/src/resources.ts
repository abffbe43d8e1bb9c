/**
 * The resource manager: one pool of kernel worker threads (each with its own WASM instances) and one memory
 * budget for every plan running in this process. Each node that runs kernels gets a share of the workers;
 * every `rebalanceMs` the shares move towards the nodes that have the most work waiting, weighted by
 * their measured worker time per task, so the bottleneck node gets more workers.
 */
import os from 'node:os';
import { KernelPool } from './pool.ts';
import type { KernelOp, KernelResult, KernelTask } from './kernel-ops.ts';
import type { KernelRunner } from './types.ts';

export interface ResourceOptions {
  /** Worker threads (default: available CPUs). */
  threads?: number;
  /** Bytes all plans may hold in packages and node buffers (default: a quarter of the RAM, at most 8 GiB). */
  memoryBudget?: number;
  rebalanceMs?: number;
  /**
   * Cluster mode: where the tasks it accepts run instead of this process's threads (queue jobs that any
   * `vantage worker` executes, see cluster/remote.ts). The kernels are pure functions of their arguments,
   * so a task gives the same result wherever it runs; the nodes, the scheduling of what stays local and the
   * order of results are this process's as without it.
   */
  remote?: RemoteKernels;
}

/** Kernel tasks run elsewhere (cluster/remote.ts `ClusterKernels`). */
export interface RemoteKernels {
  /** Whether this task goes remote (its operation can, and it is coarse enough to pay for the trip). */
  accepts(task: KernelTask): boolean;
  run<O extends KernelOp>(task: KernelTask<O>): Promise<KernelResult<O>>;
  /** Tasks it keeps in flight at most: nodes size their lanes by it (NodeShare.maxWorkers). */
  readonly slots: number;
}

interface Pending { task: KernelTask; resolve: (r: unknown) => void; reject: (e: Error) => void; gate: () => Promise<void> }

export class NodeShare implements KernelRunner {
  allowance = 1;
  inflight = 0;
  tasks = 0;
  workerMs = 0;
  /** Worker time per task (ms), exponentially smoothed. */
  msPerTask = 0;
  /** Tasks sent to the cluster (ResourceOptions.remote). */
  remoteTasks = 0;
  readonly queue: Pending[] = [];
  private closed = false;

  constructor(readonly name: string, private readonly rm: ResourceManager, private readonly gate: () => Promise<void>, readonly cap: number) {}

  get workers(): number {
    return this.allowance;
  }

  get maxWorkers(): number {
    return this.cap + (this.rm.remote?.slots ?? 0);
  }

  run<O extends KernelOp>(task: KernelTask<O>): Promise<KernelResult<O>> {
    if (this.closed) return Promise.reject(new Error(`kernel share ${this.name} is closed`));
    const remote = this.rm.remote;
    if (remote?.accepts(task)) return this.runRemote(remote, task);
    return new Promise<KernelResult<O>>((resolve, reject) => {
      this.queue.push({ task, resolve: resolve as (r: unknown) => void, reject, gate: this.gate });
      this.rm.pump();
    });
  }

  /** A task for the cluster: held while the run is paused, like a local one, but on no local thread. */
  private async runRemote<O extends KernelOp>(remote: RemoteKernels, task: KernelTask<O>): Promise<KernelResult<O>> {
    await this.gate();
    if (this.closed) throw new Error(`kernel share ${this.name} is closed`);
    this.remoteTasks++;
    return remote.run(task);
  }

  /** Reject what is still queued (the run stopped or failed) and leave the pool. */
  close(e?: Error): void {
    this.closed = true;
    for (const p of this.queue.splice(0)) p.reject(e ?? new Error('stopped'));
    this.rm.release(this);
  }

  record(ms: number): void {
    this.tasks++;
    this.workerMs += ms;
    this.msPerTask = this.tasks === 1 ? ms : 0.7 * this.msPerTask + 0.3 * ms;
  }
}

export class ResourceManager {
  readonly threads: number;
  readonly memoryBudget: number;
  readonly remote: RemoteKernels | null;
  private pool: KernelPool | null = null;
  private shares: NodeShare[] = [];
  private busy = 0;
  private timer: NodeJS.Timeout | null = null;
  private rr = 0;

  constructor(opts: ResourceOptions = {}) {
    this.threads = Math.max(1, opts.threads ?? (os.availableParallelism?.() ?? os.cpus().length));
    this.memoryBudget = opts.memoryBudget ?? Math.min(8 * 2 ** 30, Math.floor(os.totalmem() / 4));
    this.remote = opts.remote ?? null;
    const ms = opts.rebalanceMs ?? 250;
    this.timer = setInterval(() => this.rebalance(), ms);
    this.timer.unref();
  }

  /** A share of the workers for one node; `cap` bounds it (the plan's `workers` setting). */
  share(name: string, gate: () => Promise<void>, cap = this.threads): NodeShare {
    const s = new NodeShare(name, this, gate, Math.max(1, Math.min(cap, this.threads)));
    this.shares.push(s);
    this.rebalance();
    return s;
  }

  release(s: NodeShare): void {
    this.shares = this.shares.filter((x) => x !== s);
    this.rebalance();
  }

  /** Current assignment, for progress views and tests. */
  assignments(): { name: string; workers: number; inflight: number; queued: number; msPerTask: number }[] {
    return this.shares.map((s) => ({ name: s.name, workers: s.allowance, inflight: s.inflight, queued: s.queue.length, msPerTask: s.msPerTask }));
  }

  /**
   * Split the threads between the shares that have work (queued or running) in proportion to the worker
   * time they are waiting for (queued tasks × time per task); a share with no measurement yet counts as
   * the average. Every active share keeps at least one worker.
   */
  rebalance(): void {
    const active = this.shares.filter((s) => s.queue.length + s.inflight > 0);
    for (const s of this.shares) if (!active.includes(s)) s.allowance = Math.min(s.cap, Math.max(1, Math.floor(this.threads / Math.max(1, this.shares.length))));
    if (!active.length) return;
    const measured = active.filter((s) => s.tasks > 0);
    const avg = measured.length ? measured.reduce((a, s) => a + s.msPerTask, 0) / measured.length : 1;
    const demand = active.map((s) => (s.queue.length + s.inflight) * (s.tasks ? Math.max(s.msPerTask, 0.01) : avg));
    const total = demand.reduce((a, b) => a + b, 0) || 1;
    let left = this.threads;
    const alloc = active.map((s, i) => {
      const a = Math.min(s.cap, Math.max(1, Math.floor((this.threads * demand[i]) / total)));
      left -= a;
      return a;
    });
    // Hand out what rounding left over to the largest remaining demands.
    const byNeed = active.map((_, i) => i).sort((a, b) => demand[b] / alloc[b] - demand[a] / alloc[a]);
    for (let j = 0; left > 0 && j < byNeed.length * 4; j++) {
      const i = byNeed[j % byNeed.length];
      if (alloc[i] < active[i].cap) { alloc[i]++; left--; }
    }
    active.forEach((s, i) => { s.allowance = alloc[i]; });
    this.pump();
  }

  /** Boot the worker pool now (it is otherwise created by the first task). */
  warm(): void {
    this.pool ??= new KernelPool(this.threads);
  }

  /** Start queued tasks while workers are free, round-robin over shares within their allowances, then any. */
  pump(): void {
    if (!this.shares.some((s) => s.queue.length)) return;
    this.pool ??= new KernelPool(this.threads);
    while (this.busy < this.threads) {
      let picked: NodeShare | undefined;
      for (let i = 0; i < this.shares.length; i++) {
        const s = this.shares[(this.rr + i) % this.shares.length];
        if (s.queue.length && s.inflight < s.allowance) { picked = s; this.rr = (this.rr + i + 1) % this.shares.length; break; }
      }
      // Work-conserving: a worker no share may claim within its allowance goes to any share with queued
      // tasks (allowances only decide between shares that all have work).
      if (!picked) picked = this.shares.find((s) => s.queue.length && s.inflight < s.cap);
      if (!picked) return;
      const p = picked.queue.shift()!;
      picked.inflight++;
      this.busy++;
      const s = picked;
      void (async () => {
        try {
          await p.gate();
          const t0 = performance.now();
          const r = await this.pool!.run(p.task);
          s.record(performance.now() - t0);
          p.resolve(r);
        } catch (e) {
          p.reject(e as Error);
        } finally {
          s.inflight--;
          this.busy--;
          this.pump();
        }
      })();
    }
  }

  async close(): Promise<void> {
    if (this.timer) clearInterval(this.timer);
    this.timer = null;
    for (const s of [...this.shares]) s.close(new Error('resource manager closed'));
    const p = this.pool;
    this.pool = null;
    await p?.close();
  }
}
