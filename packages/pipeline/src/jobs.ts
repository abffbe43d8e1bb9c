/**
 * Jobs: pipeline runs persisted in a database (state, progress, results), so they survive the process: the
 * store's `jobs.sqlite` by default, or the schema `jobs` of a PostgreSQL database (cluster mode). A job
 * left running by a process that died (crash, kill, restart) is resumed by the next JobManager that calls
 * `recover()` — rerun from the start, which is safe because writers publish only on success — or marked
 * failed once it ran out of attempts. Controls (pause/resume/stop) go through the database, so any process
 * sharing it (e.g. `vantage serve --workers`, or replicas on other hosts) can steer a job another one runs.
 * Whether a job's process is gone: its pid on the same host; on another host, a heartbeat older than
 * `staleMs` (a pid means nothing across hosts).
 */
import { randomUUID } from 'node:crypto';
import os from 'node:os';
import { isPostgresUrl, migrate, migrateSync, openSql, openSqliteSync, type SqlDb } from '@vantage/sql';
import type { Engine, PipelineRun, RunProgress, RunSummary } from './engine.ts';
import { processAlive } from '@vantage/store';

export type JobState = 'accepted' | 'running' | 'paused' | 'successful' | 'failed' | 'dismissed';
export const FINAL_STATES: readonly JobState[] = ['successful', 'failed', 'dismissed'];

export interface JobRecord {
  id: string;
  processId: string;
  state: JobState;
  /** Human-readable status line. */
  message: string;
  /** 0..100 */
  progress: number;
  /** The plan as run (settings applied). */
  plan: unknown;
  inputs: Record<string, unknown>;
  /** Live per-node progress (last persisted). */
  detail: RunProgress | null;
  results: Record<string, Record<string, unknown>> | null;
  created: string;
  started: string | null;
  finished: string | null;
  updated: string;
  attempts: number;
  /** Who started it (user id), when the server knows. */
  owner: string | null;
}

interface Row {
  id: string; process_id: string; state: JobState; message: string; progress: number; plan: string; inputs: string;
  detail: string | null; results: string | null; created: string; started: string | null; finished: string | null;
  updated: string; attempts: number; owner: string | null; pid: number | null; heartbeat: number | null; control: string | null;
  host: string | null;
}

const MIGRATIONS = [
  `CREATE TABLE IF NOT EXISTS pipeline_jobs (
     id TEXT PRIMARY KEY,
     process_id TEXT NOT NULL,
     state TEXT NOT NULL CHECK (state IN ('accepted','running','paused','successful','failed','dismissed')),
     message TEXT NOT NULL DEFAULT '',
     progress REAL NOT NULL DEFAULT 0,
     plan TEXT NOT NULL,
     inputs TEXT NOT NULL DEFAULT '{}',
     detail TEXT,
     results TEXT,
     created TEXT NOT NULL,
     started TEXT,
     finished TEXT,
     updated TEXT NOT NULL,
     attempts INTEGER NOT NULL DEFAULT 0,
     owner TEXT,
     pid INTEGER,
     heartbeat INTEGER,
     control TEXT
   );
   CREATE INDEX IF NOT EXISTS pipeline_jobs_state ON pipeline_jobs(state);`,
  // Which host runs it: with PostgreSQL, managers on several hosts share the table.
  `ALTER TABLE pipeline_jobs ADD COLUMN host TEXT`,
];

const now = () => new Date().toISOString();

function toRecord(r: Row): JobRecord {
  return {
    id: r.id, processId: r.process_id, state: r.state, message: r.message, progress: r.progress,
    plan: JSON.parse(r.plan), inputs: JSON.parse(r.inputs), detail: r.detail ? JSON.parse(r.detail) : null,
    results: r.results ? JSON.parse(r.results) : null, created: r.created, started: r.started, finished: r.finished,
    updated: r.updated, attempts: r.attempts, owner: r.owner,
  };
}

