/**
 * What happens to a finished upload, one upload at a time per server (an ingest takes the machine's
 * workers and memory budget; the others wait as 'queued'): verify → ingest → publish. The ingest is the
 * store's own (`ingest` of @vantage/lod, its worker pool, its atomic publication), so a failure at any step
 * publishes nothing. The uploaded file is kept while the upload can still go on (so a restart resumes it)
 * and removed when it ends: published, failed or cancelled.
 */
import fs from 'node:fs';
import path from 'node:path';
import type { AccessControl, Principal } from '@vantage/access';
import { datasetIdFrom } from '@vantage/lod';
import { DATASET_ID_RE, processAlive, type Store } from '@vantage/store';
import { WorkerPool } from '@vantage/workers';
import { onThisHost, type UploadRow, type UploadsDb, type UploadStatus } from './db.ts';
import type { IngestReply, IngestTask } from './ingest-worker.ts';
import { UploadError, asUserFile, sha256Of, verifyPointFile } from './verify.ts';

export interface QueueOptions {
  db: UploadsDb;
  store: Store;
  storeDir: string;
  access: AccessControl;
  /** Path of an upload's bytes. */
  fileOf(id: string): string;
  /** Removes an upload's bytes and its tus info file. */
  removeFile(id: string): Promise<void>;
  /** Worker threads of each ingest (default: the ingest's own default). */
  workers?: number;
  /** Memory budget of each ingest in bytes (default: the ingest's own default). */
  memory?: number;
  /**
   * Cluster mode (openServer's --storage / --db): the ingest thread publishes through `Store.connect` with these
   * (payloads into the shared storage, catalog rows into PostgreSQL), so every replica serves the upload; the S3
   * credentials come from the environment, as the server's. With `redis` too, its tasks go to the `vantage
   * worker` processes when one is connected (ingest-worker.ts). Unset: `Store.open` of the store folder, as always.
   */
  cluster?: { storage?: string; db?: string; redis?: string };
}

/** Runs of an upload's verification and ingest in all, counting the first: then a restart gives it up. */
export const MAX_ATTEMPTS = 3;

export class IngestQueue {
  private readonly waiting: string[] = [];
  private running: { id: string; abort: AbortController; done: Promise<void> } | null = null;
  /** The ingest thread (ingest-worker.ts), started with the first ingest. */
  private pool: WorkerPool<IngestTask, IngestReply> | undefined;
  /** Set to stop the ingest in flight (the thread reads it at each progress step). */
  private readonly stop = new Int32Array(new SharedArrayBuffer(4));
  private closed = false;
  /** Cancelled while verifying (the checksum loop asks). */
  private readonly cancelled = new Set<string>();

  constructor(private readonly o: QueueOptions) {}

  /** Queues a finished upload (its row is 'verifying'). */
  push(id: string): void {
    if (this.closed || this.waiting.includes(id) || this.running?.id === id) return;
    this.waiting.push(id);
    this.next();
  }

  /**
   * Cancels an upload that has not ended: a waiting one leaves the queue, a running one is aborted (its
   * ingest stops at its next progress step and publishes nothing). False when it had ended already.
   */
  async cancel(id: string): Promise<boolean> {
    const ok = await this.o.db.update(id, { status: 'cancelled', stage: null, errorCode: 'cancelled', errorMessage: 'cancelled by the user' }, ['uploading', 'verifying', 'queued', 'ingesting']);
    if (!ok) return false;
    const i = this.waiting.indexOf(id);
    if (i >= 0) this.waiting.splice(i, 1);
    if (this.running?.id === id) {
      this.cancelled.add(id);
      this.running.abort.abort(new UploadError('cancelled', 'cancelled by the user'));
    } else {
      void this.o.removeFile(id).catch(() => {});
    }
    return true;
  }

  private next(): void {
    if (this.running || this.closed) return;
    const id = this.waiting.shift();
    if (!id) return;
    const abort = new AbortController();
    const done = this.process(id, abort.signal).finally(() => {
      this.running = null;
      this.cancelled.delete(id);
      this.next();
    });
    this.running = { id, abort, done };
  }

  private set(id: string, fields: Partial<UploadRow>, from?: readonly UploadStatus[], worker?: number | null): Promise<boolean> {
    return this.o.db.update(id, fields, from, worker);
  }

