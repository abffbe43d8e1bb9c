/**
 * Deferred deletion of a storage-backed store's objects (cluster mode). A replaced or deleted dataset version,
 * or a replaced or deleted layer, is not removed from the storage at the commit that unpublishes it: the same
 * transaction records its key prefix in the catalog's `garbage` table with a due time (now + the grace,
 * `VANTAGE_GC_GRACE_S`, default 10 min). Until then a server whose catalog replica has not refreshed yet
 * (they refresh about once a second) and a client holding the old version's immutable URLs still read it;
 * afterwards the routes answer 404 stale_version as before.
 *
 * Any connected process sweeps: due rows are claimed by a conditional UPDATE (their due time moved a lease
 * ahead), so two sweepers never both take a row, and a sweeper that dies mid-way leaves its claims due again
 * when the lease ends. A claimed prefix is deleted, then its row; a failed delete makes the row due at once
 * for the next sweep. A prefix the catalog still refers to is never deleted (checked first; versions are
 * unique, so it should not happen: its row is dropped with a warning).
 *
 * The same sweep removes what dead runs left under the transient prefixes (`StoreKeys.scratch`: a
 * distributed ingest's staged files, pipeline kernel tasks) once a day old by the storage's modified time.
 * A live run never loses an object to it: each run removes its own objects when it ends, and none lasts a
 * day (the largest ingest measured, 1 B points, took 14 min; a kernel task's objects live for seconds).
 */
import type Database from 'better-sqlite3';
import type { BlobStore } from '@vantage/storage';
import { StoreKeys } from './files.ts';

/** Default grace before an unpublished version's objects go (seconds). */
export const DEFAULT_GC_GRACE_S = 600;
/** Default period of a connected store's sweep of due garbage (seconds). */
export const DEFAULT_SWEEP_EVERY_S = 60;
/** Age after which an object under a scratch prefix is a dead run's leftover. */
export const ORPHAN_AGE_MS = 24 * 3600 * 1000;
/** Scratch prefixes are listed at most this often per process (a listing can be thousands of keys mid-ingest). */
const ORPHAN_SWEEP_EVERY_MS = 3600 * 1000;
/** How long a sweeper's claim on a row lasts before another sweeper may take it (it died mid-way). */
const CLAIM_LEASE_MS = 10 * 60 * 1000;
/** Rows claimed per statement. */
const CLAIM_BATCH = 100;
/** Orphans deleted at once. */
const DELETE_CONCURRENCY = 8;

/**
 * The grace in seconds from a `Store.connect` option, else `VANTAGE_GC_GRACE_S`, else the default: a
 * non-negative number (0: objects go at the commit, as without deferral), or an error naming the setting.
 */
export function gcGraceSeconds(option: number | undefined, env: NodeJS.ProcessEnv = process.env): number {
  if (option !== undefined) {
    if (typeof option !== 'number' || !Number.isFinite(option) || option < 0) throw new Error(`gcGraceS: must be a number of seconds ≥ 0 (0: delete at once), got ${String(option)}`);
    return option;
  }
  const raw = env.VANTAGE_GC_GRACE_S;
  if (raw === undefined || raw.trim() === '') return DEFAULT_GC_GRACE_S;
  const v = Number(raw);
  if (!Number.isFinite(v) || v < 0) throw new Error(`VANTAGE_GC_GRACE_S: must be a number of seconds ≥ 0 (0: delete at once), got "${raw}"`);
  return v;
}

/** The period of the automatic sweep from the option (seconds; 0: none, the process calls `sweep` itself). */
export function sweepEverySeconds(option: number | undefined): number {
  if (option === undefined) return DEFAULT_SWEEP_EVERY_S;
  if (typeof option !== 'number' || !Number.isFinite(option) || option < 0) throw new Error(`sweepEveryS: must be a number of seconds ≥ 0 (0: no automatic sweep), got ${String(option)}`);
  return option;
}

/** The catalog statements of the sweep: the shared database's (`@vantage/sql`), or the embedded catalog's. */
export interface GcSql {
  all<T>(sql: string, params?: readonly (string | number)[]): Promise<T[]>;
  run(sql: string, params?: readonly (string | number)[]): Promise<unknown>;
}

