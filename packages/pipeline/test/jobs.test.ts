import { spawn } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import Database from 'better-sqlite3';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { startPostgres, type RunningPostgres } from '@vantage/cluster';
import { openPointFile } from '@vantage/las';
import { Engine, JobManager, TooManyJobsError } from '../src/index.ts';
import { linePlan, sleep, testRegistry } from './helpers.ts';
import { sharedData } from '../../../tests/data.ts';

const here = path.dirname(fileURLToPath(import.meta.url));
const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-jobs-'));
const engine = new Engine({ registry: testRegistry(), threads: 2 });
let pg: RunningPostgres | undefined;
beforeAll(async () => {
  pg = await startPostgres({ dir: path.join(tmp, 'pg') });
});
afterAll(async () => {
  await pg?.stop();
  await engine.close();
  fs.rmSync(tmp, { recursive: true, force: true });
});

/**
 * The same cases on the default (a sqlite file) and on PostgreSQL (schema `jobs`; a database per case, as a
 * file per case on sqlite).
 */
const backends: [string, (name: string) => Promise<string>][] = [
  ['sqlite', async (name) => path.join(tmp, `${name}.sqlite`)],
  ['postgres', async (name) => pg!.database(name)],
];

async function records(file: string): Promise<Buffer> {
  const r = await openPointFile(file);
  const parts: Buffer[] = [];
  for await (const b of r.records()) parts.push(Buffer.from(b.data));
  await r.close();
  return Buffer.concat(parts);
}

describe.each(backends)('jobs on %s', (backend, dbFor) => {
  it('persists state, progress and results; a second manager sees them', async () => {
    const db = await dbFor('a');
    const jobs = await JobManager.open({ engine, db, persistMs: 20 });
    const job = await jobs.submit(linePlan([
      { id: 'src', type: 'test.source', options: { points: 30 * 100, delayMs: 3 } },
      { id: 'out', type: 'test.sink' },
    ], { maxPackagePoints: 100 }), { processId: 'p1', inputs: { 'src.points': 3000 } });
    expect(job.state).toBe('running');
    await sleep(40);
    const mid = (await jobs.get(job.id))!;
    expect(mid.detail?.nodes.map((n) => n.id)).toEqual(['src', 'out']);
    const done = await jobs.wait(job.id);
    expect(done.state).toBe('successful');
    expect(done.progress).toBe(100);
    expect(done.results?.out).toMatchObject({ points: 3000 });
    await jobs.close();
    const again = await JobManager.open({ engine, db });
    expect(await again.get(job.id)).toMatchObject({ state: 'successful', processId: 'p1', inputs: { 'src.points': 3000 }, attempts: 1 });
    expect((await again.list()).map((j) => j.id)).toContain(job.id);
    await again.close();
  });

  it('an invalid plan stores nothing', async () => {
    const jobs = await JobManager.open({ engine, db: await dbFor('b') });
    await expect(jobs.submit({ nodes: [{ id: 'x', type: 'nope' }] }, { processId: 'p' })).rejects.toThrow(/unknown node type/);
    expect(await jobs.list()).toEqual([]);
    await jobs.close();
  });

  it('pause, resume and stop through the manager', async () => {
    const jobs = await JobManager.open({ engine, db: await dbFor('c'), persistMs: 20 });
    const plan = linePlan([
      { id: 'src', type: 'test.source', options: { points: 200 * 100, delayMs: 2 } },
      { id: 'out', type: 'test.sink' },
    ], { maxPackagePoints: 100 });
    const a = await jobs.submit(plan, { processId: 'p' });
    await sleep(30);
    expect((await jobs.pause(a.id))!.state).toBe('paused');
    await sleep(60);
    const held = (await jobs.get(a.id))!.detail!.nodes[1].pointsIn;
    await sleep(60);
    expect((await jobs.get(a.id))!.detail!.nodes[1].pointsIn - held).toBeLessThanOrEqual(100);
    expect((await jobs.resume(a.id))!.state).toBe('running');
    await sleep(30);
    await jobs.stop(a.id);
    const r = await jobs.wait(a.id);
    expect(r.state).toBe('failed');
    expect(r.message).toBe('stopped');
    const b = await jobs.submit(plan, { processId: 'p' });
    await sleep(20);
    await jobs.dismiss(b.id);
    expect((await jobs.wait(b.id)).state).toBe('dismissed');
    await jobs.close();
  });

  it('a job whose process was killed is resumed by the next manager, and no output is half-written', async () => {
    const input = sharedData('pdal/autzen_trim.las');
    const db = await dbFor('crash');
    const output = path.join(tmp, `crash-out-${backend}.las`);
    const child = spawn(process.execPath, ['--import', 'tsx', path.join(here, 'fixtures/job-child.ts'), db, input, output], { stdio: ['ignore', 'pipe', 'inherit'] });
    const id = await new Promise<string>((resolve, reject) => {
      child.stdout.once('data', (d: Buffer) => resolve(d.toString().trim()));
      child.once('exit', (c) => reject(new Error(`child exited early (${c})`)));
    });
    // Wait until the job is well under way, then kill the process without warning.
    const watcher = await JobManager.open({ engine, db, persistMs: 1e6 });
    for (let i = 0; i < 400; i++) {
      const j = await watcher.get(id);
      if (j && j.progress > 20) break;
      await sleep(25);
    }
    expect((await watcher.get(id))!.state).toBe('running');
    child.kill('SIGKILL');
    await new Promise((r) => child.once('exit', r));
    await watcher.close();
    expect(fs.existsSync(output)).toBe(false); // nothing visible from the dead run

    const jobs = await JobManager.open({ engine, db, persistMs: 50 });
    const rec = await jobs.recover();
    expect(rec.resumed).toEqual([id]);
    const done = await jobs.wait(id);
    expect(done.state).toBe('successful');
    expect(done.attempts).toBe(2);
    expect((await records(output)).equals(await records(input))).toBe(true);
    expect(fs.readdirSync(tmp).filter((f) => f.startsWith(`crash-out-${backend}.las.tmp`))).toEqual([]); // the dead run's scratch file is gone
    await jobs.close();
  }, 60_000);

  it('marks a job failed once it ran out of attempts', async () => {
    const db = await dbFor('e');
    const a = await JobManager.open({ engine, db, maxAttempts: 1 });
    const job = await a.submit(linePlan([{ id: 'src', type: 'test.source', options: { points: 1e6, delayMs: 5 } }, { id: 'out', type: 'test.sink' }], { maxPackagePoints: 100 }), { processId: 'p' });
    await a.close(); // as if the process ended: the row stays "running"
    const b = await JobManager.open({ engine, db, maxAttempts: 1 });
    expect(await b.recover()).toEqual({ resumed: [], failed: [job.id] });
    expect(await b.get(job.id)).toMatchObject({ state: 'failed', message: expect.stringMatching(/interrupted 1 times/) });
    await b.close();
  });

  it("a job of another host is left alone while its heartbeat is fresh, taken once it is stale", async () => {
    const db = await dbFor('hosts');
    const a = await JobManager.open({ engine, db, maxAttempts: 1 });
    const job = await a.submit(linePlan([{ id: 'src', type: 'test.source', options: { points: 1e6, delayMs: 5 } }, { id: 'out', type: 'test.sink' }], { maxPackagePoints: 100 }), { processId: 'p' });
    await a.close(); // the row stays "running"
    const b = await JobManager.open({ engine, db, maxAttempts: 1, staleMs: 10_000 });
    // As if a manager on another machine ran it (its pid means nothing here) and beat a moment ago.
    await b.db.run('UPDATE pipeline_jobs SET host = ?, pid = ?, heartbeat = ? WHERE id = ?', ['another-host', 1, Date.now(), job.id]);
    expect(await b.recover()).toEqual({ resumed: [], failed: [] });
    await b.db.run('UPDATE pipeline_jobs SET heartbeat = ? WHERE id = ?', [Date.now() - 11_000, job.id]);
    expect(await b.recover()).toEqual({ resumed: [], failed: [job.id] });
    await b.close();
  });

  it('maxActive: parallel submissions of one owner cannot both take the last place', async () => {
    const jobs = await JobManager.open({ engine, db: await dbFor('quota'), persistMs: 50 });
    const plan = linePlan([{ id: 'src', type: 'test.source', options: { points: 1e6, delayMs: 5 } }, { id: 'out', type: 'test.sink' }], { maxPackagePoints: 100 });
    const tries = await Promise.allSettled(Array.from({ length: 6 }, () => jobs.submit(plan, { processId: 'p', owner: 'u1', maxActive: 2 })));
    expect(tries.filter((t) => t.status === 'fulfilled')).toHaveLength(2);
    const refused = tries.filter((t): t is PromiseRejectedResult => t.status === 'rejected');
    expect(refused).toHaveLength(4);
    for (const r of refused) expect(r.reason).toBeInstanceOf(TooManyJobsError);
    // Another owner is not counted against u1.
    const other = await jobs.submit(plan, { processId: 'p', owner: 'u2', maxActive: 2 });
    for (const j of await jobs.list({ states: ['running'] })) await jobs.stop(j.id);
    await jobs.wait(other.id);
    await jobs.close();
  });
});

