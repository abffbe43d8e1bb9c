/**
 * The k-NN recompute of unsure points (spatial.ts): each unsure point is recomputed over the points within its
 * first-pass k-th distance, which bounds the true one. Far outliers (noise high above the ground) used to be
 * recomputed with a halo of that whole distance around their tile: most of the cloud, indexed once per tile.
 */
import { describe, expect, it } from 'vitest';
import { TileGrid, runNeighbourhood, type NodeIO } from '../src/index.ts';
import { syntheticInfo } from './helpers.ts';
import { rng } from '../../../tests/random.ts';

/** A 100 m × 100 m ground of n points (z 0..0.5) and a few points 80 m up: the shape of a scene with noise. */
function ground(n: number, seed = 1): { xyz: Float32Array; high: number[] } {
  const r = rng(seed);
  const xyz = new Float32Array(3 * n);
  for (let i = 0; i < n; i++) { xyz[3 * i] = r() * 100 - 50; xyz[3 * i + 1] = r() * 100 - 50; xyz[3 * i + 2] = r() * 0.5; }
  const high = [7, 1234, n - 3];
  for (const i of high) xyz[3 * i + 2] = 80 + (i % 5);
  return { xyz, high };
}

const dist = (p: Float32Array, i: number, j: number) => Math.hypot(p[3 * i] - p[3 * j], p[3 * i + 1] - p[3 * j + 1], p[3 * i + 2] - p[3 * j + 2]);

describe('TileGrid.gatherBalls', () => {
  it('holds the core points first, then every other point within each one\'s radius, once; and little else for a far outlier', () => {
    const n = 40_000;
    const { xyz, high } = ground(n);
    const info = { ...syntheticInfo(n), min: [-50, -50, 0] as [number, number, number], max: [50, 50, 85] as [number, number, number] };
    const grid = new TileGrid(info, [0, 0, 0], 5_000);
    grid.add(xyz, 0);
    const tiles = grid.finish();
    expect(tiles.length).toBeGreaterThan(4);
    const tile = tiles.find((t) => high.some((h) => t.idx.includes(h)))!;
    const core = Uint32Array.from(high.filter((h) => tile.idx.includes(h)), (h) => tile.idx.indexOf(h));
    // The radius a first pass over the tile alone gives: the 8th distance among the tile's points.
    const radius = Float32Array.from(core, (c) => {
      const own = tile.idx[c];
      const d = [...tile.idx].filter((j) => j !== own).map((j) => dist(xyz, own, j)).sort((a, b) => a - b);
      return d[7];
    });
    const g = grid.gatherBalls(tile, core, radius);
    expect(g.nCore).toBe(core.length);
    expect([...g.coreIdx]).toEqual([...core].map((c) => tile.idx[c]));
    const got = new Set<string>();
    for (let i = g.nCore; i < g.xyz.length / 3; i++) got.add(`${g.xyz[3 * i]},${g.xyz[3 * i + 1]},${g.xyz[3 * i + 2]}`);
    expect(got.size).toBe(g.xyz.length / 3 - g.nCore); // no point twice
    // Every point of the whole cloud within a core point's radius is there (brute force over all points).
    const want = new Set<string>();
    for (let k = 0; k < core.length; k++) {
      const own = tile.idx[core[k]];
      for (let j = 0; j < n; j++) if (j !== own && !high.includes(j) && dist(xyz, own, j) <= radius[k]) want.add(`${xyz[3 * j]},${xyz[3 * j + 1]},${xyz[3 * j + 2]}`);
    }
    for (const w of want) expect(got.has(w), w).toBe(true);
    expect(want.size).toBeGreaterThan(0);
    // A far outlier's ball touches the ground in a small cap: a few hundred points, not the cloud's 40,000.
    expect(g.xyz.length / 3).toBeLessThan(n / 20);
  });
});

/** k-NN mean distances by brute force in JS, as the knnMean kernel returns them; records the points of each task. */
function fakeIo(sizes: { points: number; core: number }[]): NodeIO {
  const run = async (task: { op: string; args: { xyz: Float32Array; nCore: number; k: number } }) => {
    const { xyz, nCore, k } = task.args;
    const m = xyz.length / 3;
    sizes.push({ points: m, core: nCore });
    const mean = new Float32Array(nCore), kth = new Float32Array(nCore);
    for (let i = 0; i < nCore; i++) {
      const d: number[] = [];
      for (let j = 0; j < m; j++) if (j !== i) d.push(dist(xyz, i, j));
      d.sort((a, b) => a - b);
      mean[i] = d.slice(0, k).reduce((a, b) => a + b, 0) / k;
      kth[i] = d.length >= k ? d[k - 1] : Infinity;
    }
    return { mean, kth };
  };
  return { kernels: { run, workers: 1, maxWorkers: 1 }, checkpoint: async () => {}, report: () => {} } as unknown as NodeIO;
}

describe('runNeighbourhood with far outliers', () => {
  it('gives every point its exact k-NN mean, and recomputes the outliers over a few points, not the cloud', async () => {
    const n = 6_000, k = 8;
    const { xyz, high } = ground(n, 2);
    const info = { ...syntheticInfo(n), min: [-50, -50, 0] as [number, number, number], max: [50, 50, 85] as [number, number, number] };
    const grid = new TileGrid(info, [0, 0, 0], 1_000);
    grid.add(xyz, 0);
    const sizes: { points: number; core: number }[] = [];
    const mean = new Float32Array(n).fill(NaN);
    // A first halo far too small for the outliers (80 m up), wide enough for the ground (k-th distance ~2 m).
    const r = await runNeighbourhood(fakeIo(sizes), grid, { op: 'knnMean', args: { k }, margin: 5, onResult: (idx, res) => { for (let i = 0; i < idx.length; i++) mean[idx[i]] = res.mean[i]; } });
    expect(r.retried).toBeGreaterThanOrEqual(high.length);
    for (const i of [...high, 0, 1, 2, 2999, n - 1]) {
      const d = [];
      for (let j = 0; j < n; j++) if (j !== i) d.push(dist(xyz, i, j));
      d.sort((a, b) => a - b);
      expect(mean[i], `point ${i}`).toBeCloseTo(d.slice(0, k).reduce((a, b) => a + b, 0) / k, 4);
    }
    // The recompute tasks (a handful of core points, where a tile's first pass has hundreds) hold a few hundred
    // points at most.
    const redo = sizes.filter((t) => t.core <= high.length);
    expect(redo.length).toBeGreaterThan(0);
    expect(Math.max(...redo.map((t) => t.points))).toBeLessThan(n / 10);
  });
});
