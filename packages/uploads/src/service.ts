/**
 * The tus side of uploads: the @tus/server instance over a @tus/file-store in `<store>/files/.uploads`
 * (its persistent per-upload `<id>.json`, so HEAD gives the offset after a restart), and the checks every
 * tus request passes first, in this package's code so that their answers are the API's JSON errors: who
 * asks (the server's principal: session cookie + X-CSRF-Token, or a Bearer token), the metadata, the
 * size limit and the user's quota.
 *
 * `files/.uploads` is no user's folder (user names cannot start with "."), so no user's process inputs can
 * name it; the store's static routes serve nothing under files/.
 */
import fs from 'node:fs';
import type { IncomingMessage, ServerResponse } from 'node:http';
import path from 'node:path';
import type { Server, Upload } from '@tus/server';
import { HttpError, type AccessControl, type Principal } from '@vantage/access';
import { folderBytes } from '@vantage/processes';
import { CrsOverrideError, resolveCrsOverride, type Store } from '@vantage/store';
import { ACTIVE, UPLOAD_HOST, UploadsDb, onThisHost, type UploadRow } from './db.ts';
import { HEARTBEAT_MS, IngestQueue, TAKE_OVER_EVERY_MS, holdUpload, releaseUpload } from './queue.ts';
import { UploadRowLocker } from './row-lock.ts';
import { SharedUploadBytes, sharedStorageTarget } from './shared-bytes.ts';

export const DEFAULT_MAX_UPLOAD_BYTES = 100 * 2 ** 30;
export const DEFAULT_UPLOAD_QUOTA_BYTES = 10 * 2 ** 30;
export const DEFAULT_EXPIRE_AFTER_MS = 7 * 24 * 3600_000;
/** The folder of the uploads' bytes inside the store's files/. */
export const UPLOADS_FOLDER = '.uploads';
/** Cluster mode: an ended upload's objects still in the storage after this long are removed (sweepLeftovers). */
export const LEFTOVER_AGE_MS = 3600_000;

export interface UploadsOptions {
  store: Store;
  storeDir: string;
  access: AccessControl;
  /**
   * Bytes a user (not an administrator) may hold in their folder files/<username> and their unfinished
   * uploads together (each counted at its Upload-Length from its creation). Default 10 GiB.
   */
  quotaBytes?: number;
  /** Largest single upload (Upload-Length), bytes. Default 100 GiB. */
  maxUploadBytes?: number;
  /** Worker threads and memory budget of each ingest (default: the ingest's own). */
  ingestWorkers?: number;
  ingestMemory?: number;
  /**
   * An upload that received no bytes for this long is given up (status cancelled, error `expired`): its
   * bytes are removed and its quota freed. Checked at start and every hour. Default 7 days.
   */
  expireAfterMs?: number;
  /** The uploads database, opened (UploadsDb.open: PostgreSQL in cluster mode); closed with the service. Default `<storeDir>/uploads.sqlite`. */
  db?: UploadsDb;
  /**
   * Cluster mode (openServer's --storage / --db): the ingest thread publishes through `Store.connect` with these
   * (payloads into the shared storage, catalog rows into PostgreSQL), so every replica serves the upload; the S3
   * credentials come from the environment, as the server's. Unset: `Store.open` of the store folder, as always.
   */
  cluster?: { storage?: string; db?: string; redis?: string };
  /**
   * Cluster mode with an s3:// storage: an upload being verified or ingested by a server of another host is taken
   * over when its row was not touched for this long (the servers mark theirs every HEARTBEAT_MS). Default STALE_AFTER_MS.
   */
  staleAfterMs?: number;
  /**
   * Cluster mode with an s3:// storage: how often this server looks for uploads a stopped server left in
   * verification or ingest and takes them over (besides at start). Default TAKE_OVER_EVERY_MS; 0: at start only.
   */
  takeOverEveryMs?: number;
  /** Cluster mode with an s3:// storage: how often this server marks the uploads it holds as alive. Default HEARTBEAT_MS. */
  heartbeatMs?: number;
}

