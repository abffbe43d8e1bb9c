/**
 * GLB generation in worker threads for Tiles3dExport.writeDir: each worker opens the dataset's files itself
 * (DatasetSource.openFiles: no store database in the thread) and makes the GLBs of the batch of node keys it
 * is given (read, brotli-decode, project to the frame, quantize, meshopt-encode); the calling thread writes
 * the files as batches come back. A tile's bytes do not depend on the thread that made it (the test compares
 * them). Measured on this 2-core machine under other sessions' load (load average about 3), the 6.28 M-point
 * bench file, `vantage export --format 3dtiles` (export seconds, CPU): --workers 1 11.5-12.1 s (12.3-12.5 s
 * CPU), 2 workers 6.9-8.4 s (11.4-11.6 s): the main thread only writes files.
 */
import { WorkerPool } from '@vantage/workers';
import type { DatasetFiles } from '../source.ts';

export interface GlbTask { files: DatasetFiles; keys: string[] }
export interface GlbResult { glbs: Uint8Array[]; ms: number[] }

/** Points per batch at most: a batch's GLBs (about 6-9 B/pt) are held until the batch is written. */
const MAX_BATCH_POINTS = 1_000_000;
/** Batches per worker at least, so the ones still running at the end are small parts of the work. */
const BATCHES_PER_WORKER = 8;

/** The tiles ([key, points]) in order, cut into batches of about equal point counts for `workers` threads. */
export function tileBatches(tiles: [string, number][], workers: number): string[][] {
  const total = tiles.reduce((s, [, n]) => s + n, 0);
  const target = Math.max(1, Math.min(MAX_BATCH_POINTS, Math.ceil(total / (Math.max(1, workers) * BATCHES_PER_WORKER))));
  const out: string[][] = [];
  let cur: string[] = [], points = 0;
  for (const [k, n] of tiles) {
    cur.push(k);
    points += n;
    if (points >= target) { out.push(cur); cur = []; points = 0; }
  }
  if (cur.length) out.push(cur);
  return out;
}

/** Makes every batch's GLBs on `workers` threads, calling `write` for each tile (the first failure ends it). */
export async function glbsInWorkers(files: DatasetFiles, batches: string[][], workers: number, write: (key: string, glb: Uint8Array, ms: number) => Promise<void>): Promise<void> {
  const pool = new WorkerPool<GlbTask, GlbResult>({ source: new URL('../tiles3d-worker.ts', import.meta.url), size: workers, name: '3dtiles' });
  let failed = false;
  try {
    // Every batch queued at once: the pool runs one per thread and hands out the next as one ends.
    await Promise.all(batches.map(async (keys) => {
      const r = await pool.run({ files, keys });
      for (let i = 0; i < keys.length && !failed; i++) await write(keys[i]!, r.glbs[i]!, r.ms[i]!);
    }));
  } catch (e) {
    failed = true;
    throw e;
  } finally {
    await pool.close();
  }
}
