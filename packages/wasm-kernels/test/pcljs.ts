/**
 * pcl.js (PCL 1.13 compiled to wasm) as a test oracle and benchmark baseline.
 *
 * Loads the package's Node CommonJS build (`dist/node/pcl.cjs.js`; the
 * browser CJS build `dist/pcl.cjs.js` dereferences `window` in init() and the
 * ESM builds break on Node). Clouds are filled and results read straight
 * through the module's heap views instead of per-point embind calls (1 M
 * `push_back`s would cost seconds). Layout (wasm32, libc++): a
 * `pcl::PointCloud<PointT>` starts with its PCLHeader (32 bytes), then the
 * `points` std::vector, whose first two words are its begin/end pointers;
 * PointXYZ is 16 bytes (x, y, z, 1), pcl::Normal 32 bytes (normal[4],
 * curvature, 3 floats padding). (`cloud._native.points` is an embind *copy*
 * of the vector: writing to it does not change the cloud.)
 */
import { createRequire } from 'node:module';

/* eslint-disable @typescript-eslint/no-explicit-any */
type Native = any;

export interface PclModule {
  /** The pcl.js namespace (PointCloud, StatisticalOutlierRemoval, ...). */
  PCL: any;
  /** The emscripten module (HEAPF32, HEAPU32, ...; views are replaced on memory growth). */
  core: any;
}

let loading: Promise<PclModule> | undefined;

export function loadPcl(): Promise<PclModule> {
  loading ??= (async () => {
    const require = createRequire(import.meta.url);
    const PCL = require('pcl.js') // exports map, condition node+require: dist/node/pcl.cjs.js;
    if (!(globalThis as any).__PCLCore__) await PCL.init();
    return { PCL, core: (globalThis as any).__PCLCore__ };
  })();
  return loading;
}

/** begin/end byte addresses of the std::vector at byte address p. */
function vectorAt(core: any, p: number): [number, number] {
  return [core.HEAPU32[p >>> 2] >>> 0, core.HEAPU32[(p >>> 2) + 1] >>> 0];
}

/** begin/end byte addresses of the std::vector behind an embind handle. */
function vectorRange(core: any, vec: Native): [number, number] {
  return vectorAt(core, vec.$$.ptr >>> 0);
}

const POINTS_OFFSET = 32; // offsetof(pcl::PointCloud<T>, points)

/** begin/end byte addresses of a cloud's points. */
function cloudPoints(core: any, cloud: any): [number, number] {
  return vectorAt(core, (cloud._native.$$.ptr >>> 0) + POINTS_OFFSET);
}

/** A PointCloud<PointXYZ> holding the interleaved float32 xyz (caller deletes it with `.manager.delete()`). */
export function makeCloud(m: PclModule, xyz: Float32Array): any {
  const { PCL, core } = m;
  const n = xyz.length / 3;
  const cloud = new PCL.PointCloud(PCL.PointXYZ);
  cloud.resize(n);
  const [begin, end] = cloudPoints(core, cloud);
  if (end - begin !== 16 * n) throw new Error(`unexpected PointXYZ layout: ${end - begin} bytes for ${n} points`);
  const heap: Float32Array = core.HEAPF32; // read after resize (memory may have grown)
  const base = begin >> 2;
  for (let i = 0; i < n; i++) {
    heap[base + 4 * i] = xyz[3 * i];
    heap[base + 4 * i + 1] = xyz[3 * i + 1];
    heap[base + 4 * i + 2] = xyz[3 * i + 2];
    heap[base + 4 * i + 3] = 1;
  }
  return cloud;
}

/** Copy of a std::vector<int> (pcl::Indices) behind an embind handle. */
export function readIndices(m: PclModule, vec: Native): Int32Array {
  const [begin, end] = vectorRange(m.core, vec);
  return (m.core.HEAP32 as Int32Array).slice(begin >> 2, end >> 2);
}

function remainingIndices(n: number, removed: Int32Array): Int32Array {
  const flag = new Uint8Array(n);
  for (const i of removed) flag[i] = 1;
  const kept = new Int32Array(n - removed.length);
  let o = 0;
  for (let i = 0; i < n; i++) if (!flag[i]) kept[o++] = i;
  if (o !== kept.length) throw new Error('removed indices are not unique');
  return kept;
}

export interface FilterResult {
  /** Indices of the removed points (ascending). */
  removed: Int32Array;
  /** Indices of the kept points (ascending). */
  kept: Int32Array;
  /** Time of the PCL filter call alone (cloud already built), ms. */
  ms: number;
}