const HOST = os.hostname();

/** The jobs database, migrated: a sqlite file, or a postgres:// URL (schema `jobs`). */
export async function openJobsDb(target: string): Promise<SqlDb> {
  // NORMAL as jobs.sqlite always had: progress is written twice a second; a power cut may lose the last beat.
  const db = await openSql(target, { schema: 'jobs', synchronous: 'normal' });
  try {
    await migrate(db, 'jobs', MIGRATIONS);
  } catch (e) {
    await db.close();
    throw e;
  }
  return db;
}

export interface JobManagerOptions {
  engine: Engine;
  /** sqlite file (created with its folder when missing); the default database. */
  dbPath?: string;
  /**
   * Wins over dbPath: a database `openJobsDb` opened (the manager closes it), or — with `JobManager.open` —
   * its target: a postgres:// URL (schema `jobs`) or a sqlite file.
   */
  db?: SqlDb | string;
  /** Runs a job may get (first run + resumptions). Default 3. */
  maxAttempts?: number;
  /** How often progress is written and controls are read (ms). Default 500. */
  persistMs?: number;
  /** A job of another host whose heartbeat is older than this is taken as interrupted (ms). Default 30 000. */
  staleMs?: number;
  /**
   * Awaited before each run of a job (the first and every resumption), with its plan (raw, or as validated):
   * what the plan needs on this host first (the server in cluster mode: the datasets it reads and writes,
   * downloaded by the store). Its failure fails the run with its message. Default: none.
   */
  prepare?: (plan: unknown) => Promise<void>;
}

export interface SubmitOptions {
  processId: string;
  inputs?: Record<string, unknown>;
  owner?: string | null;
  id?: string;
  /**
   * Refuse with TooManyJobsError when the owner already has this many jobs accepted, running or paused —
   * counted in the transaction that records the job, so parallel submissions (from any process sharing the
   * database) cannot both take the last place.
   */
  maxActive?: number;
}

/** submit() with `maxActive` when the owner is at the limit. */
export class TooManyJobsError extends Error {
  constructor(readonly active: number, readonly limit: number) {
    super(`${active} jobs are accepted, running or paused; the limit is ${limit}`);
  }
}

const ACTIVE = "state IN ('accepted','running','paused')";

export class JobManager {
  readonly db: SqlDb;
  private readonly engine: Engine;
  private readonly maxAttempts: number;
  private readonly staleMs: number;
  private readonly prepare: JobManagerOptions['prepare'];
  private readonly runs = new Map<string, PipelineRun>();
  private readonly waiters = new Map<string, ((r: JobRecord) => void)[]>();
  /** Writes in flight (finishes, ticks): close() waits for them before closing the database. */
  private readonly pending = new Set<Promise<unknown>>();
  private readonly timer: NodeJS.Timeout;
  private ticking = false;
  private closed = false;

  /** Any database: opens it (see openJobsDb) and starts persisting. */
  static async open(opts: JobManagerOptions): Promise<JobManager> {
    const target = opts.db ?? opts.dbPath;
    if (!target) throw new Error('jobs: a database is needed (dbPath, or db: a postgres:// URL)');
    return new JobManager({ ...opts, db: typeof target === 'string' ? await openJobsDb(target) : target });
  }

  /**
   * Synchronous, for the embedded default: `dbPath` (a sqlite file, opened and migrated now), or `db` opened
   * beforehand by openJobsDb (how a server in cluster mode gets its PostgreSQL one).
   */
  constructor(opts: JobManagerOptions) {
    this.engine = opts.engine;
    this.maxAttempts = opts.maxAttempts ?? 3;
    this.staleMs = opts.staleMs ?? 30_000;
    this.prepare = opts.prepare;
    if (typeof opts.db === 'object') this.db = opts.db;
    else {
      const file = opts.db ?? opts.dbPath;
      if (!file) throw new Error('jobs: a database is needed (dbPath, or db from openJobsDb)');
      if (isPostgresUrl(file)) throw new Error('jobs: a postgres:// database is opened asynchronously: use JobManager.open or openJobsDb');
      const db = openSqliteSync(file, { synchronous: 'normal' });
      try {
        migrateSync(db, 'jobs', MIGRATIONS);
      } catch (e) {
        void db.close();
        throw e;
      }
      this.db = db;
    }
    this.timer = setInterval(() => this.track(this.tick()), opts.persistMs ?? 500);
    this.timer.unref();
  }

