/**
 * change.wasm (wasm/src/change.cpp): the tile loop of M3C2 compiled from a line-by-line port of the
 * TypeScript here (grid.ts, normals.ts, m3c2.ts), bit-identical to it and 2-3× faster. The TypeScript stays
 * the reference (validated against CloudCompare and PDAL); the pipeline node runs this one on its kernel
 * workers. The wrapper lives beside the code it ports, not in @vantage/wasm-kernels, so that one change of
 * the method touches one package.
 */
import { compileKernel, instantiateKernel, type BaseExports, type HeapArray, type HeapScope, type LoadKernelOptions, type WasmHeap } from '@vantage/wasm-kernels';
import { TiledCloud, type SharedTileTask, type TileOptions, type TileResult, type TileTask } from './tile.ts';

interface ChangeExports extends BaseExports {
  /** Returns 0, 1 (bad arguments), 2 (out of memory), 3 (a non-finite coordinate). */
  m3c2_tile(e1: number, n1: number, e2: number, n2: number, cores: number, nCore: number, R: number, H: number, normalRadius: number,
    median: number, minStats: number, ox: number, oy: number, oz: number, distance: number, lod95: number, cnt1: number, cnt2: number): number;
}

export class ChangeKernel {
  constructor(private readonly raw: ChangeExports, private readonly heap: WasmHeap) {}

  /** `m3c2Tile` (tile.ts) of one tile: same arguments, same results, bit for bit. */
  m3c2Tile(t: TileTask): TileResult {
    const n1 = t.epoch1.length / 3;
    if (!t.cores && t.nCore > n1) throw new RangeError(`m3c2Tile: ${t.nCore} cores but epoch 1 holds ${n1} points`);
    return this.heap.scoped((s) => this.run(s, s.allocFrom(t.epoch1), n1, s.allocFrom(t.epoch2), t.epoch2.length / 3, t.cores ? s.allocFrom(t.cores) : null, t.cores ? t.cores.length / 3 : t.nCore, t.options));
  }

  /**
   * `m3c2Tile` of tile `t.tile` of two shared clouds, gathered here straight into the kernel's memory (the
   * same points in the same order as `TiledCloud.gather`, so the same results): the posting thread only
   * names the tile.
   */
  m3c2Tiles(t: SharedTileTask): TileResult {
    const c1 = TiledCloud.fromShared(t.epoch1), c2 = TiledCloud.fromShared(t.epoch2);
    return this.heap.scoped((s) => {
      // One allocation filled before the next: an allocation may grow the memory (and detach earlier views).
      const g1 = s.alloc(Float64Array, 3 * c1.haloCapacity(t.tile, t.halo));
      const n1 = c1.gatherInto(t.tile, t.halo, g1.array);
      const g2 = s.alloc(Float64Array, 3 * c2.haloCapacity(t.tile, t.halo));
      const n2 = c2.gatherInto(t.tile, t.halo, g2.array);
      const cores = t.cores ? s.allocFrom(t.cores) : null;
      return this.run(s, g1, n1, g2, n2, cores, cores ? cores.length / 3 : c1.own(t.tile).length, t.options);
    });
  }

  private run(s: HeapScope, e1: HeapArray<Float64Array>, n1: number, e2: HeapArray<Float64Array>, n2: number, cores: HeapArray<Float64Array> | null, nCore: number, o: TileOptions): TileResult {
    const dist = s.alloc(Float64Array, nCore), lod = s.alloc(Float64Array, nCore), c1 = s.alloc(Uint32Array, nCore), c2 = s.alloc(Uint32Array, nCore);
    const rc = this.raw.m3c2_tile(e1.ptr, n1, e2.ptr, n2, cores ? cores.ptr : 0, nCore, o.cylinderRadius, o.halfLength, o.normalRadius,
      o.statistic === 'median' ? 1 : 0, o.minPointsForStats, 0, 0, 1, dist.ptr, lod.ptr, c1.ptr, c2.ptr);
    if (rc === 2) throw new RangeError('m3c2Tile: out of wasm memory');
    if (rc === 3) throw new RangeError('m3c2Tile: a point has a non-finite coordinate');
    if (rc !== 0) throw new RangeError(`m3c2Tile: invalid arguments (R ${o.cylinderRadius}, H ${o.halfLength}, normal radius ${o.normalRadius})`);
    return { distance: dist.copyOut(), lod95: lod.copyOut(), n1: c1.copyOut(), n2: c2.copyOut() };
  }
}

/** A fresh instance of change.wasm (own memory; the compiled module is cached). */
export async function loadChangeKernel(opts: LoadKernelOptions = {}): Promise<ChangeKernel> {
  const { exports, heap } = await instantiateKernel<ChangeExports>(await compileKernel('change', opts), opts);
  if (typeof exports.m3c2_tile !== 'function') throw new Error('change.wasm does not export m3c2_tile() - rebuild with npm run build:wasm');
  return new ChangeKernel(exports, heap);
}
