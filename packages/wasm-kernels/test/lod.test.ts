import { beforeAll, describe, expect, it } from 'vitest';
import { loadKernel, reference, type Box3, type LodKernel } from '../src/index.ts';
import { ensureWasmBuilt, expectArraysEqual, randomInts, rng } from './helpers.ts';

let lod: LodKernel;
beforeAll(async () => {
  ensureWasmBuilt();
  lod = await loadKernel('lod');
});

describe('morton_codes', () => {
  it('matches the bit-by-bit definition, including clamping', () => {
    const rand = rng(1);
    const n = 5000;
    const x = randomInts(n, -(2 ** 31), 2 ** 31 - 1, rand);
    const y = randomInts(n, -1000, 1 << 22, rand);
    const z = randomInts(n, 0, 1 << 21, rand);
    x[0] = y[0] = z[0] = -5; // below min -> 0
    x[1] = y[1] = z[1] = 2 ** 31 - 1; // saturates at 2^21 - 1
    for (const [min, shift] of [
      [[0, 0, 0], 0],
      [[-(2 ** 31), -1000, 0], 11],
      [[-(2 ** 31), -1000, 0], 0],
      [[-(2 ** 31), -(2 ** 31), -(2 ** 31)], 40],
    ] as const) {
      const codes = lod.mortonCodes(x, y, z, min, shift);
      expectArraysEqual(codes, reference.mortonCodes(x, y, z, min, shift));
      for (let i = 0; i < 300; i++) {
        const q = (v: number, m: number) => reference.mortonQuantize(v, m, shift);
        expect(codes[i]).toBe(reference.mortonCodeSlow(q(x[i], min[0]), q(y[i], min[1]), q(z[i], min[2])));
      }
    }
    expect(lod.mortonCodes(x, y, z, [0, 0, 0], 0)[1]).toBe((1n << 63n) - 1n);
  });
});

describe('sort_by_key_u64', () => {
  it('is a stable sort with the permutation (random + duplicate-heavy keys)', () => {
    const rand = rng(2);
    for (const [n, distinct] of [
      [0, 1],
      [1, 1],
      [7, 3],
      [10_000, 2 ** 53],
      [50_001, 17],
    ] as const) {
      const keys = new BigUint64Array(n);
      for (let i = 0; i < n; i++) keys[i] = (BigInt(Math.floor(rand() * distinct)) * 0x9e3779b97f4a7c15n) & 0xffffffffffffffffn;
      const got = lod.sortByKeyU64(keys);
      const ref = reference.sortByKeyU64(keys);
      expectArraysEqual(got.perm, ref.perm);
      expectArraysEqual(got.keys, ref.keys);
      // independent oracle: Array.sort by (key, index)
      const idx = Array.from({ length: n }, (_, i) => i).sort((a, b) => (keys[a] < keys[b] ? -1 : keys[a] > keys[b] ? 1 : a - b));
      expectArraysEqual(got.perm, idx);
      expectArraysEqual(got.keys, idx.map((i) => keys[i]));
    }
  });

  it('skips constant digits correctly (keys only differ in high bits)', () => {
    const keys = new BigUint64Array([5n << 60n, 1n << 60n, 5n << 60n, 0n, 7n << 60n]);
    const { keys: k, perm } = lod.sortByKeyU64(keys);
    expectArraysEqual(perm, [3, 1, 0, 2, 4]);
    expectArraysEqual(k, [0n, 1n << 60n, 5n << 60n, 5n << 60n, 7n << 60n]);
  });
});

