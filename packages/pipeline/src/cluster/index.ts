/**
 * @vantage/pipeline/cluster: the pipeline's kernel tasks through the cluster's queue (remote.ts, the
 * coordinator side; handlers.ts, what `vantage worker` runs; codec.ts, the objects between them). Nothing
 * here is loaded by the embedded default: the engine only sees `ResourceOptions.remote`.
 */
import type { BlobStore } from '@vantage/storage';
import { ClusterKernels, type ClusterKernelOptions } from './remote.ts';

export { decodeObject, encodeObject } from './codec.ts';
export { ClusterKernels, DEFAULT_REMOTE_OPS, KERNEL_JOB, REMOTE_OPS, TASK_PREFIX, taskPoints, type ClusterKernelOptions, type ClusterKernelStats, type KernelJob, type KernelJobReply, type TaskRunner } from './remote.ts';
export { pipelineHandlers, pipelineWorker, type PipelineWorker, type PipelineWorkerContext, type QueueHandler } from './handlers.ts';

export interface ClusterConnection extends ClusterKernels {
  /** Closes the kernels (removing their leftover objects), then the queue and the storage opened here. */
  close(): Promise<void>;
  /** Worker processes connected to the queue now. */
  workers(): Promise<number>;
}

/**
 * What a process that runs plans (`vantage run`, the server's OGC jobs) gives its Engine as `remote` from its
 * cluster settings (@vantage/cluster clusterSettings): null without a queue (the embedded default: every
 * kernel on this process's threads), else the cluster's kernels. A queue without a shared storage is an error
 * naming both settings: the workers, on other hosts, read the tasks from it.
 */
export async function clusterKernelsFor(s: { redis?: string; storage?: string }, opts: Omit<ClusterKernelOptions, 'queue' | 'storage'> = {}): Promise<ClusterConnection | null> {
  if (!s.redis) return null;
  if (!s.storage) throw new Error('--redis (VANTAGE_REDIS) sends pipeline kernels to the workers, which read them from the shared storage: give --storage (VANTAGE_STORAGE) too, e.g. s3://bucket?endpoint=http://host:8333');
  return connectClusterKernels({ redis: s.redis, storage: s.storage, ...opts });
}

/**
 * Kernels for `new Engine({ registry, remote })` from the configuration (`--redis` / VANTAGE_REDIS,
 * `--storage` / VANTAGE_STORAGE): opens the queue (@vantage/queue TaskQueue) and the storage.
 */
export async function connectClusterKernels(o: { redis: string; storage: string | BlobStore; queueName?: string } & Omit<ClusterKernelOptions, 'queue' | 'storage'>): Promise<ClusterConnection> {
  if (!o.redis) throw new Error('cluster pipeline: --redis (VANTAGE_REDIS) is needed');
  if (!o.storage) throw new Error('cluster pipeline: --storage (VANTAGE_STORAGE) is needed: the workers read the tasks from it, so it must be shared (s3://…)');
  const { TaskQueue } = await import('@vantage/queue');
  const storage = typeof o.storage === 'string' ? (await import('@vantage/storage')).openBlobStore(o.storage) : o.storage;
  const queue = await TaskQueue.open(o.redis, o.queueName);
  const k = new ClusterKernels({ ...o, queue, storage }) as ClusterConnection;
  k.workers = () => queue.workers();
  const close = k.close.bind(k);
  k.close = async () => {
    try { await close(); } finally {
      await queue.close();
      if (typeof o.storage === 'string') await storage.close();
    }
  };
  return k;
}
