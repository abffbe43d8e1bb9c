import { WasmHeap } from './heap.ts';
import {
  compileKernel,
  instantiateKernel,
  type BaseExports,
  type KernelName,
  type LoadKernelOptions,
} from './loader.ts';

/** An x, y, z triple (a viewpoint, a voxel edge per axis). */
export type Vec3Tuple = readonly [number, number, number];

/** Raw exports of lod.wasm (pointers are byte addresses in `memory`). */
export interface LodExports extends BaseExports {
  /**
   * Decodes fields of the records rec[pts[i]] into columns and their min/max (spec: 4 u32 per field,
   * see wasm/src/lod.cpp; ranges: 2 f64 per field).
   */
  gather_fields(rec: number, rl: number, pts: number, n: number, spec: number, nfields: number, out: number, ranges: number): void;
  /** Octree of a build chunk's records; writes a result block's address to *result. Returns 0, 1 (bad arguments), 2 (OOM). */
  build_tree(rec: number, rl: number, n: number, ox: number, oy: number, oz: number, sideBits: number, gridSize: number, maxLeaf: number, maxDepth: number, result: number): number;
  build_tree_free(result: number): void;
  /** One node column as the vpc2 payload format stores it; returns the constant-plane mask (| 256: stored raw). */
  encode_planes(src: number, ref: number, n: number, size: number, transform: number, dst: number, tmp: number): number;
}

/** Raw exports of knn.wasm (see wasm/src/knn.cpp for the exact semantics). */
export interface KnnExports extends BaseExports {
  /** Returns 0, 1 (bad k / nCore), 2 (out of memory). */
  knn_mean_distances(xyz: number, n: number, nCore: number, k: number, mean: number, kth: number): number;
  /** knn_mean_distances with nCore = n; k = 0 gives NaN. Returns 0, 1 (k > 1024), 2. */
  sor_mean_distances(xyz: number, n: number, k: number, out: number): number;
  knn_search(xyz: number, n: number, nCore: number, k: number, indices: number, dist2: number): number;
  radius_counts(xyz: number, n: number, nCore: number, radius: number, cap: number, out: number): number;
  normals(xyz: number, n: number, nCore: number, k: number, vx: number, vy: number, vz: number, normals: number, curvature: number, eigenvalues: number, kth: number): number;
  eigen_scales(xyz: number, n: number, nCore: number, ks: number, nScales: number, eigenvalues: number, normals: number, kthAll: number, kth: number): number;
  /** Writes the address of a result block to *result. Returns 0, 1 (bad leaf), 2 (OOM), 3 (index beyond int32). */
  voxel_grid(xyz: number, n: number, lx: number, ly: number, lz: number, result: number): number;
  voxel_grid_free(result: number): void;
  /** 0 automatic, 1 column grid only, 2 kd-tree only (tests). */
  knn_set_search_mode(mode: number): void;
  knn_last_used_tree(): number;
  knn_last_column_size(): number;
}

abstract class KernelBase<E extends BaseExports> {
  constructor(
    /** Raw wasm exports (for zero-copy use with `heap`). */
    readonly raw: E,
    /** Allocator / typed views into this instance's memory. */
    readonly heap: WasmHeap,
  ) {}
  /** `kernel_version()` of the loaded module. */
  get version(): number {
    return this.raw.kernel_version() >>> 0;
  }
  get memory(): WebAssembly.Memory {
    return this.raw.memory;
  }
}

/**
 * lod.wasm: the ingest's octree, record gather and byte planes. No typed wrappers: its one caller
 * (packages/lod/src/wasm-chunk.ts) keeps its buffers in the module's memory across calls and uses `raw`.
 */
export class LodKernel extends KernelBase<LodExports> {}

/** Largest k of the kNN kernels. */
export const KNN_MAX_K = 1024;

function checkXyz(xyz: Float32Array): number {
  if (!(xyz instanceof Float32Array)) throw new RangeError('xyz must be a Float32Array of interleaved x, y, z');
  if (xyz.length % 3 !== 0) throw new RangeError(`xyz length ${xyz.length} is not a multiple of 3`);
  const n = xyz.length / 3;
  if (n > 0xfffffffe) throw new RangeError(`too many points (${n})`);
  return n;
}

