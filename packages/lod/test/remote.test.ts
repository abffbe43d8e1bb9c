/**
 * The ingest's remote tasks without Redis: a queue double hands each task straight to an IngestWorker (the
 * worker's side, with its own folder and threads), files staged in a LocalBlobStore. The staging must not
 * change a node; results are taken in key order whatever order they arrive in; a worker refuses paths that
 * would leave its folder. (The real queue, SeaweedFS and killed workers: tests/cluster-ingest.test.ts.)
 */
import { createHash } from 'node:crypto';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { afterAll, describe, expect, it } from 'vitest';
import { LocalBlobStore } from '@vantage/storage';
import { Store } from '@vantage/store';
import { ingest } from '../src/ingest.ts';
import { IngestWorker } from '../src/remote-worker.ts';
import { inKeyOrder, type RemoteTask, type TaskSubmitter } from '../src/remote.ts';
import { startWorkers } from '../src/dispatch.ts';
import { sharedData } from '../../../tests/data.ts';

const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-lod-remote-'));
afterAll(() => fs.rmSync(tmp, { recursive: true, force: true }));

async function rows(dir: string, id: string): Promise<string[]> {
  const store = Store.open(dir, { create: false });
  try {
    return store.nodes(id).map((n) => `${n.key} ${n.numPoints} ${n.childMask} ${n.byteSize ? createHash('sha256').update(store.readNodePayload(id, n)).digest('hex') : '-'}`);
  } finally {
    await store.close();
  }
}

describe('ingest tasks staged through object storage', () => {
  it('gives the nodes of a local ingest and leaves no temporary object', async () => {
    const file = sharedData('pdal/las_with_several_extra_byte_bloc.laz');
    const opts = { workers: 2, memory: 24 * 2 ** 20, maxLeafPoints: 20_000, gridSize: 64 };
    await ingest(path.join(tmp, 'local'), [file], { id: 'd', ...opts });
    const blobs = new LocalBlobStore(path.join(tmp, 'blobs'));
    const pool = startWorkers(2);
    const worker = new IngestWorker({ blobs, dir: path.join(tmp, 'worker'), pool });
    let tasks = 0;
    // Results come back in a shuffled order (each task waits a random few ms), as from several workers.
    const queue: TaskSubmitter = {
      run: async <R>(_kind: string, payload: unknown) => {
        tasks++;
        const r = await worker.run(JSON.parse(JSON.stringify(payload)) as RemoteTask);
        await new Promise((res) => setTimeout(res, Math.random() * 20));
        return JSON.parse(JSON.stringify(r)) as R;
      },
    };
    try {
      await ingest(path.join(tmp, 'staged'), [file], { id: 'd', ...opts, cluster: { queue, blobs } });
    } finally {
      await pool.close();
      worker.close();
    }
    expect(tasks).toBeGreaterThan(10);
    const want = await rows(path.join(tmp, 'local'), 'd');
    expect(want.length).toBeGreaterThan(20);
    expect(await rows(path.join(tmp, 'staged'), 'd')).toEqual(want);
    const left: string[] = [];
    for await (const o of blobs.list('tmp/')) left.push(o.key);
    expect(left).toEqual([]);
  }, 120_000);

  it('takes results in key order whatever order they arrive in', async () => {
    const keys = ['r2', 'r10', 'r0', 'r11', 'r3'];
    const taken: string[] = [];
    const take = inKeyOrder<{ key: string }>(keys, async (r) => { taken.push(r.key); });
    await Promise.all(['r3', 'r11', 'r2', 'r0', 'r10'].map((key) => take({ key })));
    expect(taken).toEqual(['r0', 'r10', 'r11', 'r2', 'r3']);
  });

  it('refuses a task whose paths would leave the worker folder', async () => {
    const blobs = new LocalBlobStore(path.join(tmp, 'blobs2'));
    const pool = startWorkers(1);
    const worker = new IngestWorker({ blobs, dir: path.join(tmp, 'worker2'), pool });
    try {
      const task = { kind: 'chunk', key: 'r0', files: [{ path: '../../etc/passwd', count: 1 }], count: 1, rootPath: 'roots/r0.bin', layout: {} };
      await expect(worker.run({ prefix: 'tmp/ingest/x@1', task } as unknown as RemoteTask)).rejects.toThrow(/bad relative path "..\/..\/etc\/passwd"/);
      await expect(worker.run({ prefix: '../x', task } as unknown as RemoteTask)).rejects.toThrow(/not a task of an ingest/);
    } finally {
      await pool.close();
      worker.close();
    }
  });
});