/** What the client said at creation, checked, waiting for tus to name the upload. */
interface Pending {
  user: NonNullable<Principal['user']>;
  size: number;
  filename: string;
  name: string | null;
  crs: string | null;
  sha256: string | null;
  workspace: string | null;
  /** Its id, once tus named it (onUploadCreate). */
  id?: string;
}

const FILENAME_RE = /\.(las|laz)$/i;
export const UPLOAD_ID_RE = /^[0-9a-f]{32}$/;

/** The Node request behind a tus (web) Request: srvx keeps it as runtime.node.req. */
function nodeRequest(req: unknown): IncomingMessage | undefined {
  const r = req as { runtime?: { node?: { req?: IncomingMessage } }; node?: { req?: IncomingMessage } };
  return r.runtime?.node?.req ?? r.node?.req;
}

/**
 * tus writes its error bodies as a web Response with a text body (text/plain) and no hook for its headers: the
 * JSON error's Content-Type (and no-store) are put in where the response's head is written.
 */
function jsonHeaders(res: ServerResponse): void {
  const writeHead = res.writeHead.bind(res) as (...a: unknown[]) => ServerResponse;
  const fix = (h: unknown): unknown => {
    if (!Array.isArray(h)) return h;
    const out: string[] = [];
    for (let i = 0; i + 1 < h.length; i += 2) if (!/^(content-type|cache-control)$/i.test(String(h[i]))) out.push(String(h[i]), String(h[i + 1]));
    return [...out, 'Content-Type', 'application/json; charset=utf-8', 'Cache-Control', 'no-store'];
  };
  res.writeHead = ((...args: unknown[]) => writeHead(...args.map(fix))) as ServerResponse['writeHead'];
}

/** The shared storage failed under a request about an upload: 503, naming it and what the storage said (one line). */
function storageUnavailable(row: Pick<UploadRow, 'id' | 'filename'> | null, e: unknown, what = row ? `upload ${row.id} (${row.filename})` : 'the upload'): HttpError {
  return new HttpError(503, 'storage_unavailable', `${what}: the shared storage failed (${storageSaid(e)}); try again: resume at the offset HEAD gives`, row ? { upload: row.id } : {});
}

/** What the storage (the AWS SDK) said, on one line: never its stack. */
function storageSaid(e: unknown): string {
  const err = e as { name?: string; message?: string; code?: string };
  return `${err?.name && err.name !== 'Error' ? `${err.name}: ` : ''}${String(err?.message || err?.code || e).split('\n')[0]}`;
}

const meta = (field: string, problem: string) => new HttpError(400, 'bad_request', `Upload-Metadata ${field}: ${problem}`);

export class Uploads {
  readonly db: UploadsDb;
  readonly queue: IngestQueue;
  /** The tus server, made at the first upload request (its modules cost a server start 0.3 s otherwise). */
  private tusServer: Promise<Server> | undefined;
  readonly directory: string;
  readonly quotaBytes: number;
  readonly maxUploadBytes: number;
  private readonly pending = new WeakMap<IncomingMessage, Pending>();
  /** The upload a PATCH or HEAD is for (its errors name it). */
  private readonly transfers = new WeakMap<IncomingMessage, UploadRow>();
  private expiryTimer: NodeJS.Timeout | undefined;
  private heartbeatTimer: NodeJS.Timeout | undefined;
  /**
   * Cluster mode with an s3:// storage: the bytes in the shared object storage (shared-bytes.ts), so any replica
   * serves any upload. null: `files/.uploads` of this store folder, as always.
   */
  readonly shared: SharedUploadBytes | null;

