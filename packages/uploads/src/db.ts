/**
 * The uploads database (`<storeDir>/uploads.sqlite`, WAL; or the schema `uploads` of a PostgreSQL database
 * in cluster mode, through @vantage/sql): one row per upload with who made it, what the
 * client said about it (Upload-Metadata) and where it stands (the status API). The bytes themselves are the
 * tus file store's (`files/.uploads/<id>` and its `<id>.json`; in cluster mode with an s3:// storage the shared
 * bucket's, shared-bytes.ts), so an upload survives a restart twice over: tus resumes the bytes, this row resumes
 * the verification and the ingest.
 */
import os from 'node:os';
import { SqliteDb, migrate, migrateSync, openSql, openSqliteSync, type SqlDb, type SqlValue } from '@vantage/sql';

export const UPLOAD_STATUSES = ['uploading', 'verifying', 'queued', 'ingesting', 'published', 'failed', 'cancelled'] as const;
export type UploadStatus = (typeof UPLOAD_STATUSES)[number];
/** Statuses of an upload that has not ended: its file is kept and counts against the quota. */
export const ACTIVE: readonly UploadStatus[] = ['uploading', 'verifying', 'queued', 'ingesting'];

export interface UploadRow {
  id: string;
  userId: string;
  username: string;
  filename: string;
  size: number;
  name: string | null;
  crs: string | null;
  sha256: string | null;
  workspace: string | null;
  status: UploadStatus;
  stage: string | null;
  pointsDone: number | null;
  pointsTotal: number | null;
  pointsPerSecond: number | null;
  etaSeconds: number | null;
  dataset: string | null;
  errorCode: string | null;
  errorMessage: string | null;
  warnings: string[];
  /** Pid of the server process verifying / ingesting it (`vantage serve` runs several on one store). */
  worker: number | null;
  /** Times a server started its verification and ingest over after a stop (at most MAX_ATTEMPTS). */
  attempts: number;
  /**
   * The host whose server took the upload: its bytes are in that server's store folder, and its `worker` pid
   * means something there only. With PostgreSQL, replicas on several hosts share the table; only a server of
   * this host resumes or expires it. With the bytes in the shared storage (cluster mode, s3://), any host's
   * server may: the host then only says where `worker` lives (another host's is judged by its heartbeat, the
   * row's `updated`). null: rows made before hosts were kept (this host's).
   */
  host: string | null;
  created: string;
  updated: string;
}

const SCHEMA = `CREATE TABLE IF NOT EXISTS uploads (
  id TEXT PRIMARY KEY,
  user_id TEXT NOT NULL,
  username TEXT NOT NULL,
  filename TEXT NOT NULL,
  size INTEGER NOT NULL,
  name TEXT, crs TEXT, sha256 TEXT, workspace TEXT,
  status TEXT NOT NULL,
  stage TEXT, points_done INTEGER, points_total INTEGER, points_per_second REAL, eta_seconds REAL,
  dataset TEXT,
  error_code TEXT, error_message TEXT,
  warnings TEXT NOT NULL DEFAULT '[]',
  worker INTEGER,
  attempts INTEGER NOT NULL DEFAULT 0,
  created TEXT NOT NULL,
  updated TEXT NOT NULL
);
CREATE INDEX IF NOT EXISTS uploads_user ON uploads(user_id, created);
CREATE INDEX IF NOT EXISTS uploads_status ON uploads(status);`;
/** IF NOT EXISTS: files made before migrations (user_version 0) already have the table; step 1 leaves them as they are. */
const MIGRATIONS = [
  SCHEMA, 'ALTER TABLE uploads ADD COLUMN host TEXT',
  // The tus lock across replicas (cluster mode, row-lock.ts): who holds it and until when (ms since the epoch).
  'ALTER TABLE uploads ADD COLUMN lock_owner TEXT; ALTER TABLE uploads ADD COLUMN lock_until INTEGER',
];

export const UPLOAD_HOST = os.hostname();
/** Whether a server of this host may resume, expire or ingest the upload (see UploadRow.host). */
export const onThisHost = (row: Pick<UploadRow, 'host'>): boolean => row.host === null || row.host === UPLOAD_HOST;
/** NORMAL as uploads.sqlite always had (progress rows twice a second). */
const OPEN = { schema: 'uploads', synchronous: 'normal' } as const;

const COLUMNS: Record<keyof Omit<UploadRow, 'warnings'>, string> = {
  id: 'id', userId: 'user_id', username: 'username', filename: 'filename', size: 'size', name: 'name', crs: 'crs', sha256: 'sha256',
  workspace: 'workspace', status: 'status', stage: 'stage', pointsDone: 'points_done', pointsTotal: 'points_total',
  pointsPerSecond: 'points_per_second', etaSeconds: 'eta_seconds', dataset: 'dataset', errorCode: 'error_code',
  errorMessage: 'error_message', worker: 'worker', attempts: 'attempts', host: 'host', created: 'created', updated: 'updated',
};

