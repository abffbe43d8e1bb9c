import { spawn } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { afterAll, describe, expect, it } from 'vitest';
import { openPointFile } from '@vantage/las';
import { Engine, JobManager } from '../src/index.ts';
import { linePlan, sleep, testRegistry } from './helpers.ts';
import { sharedData } from '../../../tests/data.ts';

const here = path.dirname(fileURLToPath(import.meta.url));
const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-jobs-'));
const engine = new Engine({ registry: testRegistry(), threads: 2 });
afterAll(async () => {
  await engine.close();
  fs.rmSync(tmp, { recursive: true, force: true });
});

async function records(file: string): Promise<Buffer> {
  const r = await openPointFile(file);
  const parts: Buffer[] = [];
  for await (const b of r.records()) parts.push(Buffer.from(b.data));
  await r.close();
  return Buffer.concat(parts);
}

describe('jobs', () => {
  it('persists state, progress and results; a second manager sees them', async () => {
    const db = path.join(tmp, 'a.sqlite');
    const jobs = new JobManager({ engine, dbPath: db, persistMs: 20 });
    const job = jobs.submit(linePlan([
      { id: 'src', type: 'test.source', options: { points: 30 * 100, delayMs: 3 } },
      { id: 'out', type: 'test.sink' },
    ], { maxPackagePoints: 100 }), { processId: 'p1', inputs: { 'src.points': 3000 } });
    expect(job.state).toBe('running');
    await sleep(40);
    const mid = jobs.get(job.id)!;
    expect(mid.detail?.nodes.map((n) => n.id)).toEqual(['src', 'out']);
    const done = await jobs.wait(job.id);
    expect(done.state).toBe('successful');
    expect(done.progress).toBe(100);
    expect(done.results?.out).toMatchObject({ points: 3000 });
    await jobs.close();
    const again = new JobManager({ engine, dbPath: db });
    expect(again.get(job.id)).toMatchObject({ state: 'successful', processId: 'p1', inputs: { 'src.points': 3000 }, attempts: 1 });
    expect(again.list().map((j) => j.id)).toContain(job.id);
    await again.close();
  });

  it('an invalid plan stores nothing', async () => {
    const jobs = new JobManager({ engine, dbPath: path.join(tmp, 'b.sqlite') });
    expect(() => jobs.submit({ nodes: [{ id: 'x', type: 'nope' }] }, { processId: 'p' })).toThrow(/unknown node type/);
    expect(jobs.list()).toEqual([]);
    await jobs.close();
  });

  it('pause, resume and stop through the manager', async () => {
    const jobs = new JobManager({ engine, dbPath: path.join(tmp, 'c.sqlite'), persistMs: 20 });
    const plan = linePlan([
      { id: 'src', type: 'test.source', options: { points: 200 * 100, delayMs: 2 } },
      { id: 'out', type: 'test.sink' },
    ], { maxPackagePoints: 100 });
    const a = jobs.submit(plan, { processId: 'p' });
    await sleep(30);
    expect(jobs.pause(a.id)!.state).toBe('paused');
    await sleep(60);
    const held = jobs.get(a.id)!.detail!.nodes[1].pointsIn;
    await sleep(60);
    expect(jobs.get(a.id)!.detail!.nodes[1].pointsIn - held).toBeLessThanOrEqual(100);
    expect(jobs.resume(a.id)!.state).toBe('running');
    await sleep(30);
    jobs.stop(a.id);
    const r = await jobs.wait(a.id);
    expect(r.state).toBe('failed');
    expect(r.message).toBe('stopped');
    const b = jobs.submit(plan, { processId: 'p' });
    await sleep(20);
    jobs.dismiss(b.id);
    expect((await jobs.wait(b.id)).state).toBe('dismissed');
    await jobs.close();
  });

  it('a job whose process was killed is resumed by the next manager, and no output is half-written', async () => {
    const input = sharedData('pdal/autzen_trim.las');
    const db = path.join(tmp, 'crash.sqlite');
    const output = path.join(tmp, 'crash-out.las');
    const child = spawn(process.execPath, ['--import', 'tsx', path.join(here, 'fixtures/job-child.ts'), db, input, output], { stdio: ['ignore', 'pipe', 'inherit'] });
    const id = await new Promise<string>((resolve, reject) => {
      child.stdout.once('data', (d: Buffer) => resolve(d.toString().trim()));
      child.once('exit', (c) => reject(new Error(`child exited early (${c})`)));
    });
    // Wait until the job is well under way, then kill the process without warning.
    const watcher = new JobManager({ engine, dbPath: db, persistMs: 1e6 });
    for (let i = 0; i < 400; i++) {
      const j = watcher.get(id);
      if (j && j.progress > 20) break;
      await sleep(25);
    }
    expect(watcher.get(id)!.state).toBe('running');
    child.kill('SIGKILL');
    await new Promise((r) => child.once('exit', r));
    await watcher.close();
    expect(fs.existsSync(output)).toBe(false); // nothing visible from the dead run

    const jobs = new JobManager({ engine, dbPath: db, persistMs: 50 });
    const rec = jobs.recover();
    expect(rec.resumed).toEqual([id]);
    const done = await jobs.wait(id);
    expect(done.state).toBe('successful');
    expect(done.attempts).toBe(2);
    expect((await records(output)).equals(await records(input))).toBe(true);
    expect(fs.readdirSync(tmp).filter((f) => f.startsWith('crash-out.las.tmp'))).toEqual([]); // the dead run's scratch file is gone
    await jobs.close();
  }, 60_000);

  it('marks a job failed once it ran out of attempts', async () => {
    const db = path.join(tmp, 'e.sqlite');
    const a = new JobManager({ engine, dbPath: db, maxAttempts: 1 });
    const job = a.submit(linePlan([{ id: 'src', type: 'test.source', options: { points: 1e6, delayMs: 5 } }, { id: 'out', type: 'test.sink' }], { maxPackagePoints: 100 }), { processId: 'p' });
    await a.close(); // as if the process ended: the row stays "running"
    const b = new JobManager({ engine, dbPath: db, maxAttempts: 1 });
    expect(b.recover()).toEqual({ resumed: [], failed: [job.id] });
    expect(b.get(job.id)).toMatchObject({ state: 'failed', message: expect.stringMatching(/interrupted 1 times/) });
    await b.close();
  });
});
