/**
 * Worker thread of Tiles3dExport.writeDir (tiles3d/parallel.ts): opens the dataset's files itself and makes
 * the GLBs of the keys it is given, one batch at a time; the files are closed after each batch.
 */
import { serveTasks } from '@vantage/workers';
import { Tiles3dExport } from './tiles3d/tileset.ts';
import type { GlbResult, GlbTask } from './tiles3d/parallel.ts';

serveTasks<GlbTask, GlbResult>(async ({ files, keys }) => {
  const ex = await Tiles3dExport.openFiles(files);
  try {
    const glbs: Uint8Array[] = [], ms: number[] = [];
    for (const k of keys) {
      const t0 = performance.now();
      const g = await ex.glb(k);
      ms.push(performance.now() - t0);
      // An ArrayBuffer of its own, to move: a small Buffer can be a slice of Node's shared pool.
      glbs.push(g.byteOffset === 0 && g.byteLength === g.buffer.byteLength ? g : new Uint8Array(g));
    }
    return { glbs, ms };
  } finally {
    await ex.close();
  }
}, { transfer: (r) => r.glbs.map((g) => g.buffer as ArrayBuffer) });
