import { WasmHeap } from './heap.ts';
import {
  compileKernel,
  instantiateKernel,
  type BaseExports,
  type KernelName,
  type LoadKernelOptions,
} from './loader.ts';
import { checkGridArgs, gridCellSizes, type Box3, type Vec3Tuple } from './reference.ts';

/** Raw exports of lod.wasm (pointers are byte addresses in `memory`). */
export interface LodExports extends BaseExports {
  morton_codes(x: number, y: number, z: number, n: number, minx: number, miny: number, minz: number, shift: number, out: number): void;
  /** Returns 0, or 1 when its scratch buffer could not be allocated. */
  sort_by_key_u64(keys: number, perm: number, n: number): number;
  /** Returns the number selected, or 0xffffffff (as -1) on bad args / OOM. */
  grid_subsample(
    x: number, y: number, z: number, n: number,
    minx: number, miny: number, minz: number,
    cellx: number, celly: number, cellz: number,
    cells: number, selected: number,
  ): number;
}

/** Raw exports of knn.wasm. */
export interface KnnExports extends BaseExports {
  /** Returns 0, or 1 when k > 1024. */
  sor_mean_distances(xyz: number, n: number, k: number, out: number): number;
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

function checkInt32(name: string, min: Vec3Tuple): [number, number, number] {
  for (const v of min) if (!Number.isInteger(v) || v < -(2 ** 31) || v >= 2 ** 31) throw new RangeError(`${name} must be int32, got ${v}`);
  return [min[0], min[1], min[2]];
}

function checkShift(shift: number): number {
  if (!Number.isInteger(shift) || shift < 0 || shift > 63) throw new RangeError(`shift must be an integer in [0, 63], got ${shift}`);
  return shift;
}

function checkSameLength(x: ArrayLike<number>, y: ArrayLike<number>, z: ArrayLike<number>): number {
  if (x.length !== y.length || x.length !== z.length) throw new RangeError(`x/y/z lengths differ (${x.length}/${y.length}/${z.length})`);
  return x.length;
}

export class LodKernel extends KernelBase<LodExports> {
  /** 63-bit Morton codes of ((v - min) >> shift) (each axis clamped to 21 bits). */
  mortonCodes(x: Int32Array, y: Int32Array, z: Int32Array, min: Vec3Tuple, shift: number): BigUint64Array<ArrayBuffer> {
    const n = checkSameLength(x, y, z);
    const [mx, my, mz] = checkInt32('min', min);
    return this.heap.scoped((s) => {
      const hx = s.allocFrom(x), hy = s.allocFrom(y), hz = s.allocFrom(z);
      const out = s.alloc(BigUint64Array, n);
      this.raw.morton_codes(hx.ptr, hy.ptr, hz.ptr, n, mx, my, mz, checkShift(shift), out.ptr);
      return out.copyOut();
    });
  }

  /** Stable radix sort: sorted copy of `keys` and perm (perm[i] = original index). */
  sortByKeyU64(keys: BigUint64Array): { keys: BigUint64Array<ArrayBuffer>; perm: Uint32Array<ArrayBuffer> } {
    const n = keys.length;
    return this.heap.scoped((s) => {
      const hk = s.allocFrom(keys);
      const hp = s.alloc(Uint32Array, n);
      if (this.raw.sort_by_key_u64(hk.ptr, hp.ptr, n) !== 0) throw new RangeError('sort_by_key_u64: out of wasm memory');
      return { keys: hk.copyOut(), perm: hp.copyOut() };
    });
  }

  /** Morton codes + stable sort in one go: perm and the sorted codes. */
  mortonSort(x: Int32Array, y: Int32Array, z: Int32Array, min: Vec3Tuple, shift: number): { perm: Uint32Array<ArrayBuffer>; codes: BigUint64Array<ArrayBuffer> } {
    return this.#mortonSort(x, y, z, min, shift, true) as { perm: Uint32Array<ArrayBuffer>; codes: BigUint64Array<ArrayBuffer> };
  }

  /** Permutation ordering the points by Morton code (stable): perm[i] = original index. */
  mortonOrder(x: Int32Array, y: Int32Array, z: Int32Array, min: Vec3Tuple, shift: number): Uint32Array<ArrayBuffer> {
    return this.#mortonSort(x, y, z, min, shift, false).perm;
  }