  /** Keeps a background write until it settles; its failure after close (database gone) is not an error. */
  private track(p: Promise<unknown>): void {
    const q = p.catch((e) => {
      if (!this.closed) console.error(`jobs: ${(e as Error).message}`);
    });
    this.pending.add(q);
    void q.finally(() => this.pending.delete(q));
  }

  private row(id: string): Promise<Row | undefined> {
    return this.db.get<Row>('SELECT * FROM pipeline_jobs WHERE id = ?', [id]);
  }

  async get(id: string): Promise<JobRecord | undefined> {
    const r = await this.row(id);
    return r && toRecord(r);
  }

  async list(opts: { limit?: number; offset?: number; processId?: string; owner?: string | null; states?: JobState[] } = {}): Promise<JobRecord[]> {
    const where: string[] = [];
    const args: string[] = [];
    if (opts.processId) { where.push('process_id = ?'); args.push(opts.processId); }
    if (opts.owner !== undefined) { where.push(opts.owner === null ? 'owner IS NULL' : 'owner = ?'); if (opts.owner !== null) args.push(opts.owner); }
    if (opts.states?.length) { where.push(`state IN (${opts.states.map(() => '?').join(',')})`); args.push(...opts.states); }
    const sql = `SELECT * FROM pipeline_jobs ${where.length ? `WHERE ${where.join(' AND ')}` : ''} ORDER BY created DESC, id LIMIT ? OFFSET ?`;
    return (await this.db.all<Row>(sql, [...args, opts.limit ?? 100, opts.offset ?? 0])).map(toRecord);
  }

  /** Validate and start a plan as a job; throws PlanError (nothing stored) when the plan is invalid. */
  async submit(plan: unknown, opts: SubmitOptions): Promise<JobRecord> {
    const valid = this.engine.validate(plan, opts.processId);
    const id = opts.id ?? randomUUID();
    const t = now();
    const insert = [id, opts.processId, JSON.stringify(plan), JSON.stringify(opts.inputs ?? {}), t, t, opts.owner ?? null];
    const INSERT = `INSERT INTO pipeline_jobs (id, process_id, state, message, plan, inputs, created, updated, owner)
      VALUES (?, ?, 'accepted', 'accepted', ?, ?, ?, ?, ?)`;
    if (opts.maxActive === undefined) await this.db.run(INSERT, insert);
    else {
      const limit = opts.maxActive;
      await this.db.transaction(async (tx) => {
        const owner = opts.owner ?? null;
        const args = owner === null ? [limit] : [owner, limit];
        // Counting at most `limit` rows: the answer needed, without reading a user's whole history.
        const rows = await tx.all(`SELECT id FROM pipeline_jobs WHERE ${owner === null ? 'owner IS NULL' : 'owner = ?'} AND ${ACTIVE} LIMIT ?`, args);
        if (rows.length >= limit) throw new TooManyJobsError(rows.length, limit);
        await tx.run(INSERT, insert);
      });
    }
    await this.launch(id, valid);
    return (await this.get(id))!;
  }