  constructor(readonly o: UploadsOptions) {
    this.directory = path.join(o.storeDir, 'files', UPLOADS_FOLDER);
    fs.mkdirSync(this.directory, { recursive: true });
    this.quotaBytes = o.quotaBytes ?? DEFAULT_UPLOAD_QUOTA_BYTES;
    this.maxUploadBytes = o.maxUploadBytes ?? DEFAULT_MAX_UPLOAD_BYTES;
    const target = sharedStorageTarget(o.cluster?.storage);
    this.shared = target ? new SharedUploadBytes(o.cluster!.storage!, target, o.storeDir) : null;
    this.db = o.db ?? UploadsDb.openFile(path.join(o.storeDir, 'uploads.sqlite'));
    const shared = this.shared;
    this.queue = new IngestQueue({
      db: this.db, store: o.store, storeDir: o.storeDir, access: o.access,
      fileOf: (id) => this.fileOf(id), removeFile: (id) => this.removeFile(id),
      workers: o.ingestWorkers, memory: o.ingestMemory, cluster: o.cluster,
      ...(shared ? {
        fetch: (id: string) => shared.download(id), finished: (id: string) => shared.finished(id), removeCopy: async (id: string) => shared.removeCopy(id),
        isCopyOf: (f: string, id: string) => shared.isCopyOf(f, id), staleAfterMs: o.staleAfterMs,
      } : {}),
    });
  }

  /** The API's upload id of a tus id (cluster mode: the datastore's ids are object keys). */
  private apiId(tusId: string): string {
    return this.shared?.idOf(tusId) ?? tusId;
  }

  /** The @tus/server instance over the file store in files/.uploads (made once, on first use). */
  private tus(): Promise<Server> {
    this.tusServer ??= (async () => {
      const shared = this.shared;
      const [{ Server, ERRORS }, datastore] = await Promise.all([
        import('@tus/server'),
        shared ? shared.datastore() : import('@tus/file-store').then(({ FileStore }) => new FileStore({ directory: this.directory })),
      ]);
      return new Server({
        path: '/api/uploads',
        datastore,
        relativeLocation: true,
        // Cluster mode: the lock of an upload is its row's (any replica may get its next request).
        ...(shared ? { ...shared.tusOptions(), locker: new UploadRowLocker(this.db, (t) => this.apiId(t), ERRORS.ERR_LOCK_TIMEOUT), onResponseError: (req, err) => this.storageError(req, err) } : {}),
        // Same origin only: no CORS headers (the server's guard refuses cross-origin writes anyway).
        allowedOrigins: [],
        maxSize: this.maxUploadBytes,
        disableTerminationForFinishedUploads: true,
        onUploadCreate: async (req, upload) => {
          const node = nodeRequest(req);
          const p = node && this.pending.get(node);
          if (!p) throw { status_code: 500, body: 'upload created outside the API\n' };
          p.id = this.apiId(upload.id);
          await this.db.insert({ id: this.apiId(upload.id), userId: p.user.id, username: p.user.username, filename: p.filename, size: p.size, name: p.name, crs: p.crs, sha256: p.sha256, workspace: p.workspace });
          return { metadata: upload.metadata };
        },
        onUploadFinish: async (_req, upload: Upload) => {
          const id = this.apiId(upload.id);
          // Cluster mode: the replica that received the last byte takes it, whichever made it (host: its pid is this host's).
          holdUpload(id);
          if (await this.db.update(id, { status: 'verifying', stage: 'verify', worker: process.pid, ...(shared ? { host: UPLOAD_HOST } : {}) }, ['uploading'])) this.queue.push(id);
          else releaseUpload(id);
          return {};
        },
      });
    })();
    return this.tusServer;
  }

  fileOf(id: string): string {
    return path.join(this.directory, id);
  }

  /** Bytes received so far (the file's size: what tus reports as the offset; cluster mode: what the storage holds). */
  async offsetOf(row: UploadRow): Promise<number> {
    if (row.status !== 'uploading') return row.size;
    if (this.shared) {
      try {
        return await this.shared.offset(row.id);
      } catch (e) {
        throw storageUnavailable(row, e);
      }
    }
    try {
      return fs.statSync(this.fileOf(row.id)).size;
    } catch {
      return 0;
    }
  }

