export { WorkerPool, type WorkerPoolOptions } from './pool.ts';
export { serveTasks, type ServeOptions } from './serve.ts';
export type { TaskReply, TaskRequest } from './protocol.ts';
export { bundleIsFresh, bundleOf } from './fresh.mjs';
