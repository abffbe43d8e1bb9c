/**
 * The uploads database on both drivers (sqlite file, PostgreSQL schema `uploads`): what the queue and the
 * service rely on — conditional updates (status and worker, a null worker matching a null one), the quota's
 * active bytes, dataset ids reserved once among uploads racing for them, and progress stopping at a cancel.
 */
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { startPostgres, type RunningPostgres } from '@vantage/cluster';
import { UPLOAD_HOST, UploadsDb, progressWriter } from '../src/index.ts';
import { IngestQueue } from '../src/queue.ts';

const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-uploads-db-'));
let pg: RunningPostgres | undefined;
beforeAll(async () => {
  pg = await startPostgres({ dir: path.join(tmp, 'pg') });
});
afterAll(async () => {
  await pg?.stop();
  fs.rmSync(tmp, { recursive: true, force: true });
});

const backends: [string, (name: string) => Promise<string>][] = [
  ['sqlite', async (name) => path.join(tmp, `${name}.sqlite`)],
  ['postgres', async (name) => pg!.database(name)],
];
const row = (id: string, userId = 'u1', size = 10) => ({ id, userId, username: userId, filename: `${id}.las`, size, name: null, crs: null, sha256: null, workspace: null });

describe.each(backends)('uploads database on %s', (backend, dbFor) => {
  it('updates only rows in the given status and of the given worker (null matches null)', async () => {
    const db = await UploadsDb.open(await dbFor(`upd_${backend}`));
    try {
      const r = await db.insert(row('a'));
      expect(r).toMatchObject({ status: 'uploading', worker: null, attempts: 0, warnings: [], size: 10 });
      expect(await db.update('a', { status: 'verifying', worker: 41 }, ['queued'])).toBe(false);
      expect(await db.update('a', { status: 'verifying' }, ['uploading'], null)).toBe(true);
      expect(await db.update('a', { worker: 42 }, undefined, 7)).toBe(false);
      expect(await db.update('a', { worker: 42, warnings: ['w1'] }, ['verifying'], null)).toBe(true);
      expect(await db.update('a', { attempts: 1 }, ['verifying'], 42)).toBe(true);
      expect(await db.get('a')).toMatchObject({ status: 'verifying', worker: 42, attempts: 1, warnings: ['w1'] });
      await db.insert(row('b', 'u1', 5_000_000_000)); // past 2^32: BIGINT on PostgreSQL
      await db.insert(row('c', 'u2'));
      expect(await db.activeBytes('u1')).toBe(5_000_000_010);
      expect((await db.list('u1')).map((x) => x.id).sort()).toEqual(['a', 'b']);
      expect((await db.withStatus(['verifying'])).map((x) => x.id)).toEqual(['a']);
    } finally {
      await db.close();
    }
  });

  it('two connections reserving dataset ids at once never get the same one', async () => {
    const target = await dbFor(`res_${backend}`);
    const a = await UploadsDb.open(target);
    const b = await UploadsDb.open(target);
    try {
      const ids = Array.from({ length: 6 }, (_, i) => `r${i}`);
      for (const id of ids) {
        await a.insert(row(id));
        await a.update(id, { status: 'verifying' });
      }
      function* candidates(): Generator<string> {
        yield 'site';
        for (let k = 2; ; k++) yield `site-${k}`;
      }
      const got = await Promise.all(ids.map((id, i) => (i % 2 ? a : b).reserveDataset(id, candidates(), (x) => x === 'site-3')));
      expect(new Set(got).size).toBe(ids.length);
      expect(got).not.toContain('site-3');
      expect([...got].sort()).toEqual(['site', 'site-2', 'site-4', 'site-5', 'site-6', 'site-7']);
    } finally {
      await a.close();
      await b.close();
    }
  });

  it('progress is written while ingesting and a cancel stops the ingest', async () => {
    const db = await UploadsDb.open(await dbFor(`prog_${backend}`));
    try {
      await db.insert(row('p'));
      await db.update('p', { status: 'ingesting' });
      const report = progressWriter(db, 'p', 1000);
      report({ phase: 'distribute', done: 500, total: 1000, unit: 'points' });
      await report.flush();
      expect(await db.get('p')).toMatchObject({ stage: 'distribute', pointsDone: 300, pointsTotal: 1000 });
      await db.update('p', { status: 'cancelled' });
      // sqlite: the very next step; PostgreSQL: the step after the write that found it.
      let threw = 0;
      for (const phase of ['split', 'build', 'top'] as const) {
        try {
          report({ phase, done: 0, total: 1, unit: 'chunks' });
        } catch (e) {
          expect((e as Error).message).toBe('cancelled by the user');
          threw++;
          break;
        }
        await report.flush();
      }
      expect(threw).toBe(1);
      expect((await db.get('p'))!.stage).toBe('distribute'); // nothing written after the cancel
    } finally {
      await db.close();
    }
  });

  it("a restart resumes this host's interrupted uploads only, never another host's", async () => {
    const db = await UploadsDb.open(await dbFor(`hosts_${backend}`));
    const dead = 2 ** 22 + 1; // never a live pid on Linux
    try {
      expect((await db.insert(row('mine'))).host).toBe(UPLOAD_HOST);
      await db.insert(row('theirs'));
      for (const id of ['mine', 'theirs']) await db.update(id, { status: 'ingesting', worker: dead });
      // As if a replica on another machine had taken it (a shared PostgreSQL): its pid is dead *here* only.
      await db.update('theirs', { host: 'another-host' });
      const removed: string[] = [];
      const queue = new IngestQueue({
        db, storeDir: tmp, fileOf: (id) => path.join(tmp, 'no-such-dir', id), removeFile: async (id) => void removed.push(id),
        // Neither is reached for these rows (no dataset reserved; the file is missing): the queue's own paths only.
        store: { getDataset: () => undefined, hasDataset: () => false } as never, access: {} as never,
      });
      expect(await queue.recover()).toEqual({ resumed: ['mine'], completed: [] });
      // Ours: its file is gone, so it ends failed with the reason; theirs: untouched.
      for (let i = 0; i < 100 && (await db.get('mine'))!.status !== 'failed'; i++) await new Promise((r) => setTimeout(r, 20));
      expect(await db.get('mine')).toMatchObject({ status: 'failed', errorCode: 'interrupted', worker: process.pid });
      expect(await db.get('theirs')).toMatchObject({ status: 'ingesting', worker: dead, host: 'another-host', attempts: 0 });
      expect(removed).toEqual(['mine']);
      await queue.close();
    } finally {
      await db.close();
    }
  });
});
