/**
 * A raster worker thread: one PointRasterizer (its own WASM instance), made when the thread starts (compiling
 * raster.wasm with the optimising compiler takes 13 ms: not on the first render's path) and kept.
 * A task is one region of rows of a frame and every batch drawn; positions and colours are views of
 * SharedArrayBuffers (the renderer's node cache), read in place.
 */
import { serveTasks } from '@vantage/workers';
import { PointRasterizer } from '@vantage/wasm-kernels';
import { loadLayer, loadNode } from './decode.ts';
import type { RasterResult, RasterTask, Task, TaskResult } from './workers.ts';

/** A failed creation is retried by the next raster task, which reports the error. */
function make(): Promise<PointRasterizer> {
  const p = PointRasterizer.create();
  p.catch(() => { if (rasterizer === p) rasterizer = undefined; });
  return p;
}
let rasterizer: Promise<PointRasterizer> | undefined = make();

async function raster(t: RasterTask): Promise<RasterResult> {
  const r = await (rasterizer ??= make());
  const t0 = performance.now();
  r.begin(t.frame);
  const n = t.positions.length;
  for (let i = 0; i < n; i++) {
    r.draw({ positions: t.positions[i], colors: t.colors[i], origin: [t.origins[i * 3], t.origins[i * 3 + 1], t.origins[i * 3 + 2]], spacing: t.spacings[i], idBase: t.idBases[i], sizes: t.sizes[i] ?? undefined });
  }
  const t1 = performance.now();
  const band = r.finish(t.out);
  const t2 = performance.now();
  return { y0: band.y0, y1: band.y1, seconds: { raster: (t1 - t0) / 1000, edl: (t2 - t1) / 1000 } };
}

// Every result is small or in SharedArrayBuffers (shared, not copied): nothing to transfer.
serveTasks<Task, TaskResult>((t) => (t.kind === 'raster' ? raster(t) : t.kind === 'node' ? loadNode(t) : loadLayer(t)));
