/**
 * The thread an upload's ingest runs in (a WorkerPool of one, see queue.ts): the HTTP thread only waits for
 * its answer, however much of the ingest runs outside the ingest's own worker pool (a small file's is built
 * in the thread that calls `ingest`). Progress goes straight to the uploads database; the `stop` flag (set
 * when the server stops) ends the ingest at its next progress step, as a cancel in the database does.
 */
import { serveTasks } from '@vantage/workers';
import { ingest, type ClusterIngest } from '@vantage/lod';
import { Store } from '@vantage/store';
import { UploadsDb } from './db.ts';
import { progressWriter } from './progress.ts';

export interface IngestTask {
  storeDir: string;
  dbFile: string;
  uploadId: string;
  file: string;
  dataset: string;
  name: string;
  crs?: string;
  workers?: number;
  memory?: number;
  /** The points the verification counted (the progress figures' total). */
  total: number;
  /** Int32 flag: non-zero asks the ingest to stop. */
  stop: SharedArrayBuffer;
  /**
   * Cluster mode: the server's storage and database. The server's `Store.connect` is its thread's only (a
   * store is not shared across threads, and `Store.open` refuses a cluster host's folder), so this thread
   * connects its own, on the same folder, and publishes through it into the shared storage and catalog.
   */
  cluster?: { storage?: string; db?: string; redis?: string };
}

export interface IngestReply {
  warnings: string[];
  seconds: number;
}

/**
 * With Redis and a shared storage, the ingest's tasks go to the `vantage worker` processes (as `vantage ingest
 * --redis`: this thread plans, uploads the file once and publishes), when at least one is connected now: an
 * upload must not wait for workers that may never come, so without one (or with the queue unreachable) this
 * server builds it itself, as without Redis.
 */
async function queueTasks(c: IngestTask['cluster']): Promise<{ cluster?: ClusterIngest; close(): Promise<void> }> {
  const none = { close: async () => undefined };
  if (!c?.redis || !c.storage) return none;
  const [{ openBlobStore }, { TaskQueue }] = await Promise.all([import('@vantage/storage'), import('@vantage/queue')]);
  let queue;
  try {
    queue = await TaskQueue.open(c.redis);
  } catch (e) {
    console.error(`vantage uploads: the work queue is unreachable (${(e as Error).message}); this server ingests the upload itself`);
    return none;
  }
  const workers = await queue.workers().catch(() => 0);
  if (!workers) {
    await queue.close();
    return none;
  }
  const q = queue, blobs = openBlobStore(c.storage);
  return { cluster: { queue: q, blobs }, close: async () => { await q.close(); await blobs.close(); } };
}

serveTasks(async (t: IngestTask): Promise<IngestReply> => {
  const db = await UploadsDb.open(t.dbFile);
  const stop = new Int32Array(t.stop);
  const report = progressWriter(db, t.uploadId, t.total);
  const tasks = await queueTasks(t.cluster);
  try {
    const r = await ingest(t.storeDir, [t.file], {
      ...(tasks.cluster ? { cluster: tasks.cluster } : {}),
      id: t.dataset, name: t.name, ...(t.crs ? { crs: t.crs } : {}), workers: t.workers, memory: t.memory,
      // No payload cache: this store only publishes (the server's own store serves).
      ...(t.cluster ? { openStore: (dir: string) => Store.connect(dir, { create: true, storage: t.cluster!.storage, db: t.cluster!.db, cacheBytes: 0 }) } : {}),
      onProgress: (p) => {
        if (Atomics.load(stop, 0)) throw new Error('server stopping');
        report(p);
      },
    });
    return { warnings: r.warnings, seconds: r.seconds };
  } finally {
    await tasks.close().catch(() => undefined);
    await report.flush();
    await db.close();
  }
});
