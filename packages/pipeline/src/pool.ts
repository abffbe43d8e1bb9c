import { WorkerPool } from '@vantage/workers';
import type { KernelOp, KernelRequest, KernelResult, KernelTask } from './kernel-ops.ts';

/** What the pool posts: the request without its id (WorkerPool adds it). */
type KernelMessage = Omit<KernelRequest, 'id'>;

/**
 * The pipeline's kernel worker threads (kernel-worker.ts), one task at a time each; payloads move as
 * transferables both ways. Idle threads do not keep the process alive.
 */
export class KernelPool {
  private readonly pool: WorkerPool<KernelMessage, unknown>;

  constructor(readonly size: number) {
    this.pool = new WorkerPool<KernelMessage, unknown>({
      source: new URL('./kernel-worker.ts', import.meta.url), size, name: 'kernel', unref: true, worker: { env: process.env },
    });
  }

  run<O extends KernelOp>(task: KernelTask<O>): Promise<KernelResult<O>> {
    const { transfer, ...message } = task;
    return this.pool.run(message as KernelMessage, transfer) as Promise<KernelResult<O>>;
  }

  close(): Promise<void> {
    return this.pool.close();
  }
}
