// A worker thread running its TypeScript source: threads do not inherit the parent's loader, so register
// tsx, then load the source the pool named (WorkerPool, when the source's bundle is missing or stale).
import { register } from 'tsx/esm/api';
import { workerData } from 'node:worker_threads';

register();
await import(workerData.vantageWorkerSource);
