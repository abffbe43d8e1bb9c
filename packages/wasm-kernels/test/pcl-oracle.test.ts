/**
 * The knn.wasm kernels against pcl.js (PCL 1.13 compiled to wasm) on real files: statistical and radius
 * outlier removal must give PCL's exact index sets; kNN distances, VoxelGrid centroids and normals agree
 * within float tolerance. MANIFEST figures (autzen_trim, local origin 636000, 848900, 0) are asserted too.
 */
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { loadKernel, SorStatistics, type KnnKernel } from '../src/index.ts';
import { loadPcl, makeCloud, pclKnn, pclNormals, pclRor, pclSor, pclVoxelGrid, type PclModule } from './pcljs.ts';
import { readLocalXyz, readXyz, sharedData } from './lidar.ts';

let knn: KnnKernel, pcl: PclModule;
let autzen: Float32Array, autzenCloud: any; // eslint-disable-line @typescript-eslint/no-explicit-any

beforeAll(async () => {
  knn = await loadKernel('knn');
  pcl = await loadPcl();
  autzen = await readXyz(sharedData('pdal/autzen_trim.las'), [636000, 848900, 0]);
  autzenCloud = makeCloud(pcl, autzen);
});

afterAll(() => {
  autzenCloud?.manager.delete();
});

function sorOutliers(xyz: Float32Array, k: number, m: number): { removed: Int32Array; t: ReturnType<SorStatistics['threshold']> } {
  const n = xyz.length / 3;
  const { mean } = knn.knnMeanDistances(xyz, n, k);
  const t = new SorStatistics().add(mean).threshold(m);
  return { removed: Int32Array.from(SorStatistics.outliers(mean, t.threshold)), t };
}

describe('statistical outlier removal equals PCL', () => {
  it('autzen_trim, k 8, 2 sigma and 1 sigma: the same removed indices; the MANIFEST figures', () => {
    const ref = pclSor(pcl, autzenCloud, 8, 2);
    const ours = sorOutliers(autzen, 8, 2);
    expect(ours.removed.length).toBe(4_133);
    expect(ours.removed).toEqual(ref.removed);
    expect(ours.t.mean).toBeCloseTo(2.81656, 4);
    expect(ours.t.stddev).toBeCloseTo(1.2853, 4);
    expect(ours.t.threshold).toBeCloseTo(5.38716, 4);
    const one = sorOutliers(autzen, 8, 1);
    expect(110_000 - one.removed.length).toBe(99_613);
    expect(one.removed).toEqual(pclSor(pcl, autzenCloud, 8, 1).removed);
  });

  it.each([
    ['lidr/Megaplot.laz', 6, 1.5],
    ['isprs/samp41-utm.laz', 12, 2],
    ['lastools/house.laz', 8, 3],
  ])('%s, k %i, %f sigma: the same removed indices', async (file, k, m) => {
    const { xyz } = await readLocalXyz(sharedData(file));
    const cloud = makeCloud(pcl, xyz);
    try {
      const ref = pclSor(pcl, cloud, k, m);
      const ours = sorOutliers(xyz, k, m);
      expect(ref.removed.length).toBeGreaterThan(0);
      expect(ours.removed).toEqual(ref.removed);
    } finally {
      cloud.manager.delete();
    }
  });

  it('the grid and the kd-tree search structures give identical means', () => {
    const n = autzen.length / 3;
    knn.setSearchMode('grid');
    const grid = knn.knnMeanDistances(autzen, n, 8);
    knn.setSearchMode('tree');
    const tree = knn.knnMeanDistances(autzen, n, 8);
    knn.setSearchMode('auto');
    expect(Buffer.from(grid.mean.buffer).equals(Buffer.from(tree.mean.buffer))).toBe(true);
    expect(Buffer.from(grid.kth.buffer).equals(Buffer.from(tree.kth.buffer))).toBe(true);
  });
});

