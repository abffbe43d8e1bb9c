import { beforeAll, describe, expect, it } from 'vitest';
import { loadKernel, type KnnKernel } from '../src/index.ts';
import * as reference from './reference.ts';
import { ensureWasmBuilt, rng } from './helpers.ts';

let knn: KnnKernel;
beforeAll(async () => {
  ensureWasmBuilt();
  knn = await loadKernel('knn');
});

function expectClose(got: Float32Array, want: Float32Array, rel = 1e-5): void {
  expect(got.length).toBe(want.length);
  for (let i = 0; i < want.length; i++) {
    if (Number.isNaN(want[i])) {
      expect(got[i]).toBeNaN();
      continue;
    }
    const err = Math.abs(got[i] - want[i]);
    if (err > rel * Math.abs(want[i]) && err > 1e-12) throw new Error(`point ${i}: ${got[i]} vs ${want[i]} (rel ${err / want[i]})`);
  }
}

function uniform(n: number, seed: number, scale = 1): Float32Array {
  const rand = rng(seed);
  return Float32Array.from({ length: 3 * n }, () => rand() * scale);
}

describe('sor_mean_distances', () => {
  it.each([1, 4, 8, 16])('matches brute-force kNN on 3000 uniform points (k=%i)', (k) => {
    const xyz = uniform(3000, 10 + k, 100);
    const want = reference.sorMeanDistancesBruteForce(xyz, k);
    expectClose(knn.sorMeanDistances(xyz, k), want);
    expectClose(reference.sorMeanDistances(xyz, k), want, 1e-12); // TS kd-tree reference
  });

  it('matches brute force on a clustered cloud with duplicate points and LiDAR-like offsets', () => {
    const rand = rng(99);
    const n = 4000;
    const xyz = new Float32Array(3 * n);
    for (let i = 0; i < n; i++) {
      const c = Math.floor(rand() * 5);
      xyz[3 * i] = 500_000 + c * 10 + rand();
      xyz[3 * i + 1] = 4_000_000 + c * 7 + rand() * 0.5;
      xyz[3 * i + 2] = 100 + rand() * 0.1;
    }
    for (let i = 0; i < 200; i++) xyz.copyWithin(3 * (n - 1 - i), 3 * i, 3 * i + 3); // duplicates
    const want = reference.sorMeanDistancesBruteForce(xyz, 8);
    expectClose(knn.sorMeanDistances(xyz, 8), want, 1e-5);
    expectClose(reference.sorMeanDistances(xyz, 8), want, 1e-12);
  });

  it('handles tiny inputs: n <= k uses n-1 neighbours; n <= 1 or k = 0 gives NaN', () => {
    const xyz = new Float32Array([0, 0, 0, 3, 4, 0, 0, 0, 1]);
    expectClose(knn.sorMeanDistances(xyz, 8), reference.sorMeanDistancesBruteForce(xyz, 8));
    expect(knn.sorMeanDistances(xyz, 8)[0]).toBeCloseTo(3, 6);
    expect(knn.sorMeanDistances(new Float32Array([1, 2, 3]), 8)[0]).toBeNaN();
    expect(knn.sorMeanDistances(xyz, 0)[1]).toBeNaN();
    expect(knn.sorMeanDistances(new Float32Array(0), 8)).toHaveLength(0);
    expect(() => knn.sorMeanDistances(xyz, 2000)).toThrow(RangeError);
    expect(() => knn.sorMeanDistances(new Float32Array(4), 2)).toThrow(RangeError);
  });
});
