import { describe, expect, it } from 'vitest';
import { describeScene, generateScene, sceneChanges } from '../src/index.ts';
import { hashChunks } from './helpers.ts';

describe('scene: determinism and exact counts', () => {
  it('same seed + options give identical points, whatever the chunk size', () => {
    const a = hashChunks(generateScene({ points: 150_000, seed: 7 }));
    const b = hashChunks(generateScene({ points: 150_000, seed: 7 }, 7_777));
    expect(a.count).toBe(150_000);
    expect(b.count).toBe(150_000);
    expect(b.hash).toBe(a.hash);
    const c = hashChunks(generateScene({ points: 150_000, seed: 8 }));
    expect(c.hash).not.toBe(a.hash);
    const e2 = hashChunks(generateScene({ points: 150_000, seed: 7, epoch: 2 }));
    expect(e2.hash).not.toBe(a.hash);
  });

  it.each([
    [1, 1],
    [1_000, 100],
    [1_000, 1 << 20],
    [123_457, 10_000],
    [2_000_000, 300_000],
  ])('exactly %i points in chunks of %i', (n, chunk) => {
    const { count, sizes } = hashChunks(generateScene({ points: n, seed: 3 }, chunk));
    expect(count).toBe(n);
    for (let i = 0; i < sizes.length - 1; i++) expect(sizes[i]).toBe(chunk);
    expect(sizes[sizes.length - 1]).toBeGreaterThan(0);
    expect(sizes[sizes.length - 1]).toBeLessThanOrEqual(chunk);
  });

  it('exact counts for other seeds, extents and epochs', () => {
    for (const opts of [
      { points: 54_321, seed: 11, epoch: 2 as const },
      { points: 20_000, seed: 5, extent: 400 }, // sparse
      { points: 300_000, seed: 9, extent: 60 }, // very dense
      { points: 77_777, seed: 2, origin: [300000, 5000000] as [number, number] },
    ]) {
      expect(hashChunks(generateScene(opts, 4096)).count).toBe(opts.points);
    }
  });

  it('zero points yields nothing; bad options throw', () => {
    expect([...generateScene({ points: 0 })]).toHaveLength(0);
    expect(() => [...generateScene({ points: -1 })]).toThrow();
    expect(() => [...generateScene({ points: 1.5 })]).toThrow();
    expect(() => [...generateScene({ points: 10 }, 0)]).toThrow();
    expect(() => describeScene({ points: 10, epoch: 3 as 1 })).toThrow();
  });

  it('describeScene: header fields', () => {
    const info = describeScene({ points: 1_000_000 });
    expect(info.scale).toEqual([0.001, 0.001, 0.001]);
    expect(info.offset).toEqual([500000, 5400000, 0]);
    expect(info.pointFormat).toBe(7);
    expect(info.crs.epsg).toBe(32632);
    expect(info.crs.wkt).toContain('UTM zone 32N');
    expect(info.expectedPoints).toBe(1_000_000);
    expect(info.extent).toBeCloseTo(Math.sqrt(1_000_000 / 9), 6);
    expect(info.bounds.max[0] - info.bounds.min[0]).toBeCloseTo(info.extent, 6);
    expect(info.bounds.max[2]).toBeGreaterThan(info.bounds.min[2]);
    expect(describeScene({ points: 10, origin: [1, 2] }).offset).toEqual([1, 2, 0]);
  });

  it('sceneChanges: the four kinds, in real coordinates, independent of the epoch option', () => {
    const ch = sceneChanges({ points: 1_000_000 });
    expect(ch.map((c) => c.kind).sort()).toEqual(['building-demolished', 'building-new', 'stockpile', 'trees-felled']);
    for (const c of ch) {
      expect(c.polygon.length).toBeGreaterThanOrEqual(4);
      for (const [x, y] of c.polygon) {
        expect(x).toBeGreaterThan(500000); expect(x).toBeLessThan(500000 + 334);
        expect(y).toBeGreaterThan(5400000); expect(y).toBeLessThan(5400000 + 334);
      }
    }
    expect(ch.find((c) => c.kind === 'stockpile')!.expectedDz).toBe(5);
    expect(sceneChanges({ points: 1_000_000, epoch: 1 })).toEqual(ch);
    expect(sceneChanges({ points: 1_000 })).toEqual([]); // too small for change sites
  });
});
