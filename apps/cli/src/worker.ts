/**
 * `vantage worker`: a process of the cluster that takes tasks from the work queue (--redis) and runs them,
 * their files through the shared storage (--storage): the ingest's distribution parts, chunks and merges
 * (@vantage/lod IngestWorker) and the pipeline's kernel tasks (@vantage/pipeline/cluster). Any number of them,
 * on any host; each runs up to --concurrency tasks at once, in worker threads (the main thread keeps the
 * queue's locks renewed). SIGTERM / Ctrl+C: takes no new task, finishes the running ones, then exits; a
 * worker killed outright loses nothing (its task goes to another worker once its lock expires).
 *
 * Also the ingest's side of cluster mode (`vantage ingest --redis … --storage …`): `clusterIngest`.
 */
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { clusterSettings, describeClusterSettings, type ClusterSettings } from '@vantage/cluster/config';
import type { ClusterIngest } from '@vantage/lod';
import type { Store } from '@vantage/store';
import { untilStop } from './lifecycle.ts';

export interface WorkerCmdOptions {
  store?: string;
  concurrency?: number;
  queue?: string;
  storage?: string;
  db?: string;
  redis?: string;
  json?: boolean;
}

/** The local folder of a worker: `--store`, else a folder in the system's temp. */
const localFolder = (o: WorkerCmdOptions): string => path.resolve(o.store ?? path.join(os.tmpdir(), 'vantage-worker'));

export async function workerCmd(o: WorkerCmdOptions): Promise<void> {
  const s = await clusterSettings({ storage: o.storage, db: o.db, redis: o.redis }, { need: ['redis', 'storage'] });
  const concurrency = o.concurrency ?? Math.min(os.availableParallelism(), 8);
  if (!Number.isInteger(concurrency) || concurrency < 1 || concurrency > 64) throw new Error(`--concurrency must be 1…64, got ${o.concurrency}`);
  const [{ openBlobStore }, lod, { startQueueWorker }, { pipelineWorker }] = await Promise.all([
    import('@vantage/storage'), import('@vantage/lod'), import('@vantage/queue'), import('@vantage/pipeline/cluster'),
  ]);
  const blobs = openBlobStore(s.storage!);
  // This process's own folder under the local one (several workers may share a --store).
  const dir = path.join(localFolder(o), 'tmp', `worker-${os.hostname()}-${process.pid}`);
  fs.mkdirSync(dir, { recursive: true });
  const pool = lod.startWorkers(concurrency);
  const ingest = new lod.IngestWorker({ blobs, dir, pool });
  const pipeline = pipelineWorker({ storage: blobs, threads: concurrency });
  let worker;
  try {
    worker = await startQueueWorker({
      redis: s.redis!, name: o.queue, concurrency,
      handlers: { ...pipeline.handlers, [lod.INGEST_TASK]: (p) => ingest.run(p) },
      onFailed: (label, attempt, e) => process.stderr.write(`worker: ${label}, attempt ${attempt} failed: ${e.message}\n`),
      // One line per task, as a server's access log: what ran where, and for how long.
      onJob: (e) => { if (!o.json) process.stdout.write(e.event === 'start' ? `task start: ${e.label} (attempt ${e.attempt})\n` : `task done: ${e.label} in ${Math.round(e.ms!)} ms\n`); },
    });
  } catch (e) {
    await pool.close();
    await pipeline.close();
    ingest.close();
    await blobs.close();
    throw e;
  }
  const ready = { worker: `${os.hostname()} pid ${process.pid}`, concurrency, folder: dir, settings: describeClusterSettings(s) };
  process.stdout.write(o.json ? `${JSON.stringify({ ready: true, ...ready })}\n` : `worker ready: ${ready.worker}, ${concurrency} task${concurrency > 1 ? 's' : ''} at once, ${ready.settings}\n`);
  await untilStop();
  try {
    await worker.close();
  } finally {
    await pool.close();
    await pipeline.close();
    ingest.close();
    await blobs.close();
  }
}

/**
 * An ingest's cluster settings: with --storage / --db the dataset is published through Store.connect (payloads
 * in the storage, catalog in the database); with --redis too, its tasks go to the queue and their files
 * through the storage. Nothing set: the embedded default (undefined fields, Store.open as always).
 */
export async function clusterIngest(s: ClusterSettings): Promise<{ cluster?: ClusterIngest; openStore?: (dir: string) => Promise<Store>; close(): Promise<void> }> {
  if (!s.redis && !s.storage && !s.db) return { close: async () => undefined };
  if (s.redis && !s.storage) throw new Error('--redis (VANTAGE_REDIS) sends the ingest\'s tasks to `vantage worker` processes, which read their files from the shared storage: give --storage (VANTAGE_STORAGE) too, e.g. s3://bucket?endpoint=http://host:8333');
  const { Store } = await import('@vantage/store');
  const openStore = (dir: string): Promise<Store> => Store.connect(dir, { create: true, storage: s.storage, db: s.db });
  if (!s.redis) return { openStore, close: async () => undefined };
  const [{ openBlobStore }, { TaskQueue }] = await Promise.all([import('@vantage/storage'), import('@vantage/queue')]);
  const blobs = openBlobStore(s.storage!);
  let queue;
  try {
    queue = await TaskQueue.open(s.redis);
  } catch (e) {
    await blobs.close();
    throw e;
  }
  if ((await queue.workers()) === 0) process.stderr.write(`vantage: no \`vantage worker\` is connected to ${s.redis} yet; the ingest's tasks wait for one\n`);
  const q = queue;
  return {
    cluster: { queue: q, blobs },
    openStore,
    close: async () => {
      await q.close();
      await blobs.close();
    },
  };
}