function fromRow(r: Record<string, unknown>): UploadRow {
  const out: Record<string, unknown> = {};
  for (const [k, c] of Object.entries(COLUMNS)) out[k] = r[c] ?? null;
  out.warnings = JSON.parse(String(r.warnings ?? '[]'));
  return out as unknown as UploadRow;
}

export class UploadsDb {
  /**
   * What another connection opens (the ingest thread's): the sqlite file, or the postgres:// URL. A URL
   * carries its password: pass it to threads of this process only, never show it (`sql.target` is shown).
   */
  readonly file: string;

  private constructor(readonly sql: SqlDb, target: string) {
    this.file = target;
  }

  /** Any database (a sqlite file or a postgres:// URL), migrated. */
  static async open(target: string): Promise<UploadsDb> {
    const sql = await openSql(target, OPEN);
    try {
      await migrate(sql, 'uploads', MIGRATIONS);
    } catch (e) {
      await sql.close();
      throw e;
    }
    return new UploadsDb(sql, target);
  }

  /** The embedded default, synchronous: a sqlite file, migrated now. */
  static openFile(file: string): UploadsDb {
    const sql = openSqliteSync(file, OPEN);
    try {
      migrateSync(sql, 'uploads', MIGRATIONS);
    } catch (e) {
      void sql.close();
      throw e;
    }
    return new UploadsDb(sql, file);
  }

  async insert(u: Pick<UploadRow, 'id' | 'userId' | 'username' | 'filename' | 'size' | 'name' | 'crs' | 'sha256' | 'workspace'>): Promise<UploadRow> {
    const now = new Date().toISOString();
    await this.sql.run(`INSERT INTO uploads (id, user_id, username, filename, size, name, crs, sha256, workspace, status, host, created, updated)
      VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, 'uploading', ?, ?, ?)`,
    [u.id, u.userId, u.username, u.filename, u.size, u.name, u.crs, u.sha256, u.workspace, UPLOAD_HOST, now, now]);
    return (await this.get(u.id))!;
  }

  async get(id: string): Promise<UploadRow | undefined> {
    const r = await this.sql.get('SELECT * FROM uploads WHERE id = ?', [id]);
    return r && fromRow(r);
  }

  /** A user's uploads (all users' for `userId` null), newest first. */
  async list(userId: string | null, limit = 200): Promise<UploadRow[]> {
    const rows = userId === null
      ? await this.sql.all('SELECT * FROM uploads ORDER BY created DESC, id LIMIT ?', [limit])
      : await this.sql.all('SELECT * FROM uploads WHERE user_id = ? ORDER BY created DESC, id LIMIT ?', [userId, limit]);
    return rows.map(fromRow);
  }

  async withStatus(statuses: readonly UploadStatus[]): Promise<UploadRow[]> {
    const rows = await this.sql.all(`SELECT * FROM uploads WHERE status IN (${statuses.map(() => '?').join(',')}) ORDER BY created, id`, statuses);
    return rows.map(fromRow);
  }

  /** Bytes the user's uploads that have not ended announced (Upload-Length): what they hold or will hold. */
  async activeBytes(userId: string): Promise<number> {
    const r = await this.sql.get<{ n: number }>(`SELECT COALESCE(SUM(size), 0) AS n FROM uploads WHERE user_id = ? AND status IN (${ACTIVE.map(() => '?').join(',')})`, [userId, ...ACTIVE]);
    return Number(r?.n ?? 0);
  }

  /**
   * Gives the upload the first dataset id of `candidates` that `taken` does not refuse and no other upload on
   * its way holds, in one write transaction: two server processes cannot reserve the same id.
   */
  reserveDataset(id: string, candidates: Iterable<string>, taken: (dataset: string) => boolean): Promise<string> {
    // The candidates are a generator: a retried (PostgreSQL) transaction must see them from the start.
    const list: string[] = [];
    const it = candidates[Symbol.iterator]();
    const at = (i: number): string | undefined => {
      while (list.length <= i) {
        const n = it.next();
        if (n.done) return undefined;
        list.push(n.value);
      }
      return list[i];
    };
    return this.sql.transaction(async (tx) => {
      const rows = await tx.all<{ dataset: string }>(`SELECT dataset FROM uploads WHERE id != ? AND dataset IS NOT NULL AND status IN ('verifying','queued','ingesting')`, [id]);
      const held = new Set(rows.map((r) => r.dataset));
      for (let i = 0; ; i++) {
        const c = at(i);
        if (c === undefined) break;
        if (held.has(c) || taken(c)) continue;
        await tx.run('UPDATE uploads SET dataset = ? WHERE id = ?', [c, id]);
        return c;
      }
      throw new Error('no dataset id left');
    });
  }