  /** Removes an upload's bytes (cluster mode: its objects in the shared storage and this host's copy). */
  async removeFile(id: string): Promise<void> {
    if (!UPLOAD_ID_RE.test(id)) return;
    if (this.shared) return this.shared.remove(id);
    fs.rmSync(this.fileOf(id), { force: true });
    fs.rmSync(`${this.fileOf(id)}.json`, { force: true });
  }

  /**
   * Cluster mode: what tus answers when the shared storage failed under a request (unreachable, refusing): a 503
   * with the API's JSON error naming the upload, instead of tus's 500 text. tus's own answers (404, 409, 413…) stay.
   */
  private async storageError(req: unknown, err: Error | { status_code: number; body: string }): Promise<{ status_code: number; body: string } | undefined> {
    if (typeof (err as { status_code?: unknown }).status_code === 'number') return undefined;
    const node = nodeRequest(req);
    const row = node && this.transfers.get(node);
    const p = node && this.pending.get(node);
    const what = row ? `upload ${row.id} (${row.filename})` : p?.id ? `upload ${p.id} (${p.filename})` : p ? `the new upload of ${p.filename}` : 'the upload';
    const e = storageUnavailable(row ?? (p?.id ? { id: p.id, filename: p.filename } : null), err, what);
    if (p?.id && !row) {
      // The creation failed after its row was made (tus makes the objects after onUploadCreate): it ends here,
      // holding no quota, rather than waiting a week for its expiry.
      await this.db.update(p.id, { status: 'failed', errorCode: 'interrupted', errorMessage: `${p.filename}: the shared storage failed when the upload was created (${storageSaid(err)}); start it again` }, ['uploading']).catch(() => false);
    }
    const res = (req as { runtime?: { node?: { res?: ServerResponse } } }).runtime?.node?.res;
    if (res) jsonHeaders(res);
    return { status_code: e.status, body: JSON.stringify({ error: { code: e.code, message: e.message, ...e.extra } }) };
  }

  /** Bytes that count against the user's quota: their folder and their unfinished uploads. */
  async usedBytes(user: Pending['user']): Promise<number> {
    return folderBytes(path.join(this.o.storeDir, 'files', user.username), this.quotaBytes) + (await this.db.activeBytes(user.id));
  }

  /** The upload as its uploader (or an administrator) may see it; otherwise the same 404 as for none. */
  async visible(p: Principal, id: string): Promise<UploadRow> {
    const row = UPLOAD_ID_RE.test(id) ? await this.db.get(id) : undefined;
    if (!row || !p.user || (row.userId !== p.user.id && p.user.role !== 'admin')) throw new HttpError(404, 'not_found', `no upload ${id}`);
    return row;
  }

