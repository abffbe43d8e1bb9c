/**
 * DTM / DSM / orthophoto build time per km² for `npm run bench:export`: @vantage/rasters' buildRasters on a
 * bench input's store (every node read, rasterised once, each product encoded as GeoTIFF and published),
 * in this process, with the grid's area (km²) at the default resolution (from the point density) and ground
 * ('auto': class 2 here).
 */
import { buildRasters } from '@vantage/rasters';

export interface RasterRow { input: string; points: number; areaKm2: number; cell: number; width: number; height: number; readS: number; wallS: number; products: { name: string; buildS: number; mb: number }[] }

export async function rasterRow(input: string, store: string, dataset: string): Promise<RasterRow> {
  const t0 = performance.now();
  const r = await buildRasters({ store, dataset });
  const wallS = (performance.now() - t0) / 1000;
  const e0 = r.entries[0]!;
  return {
    input, points: r.points, areaKm2: r.areaKm2, cell: e0.resolution, width: e0.width, height: e0.height, readS: r.readMs / 1000, wallS,
    products: r.entries.map((e) => ({ name: e.name, buildS: e.buildMs / 1000, mb: e.bytes / 1e6 })),
  };
}

export function rasterTable(rows: RasterRow[]): string {
  const out = [
    '| input | points rasterised | grid (cells of m) | area km² | read + rasterise s | per product: encode + write s, MB | total s | s per km² |',
    '|---|---:|---|---:|---:|---|---:|---:|',
  ];
  for (const r of rows) {
    const prods = r.products.map((p) => `${p.name} ${p.buildS.toFixed(2)} s, ${p.mb.toFixed(1)} MB`).join('; ');
    out.push(`| ${r.input} | ${r.points.toLocaleString('en')} | ${r.width} × ${r.height} of ${r.cell} | ${r.areaKm2.toFixed(3)} | ${r.readS.toFixed(2)} | ${prods} | ${r.wallS.toFixed(2)} | ${(r.wallS / r.areaKm2).toFixed(1)} |`);
  }
  return out.join('\n');
}
