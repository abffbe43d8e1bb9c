import zlib from 'node:zlib';
import { describe, expect, it } from 'vitest';
import { compressPlanes } from '../src/brotli.ts';
import { rng } from '../../../tests/random.ts';

describe('compressPlanes', () => {
  it('gives each byte plane its own block: one brotli stream that decodes to the input', () => {
    // Planes of 50,000 bytes with disjoint alphabets (16 values each): a block's codes fitted to a mix of
    // two planes need more bits than codes of their own.
    const r = rng(5);
    const n = 50_000, bases = [0, 240, 100, 40];
    const bytes = new Uint8Array(bases.length * n + 20);
    bases.forEach((b, k) => { for (let i = 0; i < n; i++) bytes[20 + k * n + i] = b + Math.floor(r() * 16); });
    const planes = bases.map((_, k) => 20 + k * n);
    const split = compressPlanes(bytes, planes, 2);
    const whole = zlib.brotliCompressSync(bytes, { params: { [zlib.constants.BROTLI_PARAM_QUALITY]: 2 } });
    expect(new Uint8Array(zlib.brotliDecompressSync(split))).toEqual(bytes);
    expect(split.length).toBeLessThan(whole.length);
  });

  it('is exact for outputs larger than its output buffer, tiny inputs and no planes', () => {
    const r = rng(9);
    const big = Uint8Array.from({ length: 300_000 }, () => Math.floor(r() * 256)); // incompressible: > 64 KiB out
    const planes = Array.from({ length: 6 }, (_, i) => i * 50_000);
    expect(new Uint8Array(zlib.brotliDecompressSync(compressPlanes(big, planes, 2)))).toEqual(big);
    for (const bytes of [new Uint8Array(0), new Uint8Array([1, 2, 3])]) {
      expect(new Uint8Array(zlib.brotliDecompressSync(compressPlanes(bytes, [], 2)))).toEqual(bytes);
    }
    expect(new Uint8Array(zlib.brotliDecompressSync(compressPlanes(big, [], 5)))).toEqual(big);
  });
});