/** A better-sqlite3 catalog (a storage-backed store on catalog.sqlite) as GcSql. */
export function sqliteGc(db: Database.Database): GcSql {
  return {
    all: async <T>(sql: string, params: readonly (string | number)[] = []) => db.prepare(sql).all(...params) as T[],
    run: async (sql: string, params: readonly (string | number)[] = []) => db.prepare(sql).run(...params),
  };
}

/** The row a commit writes with its unpublication (portable SQL: run in the commit's transaction). */
export const RECORD_GARBAGE = 'INSERT INTO garbage (prefix, due_at) VALUES (?, ?) ON CONFLICT (prefix) DO NOTHING';

export interface SweepOptions {
  /** The clock (ms since the epoch): tests move it instead of waiting. Default Date.now(). */
  now?: number;
  /** Age of an orphan under the scratch prefixes (ms). Default a day. */
  orphanAgeMs?: number;
  /** Sweep the scratch prefixes too (default true for a call; the timer does it at most hourly). */
  orphans?: boolean;
}

export interface SweepResult {
  /** Prefixes whose objects were deleted (and rows removed). */
  deleted: string[];
  /** Prefixes the catalog still refers to: rows removed, objects kept. */
  kept: string[];
  /** Prefixes whose delete failed: due again for the next sweep. */
  failed: string[];
  /** Objects removed under the scratch prefixes. */
  orphans: number;
}

export class Collector {
  private timer: NodeJS.Timeout | null = null;
  private running: Promise<SweepResult> | null = null;
  private stopped = false;
  private lastOrphans = -Infinity;

  constructor(private readonly sql: GcSql, private readonly storage: BlobStore) {}

  /** Sweeps now and every `everyS` seconds (an unref'd timer: it never keeps a process alive). */
  start(everyS: number): void {
    if (everyS <= 0 || this.timer || this.stopped) return;
    const tick = (): void => {
      const orphans = Date.now() - this.lastOrphans >= ORPHAN_SWEEP_EVERY_MS;
      void this.sweep({ orphans }).catch((e: Error) => console.warn(`vantage store: the sweep of ${this.storage.url} failed (the next one retries): ${e.message}`));
    };
    this.timer = setInterval(tick, everyS * 1000);
    this.timer.unref();
    tick();
  }

  /** No sweep starts after this; resolves when the one in flight (stopping after its current prefix) is done. */
  async stop(): Promise<void> {
    this.stopped = true;
    if (this.timer) clearInterval(this.timer);
    this.timer = null;
    await this.running?.catch(() => {});
  }

  /** One sweep (one at a time per process: a call during another waits for it, then runs). */
  async sweep(o: SweepOptions = {}): Promise<SweepResult> {
    while (this.running) await this.running.catch(() => {});
    const p = this.sweepOnce(o);
    this.running = p;
    try {
      return await p;
    } finally {
      this.running = null;
    }
  }

  private async sweepOnce(o: SweepOptions): Promise<SweepResult> {
    const now = o.now ?? Date.now();
    const r: SweepResult = { deleted: [], kept: [], failed: [], orphans: 0 };
    for (;;) {
      if (this.stopped) break;
      // A read first: most sweeps find nothing due, and an UPDATE takes sqlite's write lock (waiting, on this
      // thread, for a writer of catalog.sqlite) even when it matches no row.
      if (!(await this.sql.all('SELECT prefix FROM garbage WHERE due_at <= ? LIMIT 1', [now])).length) break;
      const claimed = await this.sql.all<{ prefix: string }>(
        `UPDATE garbage SET due_at = ? WHERE prefix IN (SELECT prefix FROM garbage WHERE due_at <= ? ORDER BY due_at LIMIT ${CLAIM_BATCH}) AND due_at <= ? RETURNING prefix`,
        [now + CLAIM_LEASE_MS, now, now],
      );
      if (!claimed.length) break;
      for (const [i, { prefix }] of claimed.entries()) {
        if (this.stopped) {
          // Closing: the claims not worked on are due again at once, not after the lease.
          for (const c of claimed.slice(i)) await this.sql.run('UPDATE garbage SET due_at = ? WHERE prefix = ?', [now, c.prefix]);
          return r;
        }
        await this.collect(prefix, now, r);
      }
      if (claimed.length < CLAIM_BATCH) break;
    }
    if ((o.orphans ?? true) && !this.stopped) {
      this.lastOrphans = Date.now();
      r.orphans = await this.sweepOrphans(now - (o.orphanAgeMs ?? ORPHAN_AGE_MS));
    }
    return r;
  }

