import { beforeAll, describe, expect, it } from 'vitest';
import { loadKernel, type LodKernel } from '../src/index.ts';
import { ensureWasmBuilt, expectArraysEqual } from './helpers.ts';

let lod: LodKernel;
beforeAll(async () => {
  ensureWasmBuilt();
  lod = await loadKernel('lod');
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