describe('radius outlier removal equals PCL', () => {
  it.each([
    [3, 4, 88_149],
    [1.5, 2, undefined],
    [6, 20, undefined],
  ])('autzen_trim, radius %f, min %i', (radius, min, kept) => {
    const n = autzen.length / 3;
    const counts = knn.radiusCounts(autzen, n, radius, min);
    const removed: number[] = [];
    for (let i = 0; i < n; i++) if (counts[i] < min) removed.push(i);
    const ref = pclRor(pcl, autzenCloud, radius, min);
    if (kept !== undefined) expect(n - removed.length).toBe(kept);
    expect(Int32Array.from(removed)).toEqual(ref.removed);
  });

  it('uncapped counts equal brute force', () => {
    const { xyz } = { xyz: autzen.subarray(0, 3 * 5_000) };
    const n = 5_000, r = 4;
    const counts = knn.radiusCounts(xyz, n, r);
    for (let i = 0; i < n; i += 37) {
      let c = 0;
      for (let j = 0; j < n; j++) {
        if (j === i) continue;
        const dx = Math.fround(xyz[3 * i] - xyz[3 * j]), dy = Math.fround(xyz[3 * i + 1] - xyz[3 * j + 1]), dz = Math.fround(xyz[3 * i + 2] - xyz[3 * j + 2]);
        if (Math.fround(Math.fround(Math.fround(dx * dx) + Math.fround(dy * dy)) + Math.fround(dz * dz)) <= r * r) c++;
      }
      expect(counts[i]).toBe(c);
    }
  });
});

describe('kNN, voxel grid and normals agree with PCL', () => {
  it('kNN: the same squared distances as KdTreeFLANN for 300 queries, k 16', () => {
    const n = autzen.length / 3, k = 16;
    const queries = Array.from({ length: 300 }, (_, i) => (i * 7919) % n);
    const ref = pclKnn(pcl, autzenCloud, queries, k);
    const xyz = autzen;
    const res = knn.knnSearch(xyz, n, k);
    for (let q = 0; q < queries.length; q++) {
      const row = res.dist2.subarray(queries[q] * k, queries[q] * k + k);
      for (let j = 0; j < k; j++) expect(Math.abs(row[j] - ref.dist2[q * k + j])).toBeLessThanOrEqual(1e-5 * Math.max(1, ref.dist2[q * k + j]));
      expect(res.indices[queries[q] * k]).toBe(queries[q]);
    }
  });

  it.each([3, 1.25])('VoxelGrid leaf %f: the same voxels in the same order, centroids within 4 float ulps', (leaf) => {
    const ref = pclVoxelGrid(pcl, autzenCloud, [leaf, leaf, leaf]);
    const ours = knn.voxelGrid(autzen, leaf);
    if (leaf === 3) expect(ours.counts.length).toBe(55_826);
    expect(ours.centroids.length).toBe(ref.length);
    let worst = 0;
    // PCL sums in float, we sum in double: the centroids differ by rounding only.
    for (let i = 0; i < ref.length; i++) worst = Math.max(worst, Math.abs(ours.centroids[i] - ref[i]) / Math.max(1, Math.abs(ref[i])));
    expect(worst).toBeLessThan(4 * 2 ** -23);
    let total = 0;
    for (const c of ours.counts) total += c;
    expect(total).toBe(autzen.length / 3);
  });

  it('normals, k 10 and k 24: the same normal (sign included) and curvature within float tolerance', () => {
    const n = autzen.length / 3;
    const vp: [number, number, number] = [0, 0, 10_000];
    for (const k of [10, 24]) {
      const ref = pclNormals(pcl, autzenCloud, k, vp);
      const ours = knn.normals(autzen, n, k, vp);
      let bad = 0, valid = 0;
      for (let i = 0; i < n; i++) {
        if (!Number.isFinite(ref.normals[3 * i])) continue;
        valid++;
        const dot = ours.normals[3 * i] * ref.normals[3 * i] + ours.normals[3 * i + 1] * ref.normals[3 * i + 1] + ours.normals[3 * i + 2] * ref.normals[3 * i + 2];
        if (dot < 0.9999 || Math.abs(ours.curvature[i] - ref.curvature[i]) > 1e-4) bad++;
      }
      expect(valid).toBeGreaterThan(n * 0.99);
      // Near-degenerate neighbourhoods (two almost equal smallest eigenvalues, ties in the k-th neighbour)
      // are ill-conditioned in float; everything else must agree.
      expect(bad / valid).toBeLessThan(0.002);
    }
  });
});