  /** POST /api/uploads (tus creation): checks the request, then lets tus create the upload. */
  async create(req: IncomingMessage, res: ServerResponse, p: Principal): Promise<void> {
    const user = p.user!;
    if (req.headers['upload-defer-length'] !== undefined) throw new HttpError(400, 'bad_request', 'Upload-Defer-Length: uploads must announce their size (Upload-Length), which the quota is checked against');
    const lengthHeader = req.headers['upload-length'];
    const size = typeof lengthHeader === 'string' && /^\d{1,16}$/.test(lengthHeader) ? Number(lengthHeader) : NaN;
    if (!Number.isSafeInteger(size)) throw new HttpError(400, 'bad_request', 'Upload-Length: the size of the file in bytes is required (a non-negative integer)');
    if (size > this.maxUploadBytes) throw new HttpError(413, 'payload_too_large', `Upload-Length: ${size} bytes is more than the largest upload this server takes (${this.maxUploadBytes} bytes)`, { maxUploadBytes: this.maxUploadBytes });
    let md: Record<string, string | null>;
    const { Metadata } = await import('@tus/server');
    try {
      const h = req.headers['upload-metadata'];
      md = typeof h === 'string' && h.trim() ? Metadata.parse(h) : {};
    } catch {
      throw new HttpError(400, 'bad_request', 'Upload-Metadata: not valid tus metadata (comma-separated "key base64value" pairs)');
    }
    const text = (k: string): string | null => (typeof md[k] === 'string' && md[k]!.trim() ? md[k]!.trim() : null);
    const filename = text('filename')?.split(/[\\/]/).pop() ?? '';
    if (!filename) throw meta('filename', 'the name of the file is required (e.g. survey.laz)');
    if (filename.length > 255) throw meta('filename', 'longer than 255 characters');
    if (!FILENAME_RE.test(filename)) throw meta('filename', `"${filename}" is not a .las or .laz file`);
    const name = text('name');
    if (name && name.length > 200) throw meta('name', 'longer than 200 characters');
    const crs = text('crs');
    if (crs) {
      try {
        resolveCrsOverride(crs, 'Upload-Metadata crs');
      } catch (e) {
        if (e instanceof CrsOverrideError) throw new HttpError(400, 'bad_request', e.message);
        throw e;
      }
    }
    const sha256 = text('sha256')?.toLowerCase() ?? null;
    if (sha256 && !/^[0-9a-f]{64}$/.test(sha256)) throw meta('sha256', 'must be the 64 hexadecimal digits of the file\'s SHA-256');
    const workspace = text('workspace');
    if (workspace) {
      try {
        await this.o.access.workspaces.require(p, workspace, 'owner');
      } catch (e) {
        if (e instanceof HttpError) throw new HttpError(e.status, e.code, `Upload-Metadata workspace: ${e.message} (adding datasets to a workspace needs its owner)`);
        throw e;
      }
    }
    await this.checkQuota(user, size);
    this.pending.set(req, { user, size, filename, name, crs, sha256, workspace });
    await (await this.tus()).handle(req, res);
  }

  /** 413 when `extra` more bytes would take a user (not an administrator) over the quota. */
  async checkQuota(user: Pending['user'], extra: number): Promise<void> {
    if (user.role === 'admin' || this.quotaBytes === Infinity) return;
    const used = await this.usedBytes(user);
    if (used + extra > this.quotaBytes) {
      const what = extra ? `uploading ${extra} bytes would take you over your quota of ${this.quotaBytes} bytes: your files and unfinished uploads hold ${used}`
        : `your files and unfinished uploads hold ${used} bytes, over your quota of ${this.quotaBytes}`;
      throw new HttpError(413, 'payload_too_large', `${what}; delete files or cancel uploads first`, { quotaBytes: this.quotaBytes, usedBytes: used });
    }
  }

  /** PATCH and HEAD /api/uploads/:id: the uploader's own upload only, still receiving bytes (PATCH), within the quota. */
  async transfer(req: IncomingMessage, res: ServerResponse, p: Principal, id: string): Promise<void> {
    const row = await this.visible(p, id);
    if (row.userId !== p.user!.id) throw new HttpError(404, 'not_found', `no upload ${id}`);
    if (req.method === 'HEAD' && row.status !== 'uploading' && (this.shared || !fs.existsSync(this.fileOf(id)))) {
      // Its bytes are gone with its end. Published: every byte had arrived (a client resuming it is done,
      // and must not start it again); failed or cancelled: gone (a tus client then starts a new upload).
      // Cluster mode: answered from the row whatever the storage holds (one answer on every replica).
      const whole = row.status === 'published' || (this.shared !== null && ACTIVE.includes(row.status));
      res.statusCode = whole ? 200 : 404;
      res.setHeader('Tus-Resumable', '1.0.0');
      res.setHeader('Cache-Control', 'no-store');
      if (whole) { res.setHeader('Upload-Offset', String(row.size)); res.setHeader('Upload-Length', String(row.size)); }
      res.end();
      return;
    }
    if (req.method === 'PATCH') {
      if (row.status !== 'uploading') throw new HttpError(409, 'conflict', `upload ${id} (${row.filename}) is ${row.status}: it takes no more bytes`);
      // Reserved at creation; checked again in case the user's folder grew meanwhile.
      await this.checkQuota(p.user!, 0);
    }
    this.transfers.set(req, row);
    await (await this.tus()).handle(req, res);
    // Cluster mode: the row's last update is the upload's last write (expiry reads it; no replica's disk has it).
    if (this.shared && req.method === 'PATCH') await this.db.update(id, {}, ['uploading']).catch(() => false);
  }