  private async process(id: string, signal: AbortSignal): Promise<void> {
    const row = await this.o.db.get(id);
    // Another server process on the store took it (see recover): it is theirs.
    if (!row || !['verifying', 'queued', 'ingesting'].includes(row.status) || row.worker !== process.pid || !onThisHost(row)) return;
    const file = this.o.fileOf(id);
    try {
      if (!fs.existsSync(file)) throw new UploadError('interrupted', `${row.filename}: the uploaded file is gone (removed while the server was stopped?); upload it again`);
      await this.set(id, { status: 'verifying', stage: 'verify' });
      if (row.sha256) {
        await this.set(id, { stage: 'checksum' });
        // The hash loop asks synchronously: a cancel made through another server process is seen by a poll.
        let cancelledElsewhere = false;
        const poll = setInterval(() => void this.o.db.get(id).then((r) => { if (r?.status === 'cancelled') cancelledElsewhere = true; }, () => undefined), 200);
        let got: string;
        try {
          got = await sha256Of(file, () => this.cancelled.has(id) || this.closed || cancelledElsewhere);
        } finally {
          clearInterval(poll);
        }
        if (got !== row.sha256) throw new UploadError('checksum_mismatch', `${row.filename}: sha256: the file received hashes to ${got}, not ${row.sha256} as announced (Upload-Metadata sha256): it was damaged on the way; upload it again`);
      }
      const v = await verifyPointFile(file, row.filename);
      signal.throwIfAborted();
      // Cluster mode: ids taken elsewhere in the last second are in this replica's copy too.
      if (!row.dataset && this.o.cluster?.db) await this.o.store.refresh();
      const dataset = row.dataset ?? await this.reserveDatasetId(id, row.filename);
      if (!await this.set(id, { status: 'queued', stage: 'queued', pointsTotal: v.pointCount, pointsDone: 0, warnings: v.warnings }, ['verifying'])) {
        throw new UploadError('cancelled', 'cancelled');
      }
      await this.ingest(row, dataset, file, signal);
    } catch (e) {
      if (this.closed && !this.cancelled.has(id)) return; // the server is stopping: the next one resumes this upload
      if (this.cancelled.has(id) || (e instanceof UploadError && e.code === 'cancelled')) {
        await this.o.removeFile(id).catch(() => {});
        return;
      }
      const err = e instanceof UploadError ? e : new UploadError('ingest_failed', `${row.filename}: ${asUserFile((e as Error).message, file, row.filename)}`);
      await this.set(id, { status: 'failed', stage: null, errorCode: err.code, errorMessage: err.message, pointsPerSecond: null, etaSeconds: null }, ['verifying', 'queued', 'ingesting']);
      await this.o.removeFile(id).catch(() => {});
    }
  }

  /** A dataset id from the file name (base, base-2, base-3…), unique in the store and among the uploads on their way. */
  private reserveDatasetId(uploadId: string, filename: string): Promise<string> {
    const base = datasetIdFrom(filename).slice(0, 56).replace(/-+$/, '') || 'dataset';
    function* candidates(): Generator<string> {
      yield base;
      for (let k = 2; ; k++) if (DATASET_ID_RE.test(`${base}-${k}`)) yield `${base}-${k}`;
    }
    return this.o.db.reserveDataset(uploadId, candidates(), (x) => this.o.store.hasDataset(x));
  }

  /** The ingest, in the ingest thread; a cancel (this process's or another's) or a stop ends it unpublished. */
  private async ingest(row: UploadRow, dataset: string, file: string, signal: AbortSignal): Promise<void> {
    const total = (await this.o.db.get(row.id))?.pointsTotal ?? 0;
    await this.set(row.id, { status: 'ingesting', stage: 'scan' }, ['queued']);
    Atomics.store(this.stop, 0, 0);
    const onAbort = (): void => { Atomics.store(this.stop, 0, 1); };
    signal.addEventListener('abort', onAbort, { once: true });
    this.pool ??= new WorkerPool<IngestTask, IngestReply>({ source: new URL('./ingest-worker.ts', import.meta.url), size: 1, name: 'ingest', unref: true });
    let r: IngestReply;
    try {
      r = await this.pool.run({
        storeDir: this.o.storeDir, dbFile: this.o.db.file, uploadId: row.id, file, dataset, name: row.name ?? row.filename,
        ...(row.crs ? { crs: row.crs } : {}), workers: this.o.workers, memory: this.o.memory, total, stop: this.stop.buffer as SharedArrayBuffer,
        ...(this.o.cluster?.storage || this.o.cluster?.db ? { cluster: { storage: this.o.cluster.storage, db: this.o.cluster.db, redis: this.o.cluster.redis } } : {}),
      });
    } catch (e) {
      // A cancel made through another server process shows in the database only.
      if ((await this.o.db.get(row.id))?.status === 'cancelled') throw new UploadError('cancelled', 'cancelled by the user');
      signal.throwIfAborted();
      throw e;
    } finally {
      signal.removeEventListener('abort', onAbort);
    }
    // Cluster mode: the thread committed to the shared catalog; this replica's copy shows it now (not at its next tick).
    if (this.o.cluster?.db) await this.o.store.refresh();
    if (!(await this.published(row, dataset, r.warnings.map((w) => asUserFile(w, file, row.filename)), r.seconds))) {
      // Cancelled between the ingest's last progress step and its publication: take the dataset back.
      await this.o.store.deleteDataset(dataset);
    }
    await this.o.removeFile(row.id).catch(() => {});
  }