  #mortonSort(x: Int32Array, y: Int32Array, z: Int32Array, min: Vec3Tuple, shift: number, withCodes: boolean): { perm: Uint32Array<ArrayBuffer>; codes?: BigUint64Array<ArrayBuffer> } {
    const n = checkSameLength(x, y, z);
    const [mx, my, mz] = checkInt32('min', min);
    return this.heap.scoped((s) => {
      const codes = s.alloc(BigUint64Array, n);
      {
        const hx = s.allocFrom(x), hy = s.allocFrom(y), hz = s.allocFrom(z);
        this.raw.morton_codes(hx.ptr, hy.ptr, hz.ptr, n, mx, my, mz, checkShift(shift), codes.ptr);
        // free the coordinates before the sort's scratch allocation
        hx.free(); hy.free(); hz.free();
      }
      const perm = s.alloc(Uint32Array, n);
      if (this.raw.sort_by_key_u64(codes.ptr, perm.ptr, n) !== 0) throw new RangeError('sort_by_key_u64: out of wasm memory');
      return { perm: perm.copyOut(), codes: withCodes ? codes.copyOut() : undefined };
    });
  }

  /**
   * Potree-style grid subsampling of the first n points: a cells^3 grid over
   * `box`, one point per occupied cell (closest to the cell centre). Returns
   * 1/0 flags (length n).
   */
  gridSubsample(x: Int32Array, y: Int32Array, z: Int32Array, n: number, box: Box3, cells: number): Uint8Array<ArrayBuffer> {
    checkGridArgs(n, Math.min(x.length, y.length, z.length), cells);
    const [cx, cy, cz] = gridCellSizes(box, cells);
    return this.heap.scoped((s) => {
      const hx = s.allocFrom(x, n), hy = s.allocFrom(y, n), hz = s.allocFrom(z, n);
      const flags = s.alloc(Uint8Array, n);
      const count = this.raw.grid_subsample(hx.ptr, hy.ptr, hz.ptr, n, box.min[0], box.min[1], box.min[2], cx, cy, cz, cells, flags.ptr) >>> 0;
      if (count === 0xffffffff) throw new RangeError('grid_subsample: bad arguments or out of wasm memory');
      return flags.copyOut();
    });
  }
}

export class KnnKernel extends KernelBase<KnnExports> {
  /**
   * Mean distance of every point to its k nearest neighbours, excluding itself
   * (PCL SOR step 1). xyz: interleaved float32; k <= 1024.
   */
  sorMeanDistances(xyz: Float32Array, k: number): Float32Array<ArrayBuffer> {
    if (!Number.isInteger(k) || k < 0 || k > 1024) throw new RangeError(`k must be an integer in [0, 1024], got ${k}`);
    if (xyz.length % 3 !== 0) throw new RangeError(`xyz length ${xyz.length} is not a multiple of 3`);
    const n = xyz.length / 3;
    return this.heap.scoped((s) => {
      const hxyz = s.allocFrom(xyz);
      const out = s.alloc(Float32Array, n);
      if (this.raw.sor_mean_distances(hxyz.ptr, n, k, out.ptr) !== 0) throw new RangeError('sor_mean_distances failed');
      return out.copyOut();
    });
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
export async function loadKernel<N extends KernelName>(name: N, opts: LoadKernelOptions = {}): Promise<KernelMap[N]> {
  const module = await compileKernel(name, opts);
  if (name === 'lod') {
    const { exports, heap } = await instantiateKernel<LodExports>(module, opts);
    for (const f of ['morton_codes', 'sort_by_key_u64', 'grid_subsample'] as const)
      if (typeof exports[f] !== 'function') throw new Error(`lod.wasm does not export ${f}() - rebuild with npm run build:wasm`);
    return new LodKernel(exports, heap) as KernelMap[N];
  }
  if (name === 'knn') {
    const { exports, heap } = await instantiateKernel<KnnExports>(module, opts);
    if (typeof exports.sor_mean_distances !== 'function') throw new Error('knn.wasm does not export sor_mean_distances() - rebuild with npm run build:wasm');
    return new KnnKernel(exports, heap) as KernelMap[N];
  }
  throw new Error(`unknown wasm kernel '${String(name)}' (expected 'lod' or 'knn')`);
}
