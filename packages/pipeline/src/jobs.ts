/**
 * Jobs: pipeline runs persisted in sqlite (state, progress, results), so they survive the process. A job
 * left running by a process that died (crash, kill, restart) is resumed by the next JobManager that calls
 * `recover()` — rerun from the start, which is safe because writers publish only on success — or marked
 * failed once it ran out of attempts. Controls (pause/resume/stop) go through the database, so any process
 * sharing it (e.g. `vantage serve --workers`) can steer a job another one runs.
 */
import Database from 'better-sqlite3';
import { randomUUID } from 'node:crypto';
import fs from 'node:fs';
import path from 'node:path';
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

function alive(pid: number | null): boolean {
  return !!pid && processAlive(pid);
}

export interface JobManagerOptions {
  engine: Engine;
  /** sqlite file (created with its folder when missing). */
  dbPath: string;
  /** Runs a job may get (first run + resumptions). Default 3. */
  maxAttempts?: number;
  /** How often progress is written and controls are read (ms). Default 500. */
  persistMs?: number;
}

export interface SubmitOptions {
  processId: string;
  inputs?: Record<string, unknown>;
  owner?: string | null;
  id?: string;
}

export class JobManager {
  readonly db: Database.Database;
  private readonly engine: Engine;
  private readonly maxAttempts: number;
  private readonly runs = new Map<string, PipelineRun>();
  private readonly waiters = new Map<string, ((r: JobRecord) => void)[]>();
  private readonly timer: NodeJS.Timeout;
  private closed = false;

  constructor(opts: JobManagerOptions) {
    this.engine = opts.engine;
    this.maxAttempts = opts.maxAttempts ?? 3;
    fs.mkdirSync(path.dirname(path.resolve(opts.dbPath)), { recursive: true });
    this.db = new Database(opts.dbPath);
    this.db.pragma('journal_mode = WAL');
    this.db.pragma('synchronous = NORMAL');
    this.db.pragma('busy_timeout = 5000');
    for (const m of MIGRATIONS) this.db.exec(m);
    this.timer = setInterval(() => this.tick(), opts.persistMs ?? 500);
    this.timer.unref();
  }

  private row(id: string): Row | undefined {
    return this.db.prepare('SELECT * FROM pipeline_jobs WHERE id = ?').get(id) as Row | undefined;
  }

  get(id: string): JobRecord | undefined {
    const r = this.row(id);
    return r && toRecord(r);
  }

  list(opts: { limit?: number; offset?: number; processId?: string; owner?: string | null; states?: JobState[] } = {}): JobRecord[] {
    const where: string[] = [];
    const args: unknown[] = [];
    if (opts.processId) { where.push('process_id = ?'); args.push(opts.processId); }
    if (opts.owner !== undefined) { where.push(opts.owner === null ? 'owner IS NULL' : 'owner = ?'); if (opts.owner !== null) args.push(opts.owner); }
    if (opts.states?.length) { where.push(`state IN (${opts.states.map(() => '?').join(',')})`); args.push(...opts.states); }
    const sql = `SELECT * FROM pipeline_jobs ${where.length ? `WHERE ${where.join(' AND ')}` : ''} ORDER BY created DESC, id LIMIT ? OFFSET ?`;
    return (this.db.prepare(sql).all(...args, opts.limit ?? 100, opts.offset ?? 0) as Row[]).map(toRecord);
  }

  /** Validate and start a plan as a job; throws PlanError (nothing stored) when the plan is invalid. */
  submit(plan: unknown, opts: SubmitOptions): JobRecord {
    const valid = this.engine.validate(plan, opts.processId);
    const id = opts.id ?? randomUUID();
    const t = now();
    this.db.prepare(`INSERT INTO pipeline_jobs (id, process_id, state, message, plan, inputs, created, updated, owner)
      VALUES (?, ?, 'accepted', 'accepted', ?, ?, ?, ?, ?)`).run(id, opts.processId, JSON.stringify(plan), JSON.stringify(opts.inputs ?? {}), t, t, opts.owner ?? null);
    this.launch(id, valid);
    return this.get(id)!;
  }

  private launch(id: string, plan: unknown): void {
    const t = now();
    this.db.prepare(`UPDATE pipeline_jobs SET state = 'running', message = 'running', started = COALESCE(started, ?), updated = ?,
      attempts = attempts + 1, pid = ?, heartbeat = ?, control = NULL WHERE id = ?`).run(t, t, process.pid, Date.now(), id);
    let run: PipelineRun;
    try {
      run = this.engine.start(plan, { id, source: id });
    } catch (e) {
      this.finish(id, 'failed', (e as Error).message, null, null);
      return;
    }
    this.runs.set(id, run);
    run.done.then(
      (s) => this.finish(id, 'successful', `done in ${(s.elapsedMs / 1000).toFixed(1)} s`, s, s.results),
      (e: Error & { summary?: RunSummary }) => {
        const stopped = run.state === 'stopped';
        const dismissed = this.row(id)?.control === 'dismiss';
        this.finish(id, dismissed ? 'dismissed' : 'failed', stopped ? (dismissed ? 'dismissed' : 'stopped') : e.message, e.summary ?? null, e.summary?.results ?? null);
      },
    );
  }

