export { checkRedisUrl, connectRedis } from './connection.ts';
export { DEFAULT_QUEUE, TaskQueue, type JobData, type RunOptions } from './queue.ts';
export { LOCK_MS, MAX_STALLED, STALLED_CHECK_MS, UnrecoverableError, startQueueWorker, workerName, type Handler, type HandlerContext, type QueueWorker, type QueueWorkerOptions } from './worker.ts';
export { openPubSub, type PubSub } from './pubsub.ts';
