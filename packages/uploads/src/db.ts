/**
 * The uploads database (`<storeDir>/uploads.sqlite`, WAL): one row per upload with who made it, what the
 * client said about it (Upload-Metadata) and where it stands (the status API). The bytes themselves are the
 * tus file store's (`files/.uploads/<id>` and its `<id>.json`), so an upload survives a restart twice over:
 * tus resumes the bytes, this row resumes the verification and the ingest.
 */
import Database from 'better-sqlite3';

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

const COLUMNS: Record<keyof Omit<UploadRow, 'warnings'>, string> = {
  id: 'id', userId: 'user_id', username: 'username', filename: 'filename', size: 'size', name: 'name', crs: 'crs', sha256: 'sha256',
  workspace: 'workspace', status: 'status', stage: 'stage', pointsDone: 'points_done', pointsTotal: 'points_total',
  pointsPerSecond: 'points_per_second', etaSeconds: 'eta_seconds', dataset: 'dataset', errorCode: 'error_code',
  errorMessage: 'error_message', worker: 'worker', attempts: 'attempts', created: 'created', updated: 'updated',
};

function fromRow(r: Record<string, unknown>): UploadRow {
  const out: Record<string, unknown> = {};
  for (const [k, c] of Object.entries(COLUMNS)) out[k] = r[c] ?? null;
  out.warnings = JSON.parse(String(r.warnings ?? '[]'));
  return out as unknown as UploadRow;
}

export class UploadsDb {
  readonly db: Database.Database;

  constructor(readonly file: string) {
    this.db = new Database(file);
    this.db.pragma('journal_mode = WAL');
    this.db.pragma('synchronous = NORMAL');
    this.db.pragma('busy_timeout = 5000');
    this.db.exec(SCHEMA);
  }

  insert(u: Pick<UploadRow, 'id' | 'userId' | 'username' | 'filename' | 'size' | 'name' | 'crs' | 'sha256' | 'workspace'>): UploadRow {
    const now = new Date().toISOString();
    this.db.prepare(`INSERT INTO uploads (id, user_id, username, filename, size, name, crs, sha256, workspace, status, created, updated)
      VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, 'uploading', ?, ?)`)
      .run(u.id, u.userId, u.username, u.filename, u.size, u.name, u.crs, u.sha256, u.workspace, now, now);
    return this.get(u.id)!;
  }

  get(id: string): UploadRow | undefined {
    const r = this.db.prepare('SELECT * FROM uploads WHERE id = ?').get(id) as Record<string, unknown> | undefined;
    return r && fromRow(r);
  }

  /** A user's uploads (all users' for `userId` null), newest first. */
  list(userId: string | null, limit = 200): UploadRow[] {
    const rows = userId === null
      ? this.db.prepare('SELECT * FROM uploads ORDER BY created DESC, id LIMIT ?').all(limit)
      : this.db.prepare('SELECT * FROM uploads WHERE user_id = ? ORDER BY created DESC, id LIMIT ?').all(userId, limit);
    return (rows as Record<string, unknown>[]).map(fromRow);
  }

  withStatus(statuses: readonly UploadStatus[]): UploadRow[] {
    const rows = this.db.prepare(`SELECT * FROM uploads WHERE status IN (${statuses.map(() => '?').join(',')}) ORDER BY created, id`).all(...statuses);
    return (rows as Record<string, unknown>[]).map(fromRow);
  }

  /** Bytes the user's uploads that have not ended announced (Upload-Length): what they hold or will hold. */
  activeBytes(userId: string): number {
    return Number(this.db.prepare(`SELECT COALESCE(SUM(size), 0) FROM uploads WHERE user_id = ? AND status IN (${ACTIVE.map(() => '?').join(',')})`).pluck().get(userId, ...ACTIVE));
  }

  /**
   * Gives the upload the first dataset id of `candidates` that `taken` does not refuse and no other upload on
   * its way holds, in one immediate transaction: two server processes cannot reserve the same id.
   */
  reserveDataset(id: string, candidates: Iterable<string>, taken: (dataset: string) => boolean): string {
    return this.db.transaction(() => {
      const held = new Set(this.db.prepare(`SELECT dataset FROM uploads WHERE id != ? AND dataset IS NOT NULL AND status IN ('verifying','queued','ingesting')`).pluck().all(id) as string[]);
      for (const c of candidates) {
        if (held.has(c) || taken(c)) continue;
        this.db.prepare('UPDATE uploads SET dataset = ? WHERE id = ?').run(c, id);
        return c;
      }
      throw new Error('no dataset id left');
    }).immediate();
  }

  /**
   * Sets fields; only while the status is one of `from` when given, and only while `worker` is that pid
   * (or null) when given: false when the row did not match.
   */
  update(id: string, fields: Partial<Omit<UploadRow, 'id' | 'created'>>, from?: readonly UploadStatus[], worker?: number | null): boolean {
    const sets: string[] = [];
    const vals: unknown[] = [];
    for (const [k, v] of Object.entries(fields)) {
      if (k === 'warnings') { sets.push('warnings = ?'); vals.push(JSON.stringify(v)); continue; }
      const c = COLUMNS[k as keyof typeof COLUMNS];
      if (!c) continue;
      sets.push(`${c} = ?`);
      vals.push(v);
    }
    sets.push('updated = ?');
    vals.push(new Date().toISOString());
    let where = from ? ` AND status IN (${from.map(() => '?').join(',')})` : '';
    if (worker !== undefined) where += ' AND worker IS ?';
    return this.db.prepare(`UPDATE uploads SET ${sets.join(', ')} WHERE id = ?${where}`).run(...vals, id, ...(from ?? []), ...(worker !== undefined ? [worker] : [])).changes > 0;
  }

  close(): void {
    this.db.close();
  }
}
