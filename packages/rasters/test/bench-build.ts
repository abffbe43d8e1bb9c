/**
 * Raster build time per km²: ingests each LAS/LAZ file into a temporary store (not timed), then times
 * buildRasters (DTM, DSM, ortho when the points have RGB) and prints, per product, its own time (gap filling
 * and GeoTIFF encoding) and the shared read (decoding the nodes and rasterising the points), per km² of the
 * raster grid.
 *
 *   npx tsx packages/rasters/test/bench-build.ts FILE… [--resolution R]
 */
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { ingest } from '@vantage/lod';
import { buildRasters } from '../src/index.ts';

const args = process.argv.slice(2);
const ri = args.indexOf('--resolution');
const resolution = ri >= 0 ? Number(args.splice(ri, 2)[1]) : undefined;
const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-raster-bench-'));
try {
  for (const [k, file] of args.entries()) {
    const store = path.join(tmp, 'store'), id = `f${k}`;
    await ingest(store, [file], { id, workers: 1 });
    const r = await buildRasters({ store, dataset: id, resolution });
    const km2 = r.areaKm2, s = (ms: number) => ms / 1000;
    const e0 = r.entries[0]!;
    console.log(`${path.basename(file)}: ${r.points.toLocaleString('en')} points, ${e0.width} × ${e0.height} cells of ${e0.resolution} units, ${km2.toFixed(3)} km²`);
    console.log(`  read + rasterise (shared): ${s(r.readMs).toFixed(2)} s = ${(s(r.readMs) / km2).toFixed(1)} s/km²`);
    for (const e of r.entries) {
      const total = s(r.readMs + e.buildMs);
      console.log(`  ${e.name}: ${s(e.buildMs).toFixed(2)} s own (${(s(e.buildMs) / km2).toFixed(1)} s/km²), alone with the read ${total.toFixed(2)} s = ${(total / km2).toFixed(1)} s/km², ${(e.bytes / 2 ** 20).toFixed(1)} MiB`);
    }
  }
} finally {
  fs.rmSync(tmp, { recursive: true, force: true });
}
