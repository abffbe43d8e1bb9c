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
import { UPLOAD_HOST, onThisHost, type UploadRow, type UploadsDb, type UploadStatus } from './db.ts';
import type { IngestReply, IngestTask } from './ingest-worker.ts';
import { LOCK_LEASE_MS } from './row-lock.ts';
import { UploadError, asUserFile, sha256Of, verifyPointFile } from './verify.ts';

export interface QueueOptions {
  db: UploadsDb;
  store: Store;
  storeDir: string;
  access: AccessControl;
  /** Path of an upload's bytes. */
  fileOf(id: string): string;
  /**
   * Cluster mode with the bytes in the shared storage (shared-bytes.ts): makes a finished upload's bytes a local
   * file and returns its path, or null when its object is gone; `removeFile` removes that copy too. Unset: the
   * bytes are `fileOf(id)` on this host, as always.
   */
  fetch?(id: string): Promise<string | null>;
  /** With `fetch`: whether every byte of an upload is in the storage (see recover). */
  finished?(id: string): Promise<boolean>;
  /** With `fetch`: removes this host's copy only (the upload goes on elsewhere, or after a restart). */
  removeCopy?(id: string): Promise<void>;
  /** With `fetch`: whether `file` (a dataset's source) is the local copy of upload `id` made on any replica. */
  isCopyOf?(file: string, id: string): boolean;
  /**
   * With `fetch`: an upload in verification or ingest whose server process is on another host is taken over
   * when its row was not touched (heartbeat, progress) for this long. Default STALE_AFTER_MS.
   */
  staleAfterMs?: number;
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
/**
 * Cluster mode: how often a server marks the uploads it verifies or ingests as alive, and how long another host's
 * servers wait without a mark before they take one over (six heartbeats missed: a stopped process, a lost host).
 */
export const HEARTBEAT_MS = 10_000;
export const STALE_AFTER_MS = 60_000;
/** Cluster mode: how often a server looks for uploads of stopped servers to take over (besides at its start). */
export const TAKE_OVER_EVERY_MS = 30_000;

/**
 * Uploads some IngestQueue of this process has in hand (waiting, verifying, ingesting): another instance in the
 * same process (two servers in one test process share the pid) never takes them over as a dead process's.
 */
const inHand = new Set<string>();
/** Marks an upload as this process's before the database says so (onUploadFinish); `release` if that failed. */
export const holdUpload = (id: string): void => void inHand.add(id);
export const releaseUpload = (id: string): void => void inHand.delete(id);

/** The upload's row is another server's now (see IngestQueue.lost). */
class TakenOver extends Error {
  constructor(id: string) {
    super(`upload ${id} was taken over by another server`);
  }
}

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
    if (this.closed) {
      inHand.delete(id);
      return;
    }
    if (this.waiting.includes(id) || this.running?.id === id) return;
    inHand.add(id);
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
    if (i >= 0) {
      this.waiting.splice(i, 1);
      inHand.delete(id);
    }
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
      inHand.delete(id);
      this.running = null;
      this.cancelled.delete(id);
      this.next();
    });
    this.running = { id, abort, done };
  }

  /** `worker` given (cluster mode: `mine`): only while the row names that pid, and this host with a pid (pids repeat across hosts). */
  private set(id: string, fields: Partial<UploadRow>, from?: readonly UploadStatus[], worker?: number | null): Promise<boolean> {
    return this.o.db.update(id, fields, from, worker, worker !== undefined && worker !== null && this.o.fetch ? UPLOAD_HOST : undefined);
  }

  private async process(id: string, signal: AbortSignal): Promise<void> {
    const row = await this.o.db.get(id);
    // Another server process on the store took it (see recover): it is theirs.
    if (!row || !['verifying', 'queued', 'ingesting'].includes(row.status) || row.worker !== process.pid || !onThisHost(row)) return;
    let file = this.o.fileOf(id);
    // Cluster mode: the transitions below hold only while the row is still this process's (see recover).
    const mine = this.o.fetch ? process.pid : undefined;
    try {
      if (this.o.fetch) {
        // The finished object, streamed to this host's disk (shared-bytes.ts says why a local copy).
        if (!await this.set(id, { status: 'verifying', stage: 'download' }, ['verifying'], mine)) await this.lost(id);
        const copy = await this.o.fetch(id);
        if (!copy) throw new UploadError('interrupted', `${row.filename}: the uploaded file is gone from the shared storage (upload ${id}); upload it again`);
        file = copy;
        signal.throwIfAborted();
      } else if (!fs.existsSync(file)) {
        throw new UploadError('interrupted', `${row.filename}: the uploaded file is gone (removed while the server was stopped?); upload it again`);
      }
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
      if (!await this.set(id, { status: 'queued', stage: 'queued', pointsTotal: v.pointCount, pointsDone: 0, warnings: v.warnings }, ['verifying'], mine)) {
        if (mine !== undefined) await this.lost(id);
        throw new UploadError('cancelled', 'cancelled');
      }
      await this.ingest(row, dataset, file, signal, mine);
    } catch (e) {
      if (e instanceof TakenOver) {
        // Its bytes are the new owner's now: only this host's copy goes.
        await this.o.removeCopy?.(id).catch(() => {});
        return;
      }
      if (this.closed && !this.cancelled.has(id)) {
        await this.o.removeCopy?.(id).catch(() => {});
        return; // the server is stopping: the next one resumes this upload
      }
      if (this.cancelled.has(id) || (e instanceof UploadError && e.code === 'cancelled')) {
        await this.o.removeFile(id).catch(() => {});
        return;
      }
      const err = e instanceof UploadError ? e : new UploadError('ingest_failed', `${row.filename}: ${asUserFile((e as Error).message, file, row.filename)}`);
      await this.set(id, { status: 'failed', stage: null, errorCode: err.code, errorMessage: err.message, pointsPerSecond: null, etaSeconds: null }, ['verifying', 'queued', 'ingesting']);
      await this.o.removeFile(id).catch(() => {});
    }
  }

  /**
   * Cluster mode: a conditional step found the row changed: cancelled (through any replica), or taken over by
   * another server that thought this one dead (then that one goes on with it, and this one leaves it alone).
   */
  private async lost(id: string): Promise<never> {
    if ((await this.o.db.get(id))?.status === 'cancelled') throw new UploadError('cancelled', 'cancelled by the user');
    throw new TakenOver(id);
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
  private async ingest(row: UploadRow, dataset: string, file: string, signal: AbortSignal, mine?: number): Promise<void> {
    const total = (await this.o.db.get(row.id))?.pointsTotal ?? 0;
    // Cluster mode: taken over meanwhile (this process was thought dead): the new owner ingests it, not this one.
    if (!await this.set(row.id, { status: 'ingesting', stage: 'scan' }, ['queued'], mine) && mine !== undefined) await this.lost(row.id);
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
  async recover(o: { everyUploading?: boolean } = {}): Promise<{ resumed: string[]; completed: string[] }> {
    const resumed: string[] = [], completed: string[] = [];
    if (this.o.finished) resumed.push(...await this.finishedElsewhere(o.everyUploading ?? false));
    const steps: UploadStatus[] = ['verifying', 'queued', 'ingesting'];
    let refreshed = false;
    for (const row of await this.o.db.withStatus(steps)) {
      if (this.closed) break;
      if (inHand.has(row.id)) continue; // this process's, in hand
      // Uploads of a live server process (another of this cluster) are theirs; a dead one's are claimed
      // by one process only (the update matches the old pid).
      if (!this.o.fetch) {
        // Another host's (a shared PostgreSQL): its bytes and its server are there.
        if (!onThisHost(row)) continue;
        if (row.worker !== null && row.worker !== process.pid && processAlive(row.worker)) continue;
        if (!await this.set(row.id, { worker: process.pid }, steps, row.worker)) continue;
      } else {
        // The bytes are in the shared storage: any replica may take it over, one only (the claim matches the row
        // as read). A pid means something on its host only: another host's server is judged by its heartbeat.
        if (onThisHost(row) ? row.worker !== null && row.worker !== process.pid && processAlive(row.worker)
          : Date.now() - Date.parse(row.updated) < (this.o.staleAfterMs ?? STALE_AFTER_MS)) continue;
        if (!await this.o.db.claim(row, steps, process.pid, UPLOAD_HOST)) continue;
      }
      // Two instances in one process (one pid: the second's claim matches the row the first just wrote) both
      // "win": the first to get here has it. Checked and marked in one synchronous step after the claim.
      if (inHand.has(row.id)) continue;
      inHand.add(row.id);
      let outcome: 'resumed' | 'completed' | 'failed';
      try {
        // Cluster mode: a dataset the dead server published a moment ago is in this replica's copy too.
        if (row.dataset && this.o.fetch && !refreshed) {
          await this.o.store.refresh();
          refreshed = true;
        }
        outcome = await this.takeOver(row);
      } finally {
        // Still in hand only when queued again (push marks it; the queue releases it at its end).
        if (!this.waiting.includes(row.id) && this.running?.id !== row.id) inHand.delete(row.id);
      }
      if (outcome === 'resumed') resumed.push(row.id);
      else if (outcome === 'completed') completed.push(row.id);
    }
    return { resumed, completed };
  }

  /** A dead server's upload, claimed: published already (its dataset names the upload), given up, or verified and ingested again. */
  private async takeOver(row: UploadRow): Promise<'resumed' | 'completed' | 'failed'> {
    const meta = row.dataset ? this.o.store.getDataset(row.dataset) : undefined;
    const isSource = (f: string): boolean => (this.o.isCopyOf ? this.o.isCopyOf(f, row.id) : f === path.resolve(this.o.fileOf(row.id)));
    if (meta && meta.sources.some(isSource)) {
      try {
        await this.published(row, row.dataset!, []);
      } catch (e) {
        console.error(`vantage uploads: upload ${row.id}: publishing its dataset failed: ${(e as Error).message}`);
      }
      void this.o.removeFile(row.id).catch(() => {});
      return 'completed';
    }
    if (row.attempts + 1 >= MAX_ATTEMPTS) {
      // A file whose ingest takes the server down with it must not do so at every start.
      await this.set(row.id, { status: 'failed', stage: null, errorCode: 'interrupted', errorMessage: `${row.filename}: the server stopped during its verification or ingest ${MAX_ATTEMPTS} times; it was given up (upload it again, or ask an administrator to look at the server's log)` });
      void this.o.removeFile(row.id).catch(() => {});
      return 'failed';
    }
    await this.set(row.id, { status: 'verifying', stage: 'verify', pointsDone: 0, pointsPerSecond: null, etaSeconds: null, attempts: row.attempts + 1 });
    this.push(row.id);
    return 'resumed';
  }

  /**
   * Cluster mode: uploads whose every byte is in the storage while their row still says 'uploading' (the server
   * that received the last byte died before it took the upload): taken like onUploadFinish does (a conditional
   * update from 'uploading': one server only), under the upload's tus lock (a PATCH in flight holds it: its
   * server finishes the upload). Rows untouched for `staleAfterMs`, and at most a day old unless `every` (at
   * start): a sweep every 30 s asks the storage about recent ones only, not about every abandoned upload.
   */
  private async finishedElsewhere(every: boolean): Promise<string[]> {
    const out: string[] = [];
    const now = Date.now(), stale = this.o.staleAfterMs ?? STALE_AFTER_MS;
    for (const row of await this.o.db.withStatus(['uploading'])) {
      if (this.closed) break;
      const age = now - Date.parse(row.updated);
      if (inHand.has(row.id) || age < stale || (!every && age > 86_400_000)) continue;
      const owner = `recover-${process.pid}-${Math.random().toString(36).slice(2)}`;
      if (!await this.o.db.lock(row.id, owner, LOCK_LEASE_MS)) continue;
      try {
        if (!await this.o.finished!(row.id).catch(() => false)) continue;
        inHand.add(row.id);
        if (await this.o.db.update(row.id, { status: 'verifying', stage: 'verify', worker: process.pid, host: UPLOAD_HOST }, ['uploading'])) {
          out.push(row.id);
          this.push(row.id);
        } else {
          inHand.delete(row.id);
        }
      } finally {
        await this.o.db.unlock(row.id, owner);
      }
    }
    return out;
  }

  /** Stops taking work and aborts the ingest in flight (its upload stays where it was: the next server resumes it). */
  async close(): Promise<void> {
    this.closed = true;
    for (const id of this.waiting) inHand.delete(id);
    this.waiting.length = 0;
    const r = this.running;
    if (r) {
      r.abort.abort(new Error('server stopping'));
      await r.done.catch(() => {});
    }
    await this.pool?.close();
  }
}