  private async launch(id: string, plan: unknown): Promise<void> {
    const t = now();
    await this.db.run(`UPDATE pipeline_jobs SET state = 'running', message = 'running', started = COALESCE(started, ?), updated = ?,
      attempts = attempts + 1, pid = ?, host = ?, heartbeat = ?, control = NULL WHERE id = ?`, [t, t, process.pid, HOST, Date.now(), id]);
    let run: PipelineRun;
    try {
      if (this.prepare) await this.prepare(plan);
      run = this.engine.start(plan, { id, source: id });
    } catch (e) {
      await this.finish(id, 'failed', (e as Error).message, null, null);
      return;
    }
    this.runs.set(id, run);
    const ended = run.done.then(
      (s) => this.finish(id, 'successful', `done in ${(s.elapsedMs / 1000).toFixed(1)} s`, s, s.results),
      async (e: Error & { summary?: RunSummary }) => {
        const stopped = run.state === 'stopped';
        const dismissed = (await this.row(id))?.control === 'dismiss';
        await this.finish(id, dismissed ? 'dismissed' : 'failed', stopped ? (dismissed ? 'dismissed' : 'stopped') : e.message, e.summary ?? null, e.summary?.results ?? null);
      },
    );
    this.track(ended);
  }

  private async finish(id: string, state: JobState, message: string, detail: RunProgress | null, results: RunSummary['results'] | null): Promise<void> {
    this.runs.delete(id);
    if (this.closed && state !== 'successful') return; // closing: leave it to recover()
    const t = now();
    await this.db.run(`UPDATE pipeline_jobs SET state = ?, message = ?, progress = CASE WHEN ? = 1 THEN 100 ELSE progress END,
      detail = COALESCE(?, detail), results = ?, finished = ?, updated = ?, pid = NULL, control = NULL WHERE id = ?`,
    [state, message, state === 'successful' ? 1 : 0, detail ? JSON.stringify(detail) : null, results ? JSON.stringify(results) : null, t, t, id]);
    const rec = (await this.get(id))!;
    for (const w of this.waiters.get(id) ?? []) w(rec);
    this.waiters.delete(id);
  }

  /** Resolves with the job once it reached a final state. */
  async wait(id: string): Promise<JobRecord> {
    const r = await this.get(id);
    if (!r) throw new Error(`no job ${id}`);
    if (FINAL_STATES.includes(r.state)) return r;
    return new Promise((resolve) => {
      const list = this.waiters.get(id) ?? [];
      list.push(resolve);
      this.waiters.set(id, list);
      if (!this.runs.has(id)) {
        // Run by another process: poll the database.
        let busy = false;
        const t = setInterval(() => {
          if (this.closed) return clearInterval(t);
          if (busy) return;
          busy = true;
          this.get(id).then(
            (x) => {
              busy = false;
              if (x && FINAL_STATES.includes(x.state)) { clearInterval(t); resolve(x); }
            },
            () => (busy = false),
          );
        }, 200);
      }
    });
  }

  private async control(id: string, what: 'pause' | 'resume' | 'stop' | 'dismiss'): Promise<JobRecord | undefined> {
    const r = await this.row(id);
    if (!r) return undefined;
    if (FINAL_STATES.includes(r.state)) {
      if (what === 'dismiss' && r.state !== 'dismissed') {
        await this.db.run(`UPDATE pipeline_jobs SET state = 'dismissed', message = 'dismissed', updated = ? WHERE id = ?`, [now(), id]);
      }
      return this.get(id);
    }
    await this.db.run('UPDATE pipeline_jobs SET control = ?, updated = ? WHERE id = ?', [what, now(), id]);
    await this.applyControl(id, what);
    return this.get(id);
  }

  pause(id: string) { return this.control(id, 'pause'); }
  resume(id: string) { return this.control(id, 'resume'); }
  stop(id: string) { return this.control(id, 'stop'); }
  /** OGC dismiss: stop a running job (outputs discarded) and mark it dismissed. */
  dismiss(id: string) { return this.control(id, 'dismiss'); }

