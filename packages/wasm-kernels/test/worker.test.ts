import { Worker } from 'node:worker_threads';
import { beforeAll, describe, expect, it } from 'vitest';
import { compileKernel, reference } from '../src/index.ts';
import { ensureWasmBuilt, expectArraysEqual, randomInts, rng } from './helpers.ts';

beforeAll(() => ensureWasmBuilt());

// With tsx 4.23 on Node 20, `new Worker(tsFile, { execArgv: ['--import', 'tsx'] })`
// fails with "Unknown file extension .ts": tsx only registers its ESM hooks on
// the main thread unless worker_threads.isInternalThread exists (Node >= 22.22.3).
// So the portable entry is a .mjs file that calls tsx's register() API.
const [major, minor, patch] = process.versions.node.split('.').map(Number) as [number, number, number];
const tsxRegistersInWorkers = major > 24 || (major === 24 && minor >= 11) || (major === 22 && (minor > 22 || (minor === 22 && patch >= 3)));

type WorkerReply = { version: number; perm: Uint32Array; flags: Uint8Array; sor: Float32Array };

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
  const n = 20_000;
  const x = randomInts(n, 0, 1 << 20, rand);
  const y = randomInts(n, 0, 1 << 20, rand);
  const z = randomInts(n, 0, 1 << 20, rand);
  const xyz = new Float32Array(3 * 2000).map(() => rand());

  it('loads the wasm from disk in a worker and matches the reference', async () => {
    const r = await runWorker({ x, y, z, xyz });
    expect(r.version).toBe(2);
    expectArraysEqual(r.perm, reference.mortonOrder(x, y, z, [0, 0, 0], 0));
    expectArraysEqual(r.flags, reference.gridSubsample(x, y, z, n, { min: [0, 0, 0], max: [1 << 20, 1 << 20, 1 << 20] }, 32));
    const ref = reference.sorMeanDistancesBruteForce(xyz, 4);
    for (let i = 0; i < ref.length; i++) expect(Math.abs(r.sor[i] - ref[i])).toBeLessThanOrEqual(1e-5 * ref[i]);
  });

  it('accepts a WebAssembly.Module compiled on the main thread', async () => {
    const module = await compileKernel('lod');
    const r = await runWorker({ x, y, z, xyz, module });
    expectArraysEqual(r.perm, reference.mortonOrder(x, y, z, [0, 0, 0], 0));
  });

  it.skipIf(!tsxRegistersInWorkers)('also runs as a .ts worker with execArgv --import tsx (newer Node only)', async () => {
    const r = await runWorker({ x, y, z, xyz }, 'ts');
    expectArraysEqual(r.perm, reference.mortonOrder(x, y, z, [0, 0, 0], 0));
  });
});