  /** Uploads a previous server left unfinished: verified and ingested again (see IngestQueue.recover). */
  async recover(): Promise<{ resumed: string[]; completed: string[] }> {
    await this.expire();
    this.expiryTimer ??= setInterval(() => void this.expire().catch((e: Error) => console.error(`vantage uploads: expiring old uploads failed: ${e.message}`)), 3600_000).unref();
    if (this.shared && !this.heartbeatTimer) {
      // Cluster mode: this server's uploads in hand are marked alive, and those of a server that died (on any host:
      // the bytes are shared) are taken over while this one runs, not only at its next start.
      const every = this.o.takeOverEveryMs ?? TAKE_OVER_EVERY_MS;
      let last = Date.now(), sweeping = false;
      this.heartbeatTimer = setInterval(() => {
        void this.db.heartbeat(process.pid, UPLOAD_HOST).catch((e: Error) => console.error(`vantage uploads: heartbeat failed: ${e.message}`));
        if (every > 0 && !sweeping && Date.now() - last >= every) {
          sweeping = true;
          void this.queue.recover().finally(() => {
            sweeping = false;
            last = Date.now();
          }).then((r) => {
            if (r.resumed.length || r.completed.length) console.error(`vantage uploads: took over the upload(s) of a stopped server: ${[...r.resumed, ...r.completed].join(', ')}`);
          }, (e: Error) => console.error(`vantage uploads: taking over stopped servers' uploads failed: ${e.message}`));
        }
      }, this.o.heartbeatMs ?? HEARTBEAT_MS).unref();
    }
    return this.queue.recover({ everyUploading: true });
  }

  /** Gives up uploads that received no bytes for `expireAfterMs` (their file's last write); returns their ids. */
  async expire(now = Date.now()): Promise<string[]> {
    const after = this.o.expireAfterMs ?? DEFAULT_EXPIRE_AFTER_MS;
    const out: string[] = [];
    for (const row of await this.db.withStatus(['uploading'])) {
      let last: number;
      if (this.shared) {
        // The bytes are shared: any replica expires it; its row's last update is its last PATCH (transfer).
        last = Date.parse(row.updated);
      } else {
        if (!onThisHost(row)) continue; // its bytes are in another host's server folder
        try { last = fs.statSync(this.fileOf(row.id)).mtimeMs; } catch { last = Date.parse(row.created); }
      }
      if (now - last <= after) continue;
      const days = Math.round((after / 86_400_000) * 10) / 10;
      if (!await this.db.update(row.id, { status: 'cancelled', errorCode: 'expired', errorMessage: `${row.filename}: no bytes arrived for ${days} days: the upload was given up; start it again` }, ['uploading'])) continue;
      await this.removeFile(row.id).catch((e: Error) => console.error(`vantage uploads: removing expired upload ${row.id} failed: ${e.message}`));
      out.push(row.id);
    }
    if (this.shared) await this.sweepLeftovers(now);
    return out;
  }

  /**
   * Cluster mode: objects of uploads that have ended (or have no row) left in the storage by a removal that failed
   * (the storage was down when the upload ended) are removed once an hour old; returns their upload ids.
   */
  async sweepLeftovers(now = Date.now()): Promise<string[]> {
    if (!this.shared) return [];
    const out: string[] = [];
    for (const [id, modified] of await this.shared.stored()) {
      if (now - modified < LEFTOVER_AGE_MS) continue;
      const row = await this.db.get(id);
      if (row && ACTIVE.includes(row.status)) continue;
      await this.shared.remove(id);
      out.push(id);
    }
    return out;
  }

  async close(): Promise<void> {
    clearInterval(this.expiryTimer);
    clearInterval(this.heartbeatTimer);
    await this.queue.close();
    await this.shared?.close();
    await this.db.close();
  }
}