describe('jobs.sqlite of earlier versions', () => {
  it('opens unchanged: its rows stay, the host column is added, the schema version is set', async () => {
    // The table exactly as Vantage created it before @vantage/sql (no user_version), with a finished job.
    const file = path.join(tmp, 'old-jobs.sqlite');
    const old = new Database(file);
    old.exec(`CREATE TABLE IF NOT EXISTS pipeline_jobs (id TEXT PRIMARY KEY, process_id TEXT NOT NULL,
      state TEXT NOT NULL CHECK (state IN ('accepted','running','paused','successful','failed','dismissed')),
      message TEXT NOT NULL DEFAULT '', progress REAL NOT NULL DEFAULT 0, plan TEXT NOT NULL, inputs TEXT NOT NULL DEFAULT '{}',
      detail TEXT, results TEXT, created TEXT NOT NULL, started TEXT, finished TEXT, updated TEXT NOT NULL,
      attempts INTEGER NOT NULL DEFAULT 0, owner TEXT, pid INTEGER, heartbeat INTEGER, control TEXT);
      CREATE INDEX IF NOT EXISTS pipeline_jobs_state ON pipeline_jobs(state);`);
    old.prepare(`INSERT INTO pipeline_jobs (id, process_id, state, message, progress, plan, created, updated, attempts)
      VALUES ('old-1', 'p', 'successful', 'done', 100, '{}', '2026-01-01T00:00:00.000Z', '2026-01-01T00:00:00.000Z', 1)`).run();
    old.close();
    const jobs = new JobManager({ engine, dbPath: file });
    expect(await jobs.get('old-1')).toMatchObject({ state: 'successful', progress: 100, attempts: 1, processId: 'p' });
    await jobs.close();
    const check = new Database(file);
    expect(check.pragma('user_version', { simple: true })).toBe(2);
    expect((check.prepare('PRAGMA table_info(pipeline_jobs)').all() as { name: string }[]).map((c) => c.name)).toContain('host');
    check.close();
  });
});