describe('mortonOrder', () => {
  it('equals the TS reference on random clouds', () => {
    const rand = rng(3);
    const n = 200_000;
    const x = randomInts(n, -500_000, 500_000, rand);
    const y = randomInts(n, -500_000, 500_000, rand);
    const z = randomInts(n, 0, 1000, rand); // many equal codes after the shift
    for (const shift of [0, 4, 12]) {
      const min = [-500_000, -500_000, 0] as const;
      const perm = lod.mortonOrder(x, y, z, min, shift);
      expectArraysEqual(perm, reference.mortonOrder(x, y, z, min, shift));
      const { perm: p2, codes } = lod.mortonSort(x, y, z, min, shift);
      expectArraysEqual(p2, perm);
      for (let i = 1; i < n; i++) if (codes[i - 1] > codes[i]) throw new Error(`codes not sorted at ${i}`);
    }
  });
});

describe('grid_subsample', () => {
  const rand = rng(4);
  const n = 100_000;
  const x = randomInts(n, 1000, 1000 + (1 << 16), rand);
  const y = randomInts(n, 1000, 1000 + (1 << 16), rand);
  const z = randomInts(n, 1000, 1000 + (1 << 14), rand);
  const box: Box3 = { min: [1000, 1000, 1000], max: [1000 + (1 << 16), 1000 + (1 << 16), 1000 + (1 << 16)] };

  it.each([1, 2, 16, 64, 128, 1000, 2 ** 20])('equals the reference with %i cells per axis', (cells) => {
    const flags = lod.gridSubsample(x, y, z, n, box, cells);
    const ref = reference.gridSubsample(x, y, z, n, box, cells);
    expectArraysEqual(flags, ref);
    const count = flags.reduce((s, v) => s + v, 0);
    if (cells === 1) expect(count).toBe(1);
    expect(count).toBeGreaterThan(0);
  });

  it('handles points outside the box, n < length, non-cubic and flat boxes, duplicates', () => {
    const m = 30_000;
    const xs = randomInts(m, -100, 300, rand);
    const ys = randomInts(m, -100, 300, rand);
    const zs = randomInts(m, 0, 3, rand); // many exact duplicates / ties
    for (const b of [
      { min: [0, 0, 0], max: [200, 200, 200] },
      { min: [0.5, -3.25, 0], max: [100.5, 50, 2] },
      { min: [0, 0, 1], max: [256, 256, 1] },
    ] as Box3[]) {
      for (const cells of [3, 16, 100]) {
        expectArraysEqual(lod.gridSubsample(xs, ys, zs, m - 17, b, cells), reference.gridSubsample(xs, ys, zs, m - 17, b, cells));
      }
    }
  });

  it('picks the point closest to the cell centre (ties: lowest index)', () => {
    const xs = new Int32Array([1, 9, 5, 5, 14, 12]);
    const ys = new Int32Array([5, 5, 4, 6, 5, 5]);
    const zs = new Int32Array([5, 5, 5, 5, 5, 5]);
    // 2 cells of 10 along x (cells=2 over a 20^3 box): centres x=5 and x=15
    const flags = lod.gridSubsample(xs, ys, zs, 6, { min: [0, 0, 0], max: [20, 20, 20] }, 2);
    expectArraysEqual(flags, [0, 0, 1, 0, 1, 0]);
  });

  it('rejects bad arguments', () => {
    expect(() => lod.gridSubsample(x, y, z, n, box, 0)).toThrow(RangeError);
    expect(() => lod.gridSubsample(x, y, z, n + 1, box, 8)).toThrow(RangeError);
    expect(lod.gridSubsample(x, y, z, 0, box, 8)).toHaveLength(0);
  });
});

describe('heap', () => {
  it('refreshes views after memory growth and frees', () => {
    const { heap } = lod;
    const a = heap.allocFrom(new Int32Array([1, 2, 3]));
    const before = heap.buffer.byteLength;
    const big = heap.alloc(Uint8Array, before * 2); // forces memory.grow
    expect(heap.buffer.byteLength).toBeGreaterThan(before);
    expect(heap.growthCount).toBeGreaterThan(0);
    expectArraysEqual(a.array, [1, 2, 3]); // view re-created on the new buffer
    big.free();
    a.free();
    expect(() => a.array).toThrow(/after free/);
    expect(lod.version).toBe(2);
  });
});