  /**
   * Sets fields; only while the status is one of `from` when given, only while `worker` is that pid (or null)
   * when given, and only while `host` is that host when given: false when the row did not match.
   */
  async update(id: string, fields: Partial<Omit<UploadRow, 'id' | 'created'>>, from?: readonly UploadStatus[], worker?: number | null, host?: string): Promise<boolean> {
    const sets: string[] = [];
    const vals: SqlValue[] = [];
    for (const [k, v] of Object.entries(fields)) {
      if (k === 'warnings') { sets.push('warnings = ?'); vals.push(JSON.stringify(v)); continue; }
      const c = COLUMNS[k as keyof typeof COLUMNS];
      if (!c) continue;
      sets.push(`${c} = ?`);
      vals.push(v as SqlValue);
    }
    sets.push('updated = ?');
    vals.push(new Date().toISOString());
    let where = from ? ` AND status IN (${from.map(() => '?').join(',')})` : '';
    // IS NOT DISTINCT FROM: sqlite's `IS`, in both dialects (a null worker matches a null one).
    if (worker !== undefined) where += ' AND worker IS NOT DISTINCT FROM ?';
    if (host !== undefined) where += ' AND host = ?';
    const r = await this.sql.run(`UPDATE uploads SET ${sets.join(', ')} WHERE id = ?${where}`, [...vals, id, ...(from ?? []), ...(worker !== undefined ? [worker] : []), ...(host !== undefined ? [host] : [])]);
    return r.changes > 0;
  }

  /**
   * Takes over an upload another server process left (cluster mode, recover): its worker and host become the caller's,
   * only while the row is still exactly as read (status one of `from`, the same worker, host and last update), so of
   * two processes that try at once one wins, and a row its owner touched since (a heartbeat, a progress write) stays
   * its owner's. False when the row had changed.
   */
  async claim(row: Pick<UploadRow, 'id' | 'worker' | 'host' | 'updated'>, from: readonly UploadStatus[], worker: number, host: string): Promise<boolean> {
    const r = await this.sql.run(`UPDATE uploads SET worker = ?, host = ?, updated = ? WHERE id = ? AND status IN (${from.map(() => '?').join(',')})
      AND worker IS NOT DISTINCT FROM ? AND host IS NOT DISTINCT FROM ? AND updated = ?`,
    [worker, host, new Date().toISOString(), row.id, ...from, row.worker, row.host, row.updated]);
    return r.changes > 0;
  }

  /**
   * Takes or renews the tus lock of an upload for `leaseMs` (row-lock.ts): true when `owner` holds it now (it was
   * free, ran out, or was `owner`'s already). An upload without a row has nothing to share: taken.
   */
  async lock(id: string, owner: string, leaseMs: number): Promise<boolean> {
    const now = Date.now();
    const r = await this.sql.run('UPDATE uploads SET lock_owner = ?, lock_until = ? WHERE id = ? AND (lock_owner IS NULL OR lock_owner = ? OR lock_until < ?)', [owner, now + leaseMs, id, owner, now]);
    if (r.changes > 0) return true;
    return !(await this.sql.get('SELECT 1 AS x FROM uploads WHERE id = ?', [id]));
  }

  /** Gives the tus lock back (only `owner`'s). */
  async unlock(id: string, owner: string): Promise<void> {
    await this.sql.run('UPDATE uploads SET lock_owner = NULL, lock_until = NULL WHERE id = ? AND lock_owner = ?', [id, owner]);
  }

  /** Marks the uploads a server process is verifying or ingesting as alive (cluster mode: `updated` is their heartbeat). */
  async heartbeat(worker: number, host: string): Promise<number> {
    const r = await this.sql.run(`UPDATE uploads SET updated = ? WHERE worker = ? AND host = ? AND status IN ('verifying','queued','ingesting')`, [new Date().toISOString(), worker, host]);
    return r.changes;
  }

  /**
   * An upload's status now, synchronously, where the database can answer so (sqlite: the ingest's progress
   * callback, which is synchronous, stops at the very step after a cancel, as it always has); `undefined`
   * where it cannot (PostgreSQL: progressWriter finds the cancel with its next write instead). null: no row.
   */
  statusNow(id: string): UploadStatus | null | undefined {
    if (!(this.sql instanceof SqliteDb)) return undefined;
    const r = this.sql.raw.prepare('SELECT status FROM uploads WHERE id = ?').get(id) as { status: UploadStatus } | undefined;
    return r ? r.status : null;
  }

  close(): Promise<void> {
    return this.sql.close();
  }
}
