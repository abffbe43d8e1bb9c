import { parentPort } from 'node:worker_threads';
import type { TaskReply, TaskRequest } from './protocol.ts';

export interface ServeOptions<R> {
  /** Buffers of the result to move (not copy) to the pool. */
  transfer?: (result: R) => ArrayBuffer[];
  /** Called after each task, replied or failed. */
  after?: () => void;
}

/** The worker thread's side of a WorkerPool: runs each task it is sent and replies. */
export function serveTasks<T extends object, R>(run: (task: T) => Promise<R> | R, opts: ServeOptions<R> = {}): void {
  parentPort!.on('message', async ({ id, ...task }: TaskRequest<T>) => {
    try {
      const result = await run(task as unknown as T);
      parentPort!.postMessage({ id, result } satisfies TaskReply<R>, opts.transfer?.(result) ?? []);
    } catch (e) {
      parentPort!.postMessage({ id, error: (e as Error).message ?? String(e), stack: (e as Error).stack } satisfies TaskReply<R>);
    }
    opts.after?.();
  });
}