  /**
   * The published dataset becomes the uploader's (private), joins the workspace asked for, and the upload
   * ends. False when the upload was cancelled meanwhile (nothing is changed then).
   */
  async published(row: UploadRow, dataset: string, warnings: string[], seconds?: number): Promise<boolean> {
    const { access } = this.o;
    if ((await this.o.db.get(row.id))?.status === 'cancelled') return false;
    await access.datasets.set(dataset, { owner: row.userId, public: false });
    const extra: string[] = [];
    if (row.workspace) {
      const user = await access.users.get(row.userId);
      const p: Principal = { user: user ?? null, link: null, via: 'token' };
      try {
        await access.workspaces.addDataset(p, row.workspace, dataset, () => true);
        await access.hub.changed();
      } catch (e) {
        extra.push(`workspace ${row.workspace}: the dataset was not added (${(e as Error).message})`);
      }
    }
    const cur = await this.o.db.get(row.id);
    const total = cur?.pointsTotal ?? null;
    await this.set(row.id, {
      status: 'published', stage: null, dataset, pointsDone: total, etaSeconds: 0,
      ...(seconds && total ? { pointsPerSecond: Math.round(total / seconds) } : {}),
      warnings: [...(cur?.warnings ?? []), ...warnings, ...extra],
    });
    return true;
  }

  /**
   * After a restart: uploads whose verification or ingest a previous server left unfinished. One whose
   * dataset was published before the server died (its sources name the upload's file) is completed; the
   * others are verified and ingested again from the start (the store published nothing of them).
   */
  async recover(): Promise<{ resumed: string[]; completed: string[] }> {
    const resumed: string[] = [], completed: string[] = [];
    for (const row of await this.o.db.withStatus(['verifying', 'queued', 'ingesting'])) {
      // Uploads of a live server process (another of this cluster) are theirs; a dead one's are claimed
      // by one process only (the update matches the old pid).
      // Another host's (a shared PostgreSQL): its bytes and its server are there.
      if (!onThisHost(row)) continue;
      if (row.worker !== null && row.worker !== process.pid && processAlive(row.worker)) continue;
      if (!await this.set(row.id, { worker: process.pid }, ['verifying', 'queued', 'ingesting'], row.worker)) continue;
      const meta = row.dataset ? this.o.store.getDataset(row.dataset) : undefined;
      if (meta && meta.sources.includes(path.resolve(this.o.fileOf(row.id)))) {
        try {
          await this.published(row, row.dataset!, []);
        } catch (e) {
          console.error(`vantage uploads: upload ${row.id}: publishing its dataset failed: ${(e as Error).message}`);
        }
        void this.o.removeFile(row.id).catch(() => {});
        completed.push(row.id);
        continue;
      }
      if (row.attempts + 1 >= MAX_ATTEMPTS) {
        // A file whose ingest takes the server down with it must not do so at every start.
        await this.set(row.id, { status: 'failed', stage: null, errorCode: 'interrupted', errorMessage: `${row.filename}: the server stopped during its verification or ingest ${MAX_ATTEMPTS} times; it was given up (upload it again, or ask an administrator to look at the server's log)` });
        void this.o.removeFile(row.id).catch(() => {});
        continue;
      }
      await this.set(row.id, { status: 'verifying', stage: 'verify', pointsDone: 0, pointsPerSecond: null, etaSeconds: null, attempts: row.attempts + 1 });
      resumed.push(row.id);
      this.push(row.id);
    }
    return { resumed, completed };
  }

  /** Stops taking work and aborts the ingest in flight (its upload stays where it was: the next server resumes it). */
  async close(): Promise<void> {
    this.closed = true;
    this.waiting.length = 0;
    const r = this.running;
    if (r) {
      r.abort.abort(new Error('server stopping'));
      await r.done.catch(() => {});
    }
    await this.pool?.close();
  }
}
