/**
 * change.wasm (wasm/src/change.cpp): the tile loop of M3C2 compiled from a line-by-line port of the
 * TypeScript here (grid.ts, normals.ts, m3c2.ts), bit-identical to it and 2-3× faster. The TypeScript stays
 * the reference (validated against CloudCompare and PDAL); the pipeline node runs this one on its kernel
 * workers. The wrapper lives beside the code it ports, not in @vantage/wasm-kernels, so that one change of
 * the method touches one package.
 */
import { compileKernel, instantiateKernel, type BaseExports, type LoadKernelOptions, type WasmHeap } from '@vantage/wasm-kernels';
import type { TileResult, TileTask } from './tile.ts';

interface ChangeExports extends BaseExports {
  /** Returns 0, 1 (bad arguments), 2 (out of memory), 3 (a non-finite coordinate). */
  m3c2_tile(e1: number, n1: number, e2: number, n2: number, cores: number, nCore: number, R: number, H: number, normalRadius: number,
    median: number, minStats: number, ox: number, oy: number, oz: number, distance: number, lod95: number, cnt1: number, cnt2: number): number;
}

export class ChangeKernel {
  constructor(private readonly raw: ChangeExports, private readonly heap: WasmHeap) {}

  /** `m3c2Tile` (tile.ts) of one tile: same arguments, same results, bit for bit. */
  m3c2Tile(t: TileTask): TileResult {
    const o = t.options;
    const n1 = t.epoch1.length / 3, n2 = t.epoch2.length / 3;
    if (!t.cores && t.nCore > n1) throw new RangeError(`m3c2Tile: ${t.nCore} cores but epoch 1 holds ${n1} points`);
    const nCore = t.cores ? t.cores.length / 3 : t.nCore;
    return this.heap.scoped((s) => {
      const e1 = s.allocFrom(t.epoch1), e2 = s.allocFrom(t.epoch2), cores = t.cores ? s.allocFrom(t.cores) : null;
      const dist = s.alloc(Float64Array, nCore), lod = s.alloc(Float64Array, nCore), c1 = s.alloc(Uint32Array, nCore), c2 = s.alloc(Uint32Array, nCore);
      const rc = this.raw.m3c2_tile(e1.ptr, n1, e2.ptr, n2, cores ? cores.ptr : 0, nCore, o.cylinderRadius, o.halfLength, o.normalRadius,
        o.statistic === 'median' ? 1 : 0, o.minPointsForStats, 0, 0, 1, dist.ptr, lod.ptr, c1.ptr, c2.ptr);
      if (rc === 2) throw new RangeError('m3c2Tile: out of wasm memory');
      if (rc === 3) throw new RangeError('m3c2Tile: a point has a non-finite coordinate');
      if (rc !== 0) throw new RangeError(`m3c2Tile: invalid arguments (R ${o.cylinderRadius}, H ${o.halfLength}, normal radius ${o.normalRadius})`);
      return { distance: dist.copyOut(), lod95: lod.copyOut(), n1: c1.copyOut(), n2: c2.copyOut() };
    });
  }
}

/** A fresh instance of change.wasm (own memory; the compiled module is cached). */
export async function loadChangeKernel(opts: LoadKernelOptions = {}): Promise<ChangeKernel> {
  const { exports, heap } = await instantiateKernel<ChangeExports>(await compileKernel('change', opts), opts);
  if (typeof exports.m3c2_tile !== 'function') throw new Error('change.wasm does not export m3c2_tile() - rebuild with npm run build:wasm');
  return new ChangeKernel(exports, heap);
}