function runFilter(m: PclModule, cloud: any, filter: any): FilterResult {
  const n = cloud.size as number;
  filter.setInputCloud(cloud);
  const t0 = performance.now();
  const out = filter.filter();
  const ms = performance.now() - t0;
  const removed = readIndices(m, filter._native.getRemovedIndices());
  const outSize = out.size as number;
  out.manager.delete();
  filter.manager.delete();
  removed.sort();
  if (outSize + removed.length !== n) throw new Error(`filter kept ${outSize} and removed ${removed.length} of ${n} points`);
  return { removed, kept: remainingIndices(n, removed), ms };
}

/** pcl::StatisticalOutlierRemoval (setMeanK(k), setStddevMulThresh(stdMul)). */
export function pclSor(m: PclModule, cloud: any, k: number, stdMul: number): FilterResult {
  const f = new m.PCL.StatisticalOutlierRemoval(m.PCL.PointXYZ, true);
  f.setMeanK(k);
  f.setStddevMulThresh(stdMul);
  return runFilter(m, cloud, f);
}

/** pcl::RadiusOutlierRemoval (setRadiusSearch(radius), setMinNeighborsInRadius(minPts)). */
export function pclRor(m: PclModule, cloud: any, radius: number, minPts: number): FilterResult {
  const f = new m.PCL.RadiusOutlierRemoval(m.PCL.PointXYZ, true);
  f.setRadiusSearch(radius);
  f.setMinNeighborsInRadius(minPts);
  return runFilter(m, cloud, f);
}

/** pcl::VoxelGrid centroids, interleaved xyz in PCL's output order. */
export function pclVoxelGrid(m: PclModule, cloud: any, leaf: [number, number, number]): Float32Array {
  const f = new m.PCL.VoxelGrid(m.PCL.PointXYZ);
  f.setLeafSize(leaf[0], leaf[1], leaf[2]);
  f.setInputCloud(cloud);
  const out = f.filter();
  const [begin, end] = cloudPoints(m.core, out);
  const pts = (m.core.HEAPF32 as Float32Array).subarray(begin >> 2, end >> 2);
  const res = new Float32Array((pts.length / 4) * 3);
  for (let i = 0; i < pts.length / 4; i++) res.set(pts.subarray(4 * i, 4 * i + 3), 3 * i);
  out.manager.delete();
  f.manager.delete();
  return res;
}

/** pcl::NormalEstimation with setKSearch(k) (default search: pcl::search::KdTree). */
export function pclNormals(
  m: PclModule,
  cloud: any,
  k: number,
  viewpoint?: [number, number, number],
): { normals: Float32Array; curvature: Float32Array } {
  const { PCL, core } = m;
  const ne = new PCL.NormalEstimation();
  ne.setInputCloud(cloud);
  ne.setKSearch(k);
  if (viewpoint) ne.setViewPoint(viewpoint[0], viewpoint[1], viewpoint[2]);
  const out = new PCL.PointCloud(PCL.Normal);
  ne.compute(out);
  const [begin, end] = cloudPoints(core, out);
  const n = (end - begin) / 32; // pcl::Normal: normal[4], curvature, 3 floats padding
  const f32 = (core.HEAPF32 as Float32Array).subarray(begin >> 2, end >> 2);
  const normals = new Float32Array(3 * n);
  const curvature = new Float32Array(n);
  for (let i = 0; i < n; i++) {
    normals[3 * i] = f32[8 * i];
    normals[3 * i + 1] = f32[8 * i + 1];
    normals[3 * i + 2] = f32[8 * i + 2];
    curvature[i] = f32[8 * i + 4];
  }
  out.manager.delete();
  ne.manager.delete();
  return { normals, curvature };
}

/** pcl::KdTreeFLANN nearestKSearch for the given query indices (sorted results). */
export function pclKnn(m: PclModule, cloud: any, queries: ArrayLike<number>, k: number): { indices: Int32Array; dist2: Float32Array } {
  const { PCL, core } = m;
  const tree = new PCL.KdTreeFLANN(PCL.PointXYZ);
  tree.setInputCloud(cloud);
  const indices = new Int32Array(queries.length * k).fill(-1);
  const dist2 = new Float32Array(queries.length * k).fill(Infinity);
  const pts = cloud.points;
  for (let q = 0; q < queries.length; q++) {
    const r = tree.nearestKSearch(pts.get(queries[q]), k);
    const idx = readIndices(m, r.indices._native);
    const [b, e] = vectorRange(core, r.distances._native);
    indices.set(idx, q * k);
    dist2.set((core.HEAPF32 as Float32Array).subarray(b >> 2, e >> 2), q * k);
    r.indices.manager.delete();
    r.distances.manager.delete();
  }
  tree.manager.delete();
  return { indices, dist2 };
}