function checkCore(nCore: number, n: number): number {
  if (!Number.isInteger(nCore) || nCore < 0 || nCore > n) throw new RangeError(`nCore must be an integer in [0, ${n}] (the number of points), got ${nCore}`);
  return nCore;
}

function checkK(k: number, min = 1): number {
  if (!Number.isInteger(k) || k < min || k > KNN_MAX_K) throw new RangeError(`k must be an integer in [${min}, ${KNN_MAX_K}], got ${k}`);
  return k;
}

function knnStatus(fn: string, rc: number): void {
  if (rc === 0) return;
  if (rc === 2) throw new RangeError(`${fn}: out of wasm memory`);
  if (rc === 3) throw new RangeError(`${fn}: a voxel index is outside the int32 range (leaf too small for the coordinates)`);
  throw new RangeError(`${fn}: invalid arguments (code ${rc})`);
}

export interface KnnMeanResult {
  /** Per core point: PCL SOR's mean distance to its k nearest neighbours (self excluded). */
  mean: Float32Array<ArrayBuffer>;
  /** Per core point: distance to its k-th neighbour (+Infinity when fewer than k others exist). */
  kth: Float32Array<ArrayBuffer>;
}

export interface KnnSearchResult {
  /** nCore*k input indices, ascending distance, the query itself first; 0xffffffff where fewer than k points exist. */
  indices: Uint32Array<ArrayBuffer>;
  /** nCore*k squared float distances (+Infinity for missing entries). */
  dist2: Float32Array<ArrayBuffer>;
}

export interface NormalsResult {
  /** 3*nCore unit normals (PCL NormalEstimation, flipped towards the viewpoint). */
  normals: Float32Array<ArrayBuffer>;
  /** nCore: |lambda0 / (lambda0 + lambda1 + lambda2)| (PCL: lambda0 / trace of the covariance). */
  curvature: Float32Array<ArrayBuffer>;
  /** 3*nCore covariance eigenvalues, ascending. */
  eigenvalues: Float32Array<ArrayBuffer>;
  /** nCore: distance of the farthest of the k points used (+Infinity when fewer than k exist). */
  kth: Float32Array<ArrayBuffer>;
}

export interface EigenScalesResult {
  /** 3*nCore*S eigenvalues, ascending, of point i at scale s from 3*(i*S + s). */
  eigenvalues: Float32Array<ArrayBuffer>;
  /** 3*nCore*S unit eigenvectors of the smallest eigenvalue (sign unspecified), same layout. */
  normals: Float32Array<ArrayBuffer>;
  /** nCore*S distances of the ks[s]-th nearest point (+Infinity when fewer exist). */
  kthAll: Float32Array<ArrayBuffer>;
  /** nCore: the distance at the largest scale (what bounds the neighbourhood a halo must cover). */
  kth: Float32Array<ArrayBuffer>;
}

export interface VoxelGridResult {
  /** 3*m voxel indices ix, iy, iz = floor(p * (1 / leaf)) (float arithmetic, origin 0, as PCL VoxelGrid). */
  keys: Int32Array<ArrayBuffer>;
  /** 3*m coordinate sums (double, in input order). */
  sums: Float64Array<ArrayBuffer>;
  /** m point counts. */
  counts: Uint32Array<ArrayBuffer>;
  /** 3*m centroids (float(sum / count)). */
  centroids: Float32Array<ArrayBuffer>;
}

/**
 * PCL-compatible neighbourhood kernels. All inputs are interleaved float32
 * xyz of n points; the first `nCore` points are queried, all n points are
 * neighbour candidates (halo points from adjacent tiles go after the core).
 * Non-finite points are never neighbours (and give NaN results as queries).
 */
export class KnnKernel extends KernelBase<KnnExports> {
  /**
   * PCL StatisticalOutlierRemoval step 1 for the first nCore points: mean of
   * the distances (float sqrt of the float squared distance, summed in double
   * in ascending order, divided by k, rounded to float) to the k nearest
   * neighbours excluding the point itself; bit-identical to PCL 1.13. With
   * fewer than k other points: the mean over those (NaN when none), kth = +Infinity.
   */
  knnMeanDistances(xyz: Float32Array, nCore: number, k: number): KnnMeanResult {
    const n = checkXyz(xyz);
    checkCore(nCore, n);
    checkK(k);
    return this.heap.scoped((s) => {
      const hxyz = s.allocFrom(xyz);
      const mean = s.alloc(Float32Array, nCore), kth = s.alloc(Float32Array, nCore);
      knnStatus('knnMeanDistances', this.raw.knn_mean_distances(hxyz.ptr, n, nCore, k, mean.ptr, kth.ptr));
      return { mean: mean.copyOut(), kth: kth.copyOut() };
    });
  }