  /** One claimed prefix: checked against the catalog, deleted, its row removed. */
  private async collect(prefix: string, now: number, r: SweepResult): Promise<void> {
    const why = await this.referenced(prefix);
    if (why) {
      console.warn(`vantage store: garbage row "${prefix}" dropped without deleting anything: ${why}`);
      await this.sql.run('DELETE FROM garbage WHERE prefix = ?', [prefix]);
      r.kept.push(prefix);
      return;
    }
    try {
      await this.storage.deletePrefix(prefix);
    } catch (e) {
      console.warn(`vantage store: objects under ${prefix} in ${this.storage.url} were not all removed (the next sweep retries): ${(e as Error).message}`);
      // Due for the next sweep (not this one's next claim: a lasting failure would loop here).
      await this.sql.run('UPDATE garbage SET due_at = ? WHERE prefix = ?', [now + 1, prefix]);
      r.failed.push(prefix);
      return;
    }
    await this.sql.run('DELETE FROM garbage WHERE prefix = ?', [prefix]);
    r.deleted.push(prefix);
  }

  /**
   * Why the catalog still needs objects under `prefix` (a current dataset version's files or a layer's), or
   * null. A prefix that is not a dataset version's or one of its parts is refused as a whole.
   */
  private async referenced(prefix: string): Promise<string | null> {
    const dir = /^datasets\/([^/]+)\//.exec(prefix)?.[1];
    if (!dir || !dir.includes('@')) return 'not the prefix of a dataset version or of one of its parts';
    const id = dir.slice(0, dir.indexOf('@'));
    for (const d of await this.sql.all<{ meta: string }>('SELECT meta FROM datasets WHERE id = ?', [id])) {
      const cur = (JSON.parse(d.meta) as { dir: string }).dir;
      const own = StoreKeys.dataset(cur);
      if (own.startsWith(prefix)) return `the catalog still uses it: dataset "${id}" version ${cur}`;
      if (prefix.startsWith(own) && !prefix.startsWith(StoreKeys.layers(cur))) return `the catalog still uses it: a file of dataset "${id}" version ${cur}`;
    }
    for (const l of await this.sql.all<{ dataset_dir: string; name: string; version: string }>('SELECT dataset_dir, name, version FROM layers WHERE dataset_id = ?', [id])) {
      const own = StoreKeys.layer(l.dataset_dir, l.name, l.version);
      if (own.startsWith(prefix) || prefix.startsWith(own)) return `the catalog still uses it: layer "${l.name}" version ${l.version} of ${l.dataset_dir}`;
    }
    return null;
  }

  /** Objects under the scratch prefixes last written before `before`, deleted; returns how many. */
  private async sweepOrphans(before: number): Promise<number> {
    const old: string[] = [];
    for (const p of StoreKeys.scratch) {
      // No modified time (a backend that does not say): never deleted.
      for await (const o of this.storage.list(p)) if (o.modified !== undefined && o.modified < before) old.push(o.key);
    }
    let next = 0;
    let n = 0;
    const lane = async (): Promise<void> => {
      while (next < old.length && !this.stopped) {
        const key = old[next++];
        try {
          await this.storage.delete(key);
          n++;
        } catch (e) {
          console.warn(`vantage store: orphan ${key} in ${this.storage.url} was not removed (the next sweep retries): ${(e as Error).message}`);
        }
      }
    };
    await Promise.all(Array.from({ length: Math.min(DELETE_CONCURRENCY, old.length) }, lane));
    return n;
  }
}