  private finish(id: string, state: JobState, message: string, detail: RunProgress | null, results: RunSummary['results'] | null): void {
    this.runs.delete(id);
    if (this.closed && state !== 'successful') return; // closing: leave it to recover()
    const t = now();
    this.db.prepare(`UPDATE pipeline_jobs SET state = ?, message = ?, progress = CASE WHEN ? = 'successful' THEN 100 ELSE progress END,
      detail = COALESCE(?, detail), results = ?, finished = ?, updated = ?, pid = NULL, control = NULL WHERE id = ?`)
      .run(state, message, state, detail ? JSON.stringify(detail) : null, results ? JSON.stringify(results) : null, t, t, id);
    const rec = this.get(id)!;
    for (const w of this.waiters.get(id) ?? []) w(rec);
    this.waiters.delete(id);
  }

  /** Resolves with the job once it reached a final state. */
  wait(id: string): Promise<JobRecord> {
    const r = this.get(id);
    if (!r) return Promise.reject(new Error(`no job ${id}`));
    if (FINAL_STATES.includes(r.state)) return Promise.resolve(r);
    return new Promise((resolve) => {
      const list = this.waiters.get(id) ?? [];
      list.push(resolve);
      this.waiters.set(id, list);
      if (!this.runs.has(id)) {
        // Run by another process: poll the database.
        const t = setInterval(() => {
          const x = this.get(id);
          if (x && FINAL_STATES.includes(x.state)) { clearInterval(t); resolve(x); }
        }, 200);
      }
    });
  }

  private control(id: string, what: 'pause' | 'resume' | 'stop' | 'dismiss'): JobRecord | undefined {
    const r = this.row(id);
    if (!r) return undefined;
    if (FINAL_STATES.includes(r.state)) {
      if (what === 'dismiss' && r.state !== 'dismissed') {
        this.db.prepare(`UPDATE pipeline_jobs SET state = 'dismissed', message = 'dismissed', updated = ? WHERE id = ?`).run(now(), id);
      }
      return this.get(id);
    }
    this.db.prepare('UPDATE pipeline_jobs SET control = ?, updated = ? WHERE id = ?').run(what, now(), id);
    this.applyControl(id, what);
    return this.get(id);
  }

  pause(id: string) { return this.control(id, 'pause'); }
  resume(id: string) { return this.control(id, 'resume'); }
  stop(id: string) { return this.control(id, 'stop'); }
  /** OGC dismiss: stop a running job (outputs discarded) and mark it dismissed. */
  dismiss(id: string) { return this.control(id, 'dismiss'); }

  private applyControl(id: string, what: string): void {
    const run = this.runs.get(id);
    if (!run) return;
    if (what === 'pause' && run.state === 'running') {
      run.pause();
      this.db.prepare(`UPDATE pipeline_jobs SET state = 'paused', message = 'paused', updated = ? WHERE id = ?`).run(now(), id);
    } else if (what === 'resume' && run.state === 'paused') {
      run.resume();
      this.db.prepare(`UPDATE pipeline_jobs SET state = 'running', message = 'running', control = NULL, updated = ? WHERE id = ?`).run(now(), id);
    } else if (what === 'stop' || what === 'dismiss') {
      run.stop();
    }
  }

  /** Persist progress and heartbeats of our runs; pick up controls written by other processes. */
  private tick(): void {
    const upd = this.db.prepare('UPDATE pipeline_jobs SET progress = ?, detail = ?, heartbeat = ?, updated = ? WHERE id = ? AND pid = ?');
    for (const [id, run] of this.runs) {
      const p = run.progress();
      upd.run(Math.round(p.fraction * 1000) / 10, JSON.stringify(p), Date.now(), now(), id, process.pid);
      const c = this.row(id)?.control;
      if (c) this.applyControl(id, c);
    }
  }

  /**
   * Jobs whose process is gone: rerun them (state resets to running, attempts + 1), or mark them failed
   * when they have had `maxAttempts` runs. Returns the ids resumed and failed.
   */
  recover(): { resumed: string[]; failed: string[] } {
    const rows = this.db.prepare(`SELECT * FROM pipeline_jobs WHERE state IN ('accepted','running','paused')`).all() as Row[];
    const resumed: string[] = [], failed: string[] = [];
    for (const r of rows) {
      if (this.runs.has(r.id) || (r.pid && alive(r.pid) && r.pid !== process.pid)) continue;
      // Claim it (another process may recover at the same time).
      const claimed = this.db.prepare(`UPDATE pipeline_jobs SET pid = ?, heartbeat = ? WHERE id = ? AND (pid IS ? OR pid IS NULL)`).run(process.pid, Date.now(), r.id, r.pid).changes;
      if (!claimed) continue;
      if (r.control === 'stop' || r.control === 'dismiss') {
        this.finish(r.id, r.control === 'dismiss' ? 'dismissed' : 'failed', 'stopped (the process running it ended)', null, null);
        failed.push(r.id);
      } else if (r.attempts >= this.maxAttempts) {
        this.finish(r.id, 'failed', `interrupted ${r.attempts} times (process ended); not resumed again`, null, null);
        failed.push(r.id);
      } else {
        this.db.prepare(`UPDATE pipeline_jobs SET message = 'resumed after an interruption', updated = ? WHERE id = ?`).run(now(), r.id);
        this.launch(r.id, JSON.parse(r.plan));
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
    this.db.close();
  }
}
