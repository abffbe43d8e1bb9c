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
  created TEXT NOT NULL,
  updated TEXT NOT NULL
);
CREATE INDEX IF NOT EXISTS uploads_user ON uploads(user_id, created);
CREATE INDEX IF NOT EXISTS uploads_status ON uploads(status);`;

const COLUMNS: Record<keyof Omit<UploadRow, 'warnings'>, string> = {
  id: 'id', userId: 'user_id', username: 'username', filename: 'filename', size: 'size', name: 'name', crs: 'crs', sha256: 'sha256',
  workspace: 'workspace', status: 'status', stage: 'stage', pointsDone: 'points_done', pointsTotal: 'points_total',
  pointsPerSecond: 'points_per_second', etaSeconds: 'eta_seconds', dataset: 'dataset', errorCode: 'error_code',
  errorMessage: 'error_message', created: 'created', updated: 'updated',
};

function fromRow(r: Record<string, unknown>): UploadRow {
  const out: Record<string, unknown> = {};
  for (const [k, c] of Object.entries(COLUMNS)) out[k] = r[c] ?? null;
  out.warnings = JSON.parse(String(r.warnings ?? '[]'));
  return out as unknown as UploadRow;
}

export class UploadsDb {
  readonly db: Database.Database;

  constructor(file: string) {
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

  /** Dataset ids that uploads not ended or published hold (reserved while their ingest has not published yet). */
  reservedDatasets(): Set<string> {
    return new Set((this.db.prepare(`SELECT dataset FROM uploads WHERE dataset IS NOT NULL AND status IN ('verifying','queued','ingesting')`).pluck().all() as string[]));
  }

  /** Sets fields; `status` changes only from one of `from` when given (false when it was not). */
  update(id: string, fields: Partial<Omit<UploadRow, 'id' | 'created'>>, from?: readonly UploadStatus[]): boolean {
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
    const where = from ? ` AND status IN (${from.map(() => '?').join(',')})` : '';
    return this.db.prepare(`UPDATE uploads SET ${sets.join(', ')} WHERE id = ?${where}`).run(...vals, id, ...(from ?? [])).changes > 0;
  }

  close(): void {
    this.db.close();
  }
}