  /** {@link knnMeanDistances} of every point (nCore = n); k = 0 gives NaN. */
  sorMeanDistances(xyz: Float32Array, k: number): Float32Array<ArrayBuffer> {
    const n = checkXyz(xyz);
    checkK(k, 0);
    return this.heap.scoped((s) => {
      const hxyz = s.allocFrom(xyz);
      const out = s.alloc(Float32Array, n);
      knnStatus('sorMeanDistances', this.raw.sor_mean_distances(hxyz.ptr, n, k, out.ptr));
      return out.copyOut();
    });
  }

  /**
   * Number of OTHER points within `radius` of each core point, with PCL
   * RadiusOutlierRemoval's comparison: (double) float squared distance <=
   * radius * radius (double). Counting stops at `cap` (a ROR with min
   * neighbours m needs only cap = m: inlier iff count >= m).
   */
  radiusCounts(xyz: Float32Array, nCore: number, radius: number, cap = 0xffffffff): Uint32Array<ArrayBuffer> {
    const n = checkXyz(xyz);
    checkCore(nCore, n);
    if (typeof radius !== 'number' || !Number.isFinite(radius) || radius < 0) throw new RangeError(`radius must be a finite number >= 0, got ${radius}`);
    if (!Number.isInteger(cap) || cap < 0 || cap > 0xffffffff) throw new RangeError(`cap must be an integer in [0, 2^32 - 1], got ${cap}`);
    return this.heap.scoped((s) => {
      const hxyz = s.allocFrom(xyz);
      const out = s.alloc(Uint32Array, nCore);
      knnStatus('radiusCounts', this.raw.radius_counts(hxyz.ptr, n, nCore, radius, cap >>> 0, out.ptr));
      return out.copyOut();
    });
  }

  /** The k nearest points (the query itself included, first) of each core point, as PCL's nearestKSearch. */
  knnSearch(xyz: Float32Array, nCore: number, k: number): KnnSearchResult {
    const n = checkXyz(xyz);
    checkCore(nCore, n);
    checkK(k);
    if (nCore * k > 0x3fffffff) throw new RangeError(`nCore * k = ${nCore * k} results is too many for one call`);
    return this.heap.scoped((s) => {
      const hxyz = s.allocFrom(xyz);
      const idx = s.alloc(Uint32Array, nCore * k), d2 = s.alloc(Float32Array, nCore * k);
      knnStatus('knnSearch', this.raw.knn_search(hxyz.ptr, n, nCore, k, idx.ptr, d2.ptr));
      return { indices: idx.copyOut(), dist2: d2.copyOut() };
    });
  }

  /**
   * PCL NormalEstimation with setKSearch(k) (k counts the query point) for the
   * core points: PCA of the k nearest, normal of the smallest eigenvalue
   * flipped so that (viewpoint - p) . n >= 0, curvature lambda0 / trace.
   */
  normals(xyz: Float32Array, nCore: number, k: number, viewpoint: Vec3Tuple = [0, 0, 0]): NormalsResult {
    const n = checkXyz(xyz);
    checkCore(nCore, n);
    checkK(k);
    if (!Array.isArray(viewpoint) || viewpoint.length !== 3 || !viewpoint.every((v) => typeof v === 'number' && Number.isFinite(v)))
      throw new RangeError(`viewpoint must be 3 finite numbers, got ${String(viewpoint)}`);
    return this.heap.scoped((s) => {
      const hxyz = s.allocFrom(xyz);
      const nrm = s.alloc(Float32Array, 3 * nCore), curv = s.alloc(Float32Array, nCore);
      const ev = s.alloc(Float32Array, 3 * nCore), kth = s.alloc(Float32Array, nCore);
      knnStatus('normals', this.raw.normals(hxyz.ptr, n, nCore, k, viewpoint[0], viewpoint[1], viewpoint[2], nrm.ptr, curv.ptr, ev.ptr, kth.ptr));
      return { normals: nrm.copyOut(), curvature: curv.copyOut(), eigenvalues: ev.copyOut(), kth: kth.copyOut() };
    });
  }