  private async applyControl(id: string, what: string): Promise<void> {
    const run = this.runs.get(id);
    if (!run) return;
    if (what === 'pause' && run.state === 'running') {
      run.pause();
      await this.db.run(`UPDATE pipeline_jobs SET state = 'paused', message = 'paused', updated = ? WHERE id = ?`, [now(), id]);
    } else if (what === 'resume' && run.state === 'paused') {
      run.resume();
      await this.db.run(`UPDATE pipeline_jobs SET state = 'running', message = 'running', control = NULL, updated = ? WHERE id = ?`, [now(), id]);
    } else if (what === 'stop' || what === 'dismiss') {
      run.stop();
    }
  }

  /** Persist progress and heartbeats of our runs; pick up controls written by other processes. */
  private async tick(): Promise<void> {
    if (this.ticking || this.closed) return; // a slow database: skip a beat rather than pile up writes
    this.ticking = true;
    try {
      for (const [id, run] of this.runs) {
        const p = run.progress();
        await this.db.run('UPDATE pipeline_jobs SET progress = ?, detail = ?, heartbeat = ?, updated = ? WHERE id = ? AND pid = ? AND (host = ? OR host IS NULL)',
          [Math.round(p.fraction * 1000) / 10, JSON.stringify(p), Date.now(), now(), id, process.pid, HOST]);
        const c = (await this.row(id))?.control;
        if (c) await this.applyControl(id, c);
      }
    } finally {
      this.ticking = false;
    }
  }

  /** Whether the process that runs a job is still there (see the file's comment). */
  private owned(r: Row): boolean {
    if (!r.pid) return false;
    if (!r.host || r.host === HOST) return r.pid !== process.pid && processAlive(r.pid);
    return r.heartbeat !== null && Date.now() - r.heartbeat < this.staleMs;
  }

  /**
   * Jobs whose process is gone: rerun them (state resets to running, attempts + 1), or mark them failed
   * when they have had `maxAttempts` runs. Returns the ids resumed and failed.
   */
  async recover(): Promise<{ resumed: string[]; failed: string[] }> {
    const rows = await this.db.all<Row>(`SELECT * FROM pipeline_jobs WHERE ${ACTIVE}`);
    const resumed: string[] = [], failed: string[] = [];
    for (const r of rows) {
      if (this.runs.has(r.id) || this.owned(r)) continue;
      // Claim it (another process may recover at the same time): only if nobody touched it since we read it.
      const claimed = (await this.db.run(`UPDATE pipeline_jobs SET pid = ?, host = ?, heartbeat = ? WHERE id = ? AND (pid = ? OR pid IS NULL) AND (heartbeat = ? OR heartbeat IS NULL)`,
        [process.pid, HOST, Date.now(), r.id, r.pid, r.heartbeat])).changes;
      if (!claimed) continue;
      if (r.control === 'stop' || r.control === 'dismiss') {
        await this.finish(r.id, r.control === 'dismiss' ? 'dismissed' : 'failed', 'stopped (the process running it ended)', null, null);
        failed.push(r.id);
      } else if (r.attempts >= this.maxAttempts) {
        await this.finish(r.id, 'failed', `interrupted ${r.attempts} times (process ended); not resumed again`, null, null);
        failed.push(r.id);
      } else {
        await this.db.run(`UPDATE pipeline_jobs SET message = 'resumed after an interruption', updated = ? WHERE id = ?`, [now(), r.id]);
        await this.launch(r.id, JSON.parse(r.plan));
        resumed.push(r.id);
      }
    }
    return { resumed, failed };
  }

  /** Running jobs of this process (ids). */
  active(): string[] {
    return [...this.runs.keys()];
  }

  /** Stop persisting; running jobs stay 'running' in the database so a later recover() resumes them. */
  async close(): Promise<void> {
    if (this.closed) return;
    this.closed = true;
    clearInterval(this.timer);
    const runs = [...this.runs.values()];
    for (const r of runs) r.stop();
    await Promise.allSettled(runs.map((r) => r.done));
    while (this.pending.size) await Promise.allSettled([...this.pending]);
    await this.db.close();
  }
}
