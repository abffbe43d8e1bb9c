import { Worker } from 'node:worker_threads';
import { beforeAll, describe, expect, it } from 'vitest';
import { compileKernel } from '../src/index.ts';
import { ensureWasmBuilt, rng } from './helpers.ts';
import * as reference from './reference.ts';

beforeAll(() => ensureWasmBuilt());

// With tsx 4.23 on Node 20, `new Worker(tsFile, { execArgv: ['--import', 'tsx'] })`
// fails with "Unknown file extension .ts": tsx only registers its ESM hooks on
// the main thread unless worker_threads.isInternalThread exists (Node >= 22.22.3).
// So the portable entry is a .mjs file that calls tsx's register() API.
const [major, minor, patch] = process.versions.node.split('.').map(Number) as [number, number, number];
const tsxRegistersInWorkers = major > 24 || (major === 24 && minor >= 11) || (major === 22 && (minor > 22 || (minor === 22 && patch >= 3)));

type WorkerReply = { lodVersion: number; sor: Float32Array };

function runWorker(data: Record<string, unknown>, entry: 'mjs' | 'ts' = 'mjs'): Promise<WorkerReply> {
  const worker =
    entry === 'mjs'
      ? new Worker(new URL('./fixtures/kernel-worker.mjs', import.meta.url), { workerData: data })
      : new Worker(new URL('./fixtures/kernel-worker.ts', import.meta.url), { workerData: data, execArgv: ['--import', 'tsx'] });
  return new Promise((resolve, reject) => {
    worker.once('message', (m) => {
      resolve(m);
      void worker.terminate();
    });
    worker.once('error', reject);
    worker.once('exit', (code) => reject(new Error(`worker exited with code ${code} before replying`)));
  });
}

describe('kernels inside worker_threads', () => {
  const rand = rng(7);
  const xyz = new Float32Array(3 * 2000).map(() => rand());
  const want = reference.sorMeanDistancesBruteForce(xyz, 4);
  function expectSor(got: Float32Array): void {
    expect(got).toHaveLength(want.length);
    for (let i = 0; i < want.length; i++) expect(Math.abs(got[i] - want[i])).toBeLessThanOrEqual(1e-5 * want[i]);
  }

  it('loads the wasm from disk in a worker and matches the reference', async () => {
    const r = await runWorker({ xyz });
    expect(r.lodVersion).toBe(2);
    expectSor(r.sor);
  });

  it('accepts a WebAssembly.Module compiled on the main thread', async () => {
    const module = await compileKernel('knn');
    expectSor((await runWorker({ xyz, module })).sor);
  });

  it.skipIf(!tsxRegistersInWorkers)('also runs as a .ts worker with execArgv --import tsx (newer Node only)', async () => {
    expectSor((await runWorker({ xyz }, 'ts')).sor);
  });
});