  /**
   * PCA of the ks[0] < ks[1] < … nearest points (the query included) of each core point, from one search
   * of the largest k: the covariance of each prefix (in double about the query point), its eigenvalues and
   * the eigenvector of the smallest (as `normals` solves them). For eigen-features at several scales.
   */
  eigenScales(xyz: Float32Array, nCore: number, ks: readonly number[]): EigenScalesResult {
    const n = checkXyz(xyz);
    checkCore(nCore, n);
    if (!Array.isArray(ks) || ks.length < 1 || ks.length > 16 || !ks.every((k, i) => Number.isInteger(k) && k >= 3 && k <= KNN_MAX_K && (i === 0 || k > ks[i - 1])))
      throw new RangeError(`ks must be 1-16 ascending integers in [3, ${KNN_MAX_K}], got ${String(ks)}`);
    const S = ks.length;
    return this.heap.scoped((s) => {
      const hxyz = s.allocFrom(xyz);
      const hks = s.allocFrom(Uint32Array.from(ks));
      const ev = s.alloc(Float32Array, 3 * nCore * S), nrm = s.alloc(Float32Array, 3 * nCore * S);
      const kAll = s.alloc(Float32Array, nCore * S), kth = s.alloc(Float32Array, nCore);
      knnStatus('eigenScales', this.raw.eigen_scales(hxyz.ptr, n, nCore, hks.ptr, S, ev.ptr, nrm.ptr, kAll.ptr, kth.ptr));
      return { eigenvalues: ev.copyOut(), normals: nrm.copyOut(), kthAll: kAll.copyOut(), kth: kth.copyOut() };
    });
  }

  /**
   * PCL VoxelGrid bookkeeping: the occupied voxels (leaf edge(s) are rounded to
   * float as PCL's setLeafSize does), sorted by (iz, iy, ix) (PCL's output
   * order), with double sums and counts so that callers can merge the same key
   * across packages, and the centroids. Non-finite points are skipped.
   */
  voxelGrid(xyz: Float32Array, leaf: number | Vec3Tuple): VoxelGridResult {
    const n = checkXyz(xyz);
    const l = typeof leaf === 'number' ? [leaf, leaf, leaf] : leaf;
    if (!Array.isArray(l) || l.length !== 3 || !l.every((v) => typeof v === 'number' && Number.isFinite(v) && Math.fround(v) > 0))
      throw new RangeError(`leaf must be a positive finite number or 3 of them, got ${String(leaf)}`);
    return this.heap.scoped((s) => {
      const hxyz = s.allocFrom(xyz);
      const res = s.alloc(Uint32Array, 1);
      knnStatus('voxelGrid', this.raw.voxel_grid(hxyz.ptr, n, l[0], l[1], l[2], res.ptr));
      const block = res.array[0];
      try {
        const head = new Uint32Array(this.memory.buffer, block, 5);
        const m = head[0];
        const buf = this.memory.buffer;
        return {
          keys: new Int32Array(buf, head[1], 3 * m).slice(),
          sums: new Float64Array(buf, head[2], 3 * m).slice(),
          counts: new Uint32Array(buf, head[3], m).slice(),
          centroids: new Float32Array(buf, head[4], 3 * m).slice(),
        };
      } finally {
        this.raw.voxel_grid_free(block);
      }
    });
  }

  /** Testing hook: 'auto' (default), or force the column grid or the kd-tree search structure. */
  setSearchMode(mode: 'auto' | 'grid' | 'tree'): void {
    this.raw.knn_set_search_mode(mode === 'grid' ? 1 : mode === 'tree' ? 2 : 0);
  }

  /** Diagnostics of the last kNN / radius call: the structure used and the grid's column size. */
  lastSearchInfo(): { structure: 'grid' | 'tree'; columnSize: number } {
    return { structure: this.raw.knn_last_used_tree() ? 'tree' : 'grid', columnSize: this.raw.knn_last_column_size() };
  }
}

/**
 * PCL StatisticalOutlierRemoval's second pass, reproduced exactly: feed the
 * mean distances of all points with {@link add} in point order (as PCL sums
 * them), then {@link threshold}. PCL: sum += d and sqSum += d*d (a float
 * product) in double over the valid points; mean = sum / n, variance =
 * (sqSum - sum*sum / n) / (n - 1), threshold = mean + stdMul * sqrt(variance);
 * a point is an outlier iff d > threshold. PCL gives invalid (non-finite)
 * points the distance 0 without counting them in n; here non-finite means are
 * skipped likewise and {@link isOutlier} treats them as 0.
 */
export class SorStatistics {
  #sum = 0;
  #sqSum = 0;
  #count = 0;

  /** Accumulate mean distances (call in point order for bit-identical results). */
  add(mean: ArrayLike<number>): this {
    let sum = this.#sum, sq = this.#sqSum, count = this.#count;
    for (let i = 0; i < mean.length; i++) {
      const d = Math.fround(mean[i]);
      if (!Number.isFinite(d)) continue;
      sum += d;
      sq += Math.fround(d * d);
      count++;
    }
    this.#sum = sum;
    this.#sqSum = sq;
    this.#count = count;
    return this;
  }

  /** Number of valid (finite) distances added. */
  get count(): number {
    return this.#count;
  }

  get sum(): number {
    return this.#sum;
  }

  get sqSum(): number {
    return this.#sqSum;
  }

  /** mean, sample standard deviation (n - 1) and mean + stdMul * stddev, in PCL's double arithmetic. */
  threshold(stdMul: number): { mean: number; stddev: number; threshold: number } {
    if (typeof stdMul !== 'number' || !Number.isFinite(stdMul)) throw new RangeError(`stdMul must be a finite number, got ${stdMul}`);
    const n = this.#count;
    const mean = this.#sum / n;
    const variance = (this.#sqSum - (this.#sum * this.#sum) / n) / (n - 1);
    const stddev = Math.sqrt(variance);
    return { mean, stddev, threshold: mean + stdMul * stddev };
  }

  /** PCL's rule: outlier iff d > threshold (a non-finite d counts as 0). */
  static isOutlier(d: number, threshold: number): boolean {
    return (Number.isFinite(d) ? Math.fround(d) : 0) > threshold;
  }

  /** Indices i (offset by `base`) of the outliers among `mean`. */
  static outliers(mean: ArrayLike<number>, threshold: number, base = 0): number[] {
    const out: number[] = [];
    for (let i = 0; i < mean.length; i++) if (SorStatistics.isOutlier(mean[i], threshold)) out.push(base + i);
    return out;
  }
}

export interface KernelMap {
  lod: LodKernel;
  knn: KnnKernel;
}

/**
 * Load a kernel: a fresh instance (own memory) of the compiled module, which
 * is cached per location. Node: reads wasm/build/<name>.wasm (or `opts.url`);
 * browser: fetches `opts.url` (default resolved from import.meta.url).
 */
export async function loadKernel<N extends keyof KernelMap>(name: N, opts: LoadKernelOptions = {}): Promise<KernelMap[N]> {
  const module = await compileKernel(name, opts);
  if (name === 'lod') {
    const { exports, heap } = await instantiateKernel<LodExports>(module, opts);
    for (const f of ['gather_fields', 'build_tree', 'build_tree_free', 'encode_planes'] as const)
      if (typeof exports[f] !== 'function') throw new Error(`lod.wasm does not export ${f}() - rebuild with npm run build:wasm`);
    return new LodKernel(exports, heap) as KernelMap[N];
  }
  if (name === 'knn') {
    const { exports, heap } = await instantiateKernel<KnnExports>(module, opts);
    for (const f of ['knn_mean_distances', 'sor_mean_distances', 'knn_search', 'radius_counts', 'normals', 'eigen_scales', 'voxel_grid', 'voxel_grid_free'] as const)
      if (typeof exports[f] !== 'function') throw new Error(`knn.wasm does not export ${f}() - rebuild with npm run build:wasm`);
    return new KnnKernel(exports, heap) as KernelMap[N];
  }
  throw new Error(`unknown wasm kernel '${String(name)}' (expected 'lod' or 'knn')`);
}
