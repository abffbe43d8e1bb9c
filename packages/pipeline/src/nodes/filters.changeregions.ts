/**
 * filters.changeregions: connected areas of significant change (from filters.m3c2's change_distance and
 * change_significant) as GeoJSON polygons, the stream's side product "regions" (see products.ts), and a
 * per-point change_region id.
 */
import { z } from 'zod';
import { POINTS_PER_CYLINDER, changeRegions, pointSpacing, type ChangeRegion } from '@vantage/change';
import type { CrsInfo } from '@vantage/las';
import { crsUnits, type CrsUnits } from '@vantage/store';
import { deferredProduct } from '../products.ts';
import { defineNode } from '../registry.ts';
import { PackageSpool } from '../spool.ts';
import { defaultOrigin } from '../spatial.ts';
import type { NodeIO, StreamInfo, Vec3 } from '../types.ts';

export const REGIONS_MEDIA_TYPE = 'application/geo+json';

export const changeRegionsFilter = defineNode({
  type: 'filters.changeregions',
  kind: 'filter',
  description:
    'Change regions: the points are binned into a raster; a cell takes the change of its highest point that has a distance ' +
    '(the surface seen from above); cells significant with one sign that share an edge form a region; regions under minCells ' +
    'cells are dropped. Each region: sign, area, volume gained and lost (Σ distance × cell area), mean distance, outline ' +
    '(GeoJSON polygon in the data\'s CRS coordinates). The regions travel as the stream\'s side product "regions" ' +
    '(writers.las writes <file>.geojson beside its file, writers.attributes regions.geojson with the layer); points in a ' +
    'region, significant with its sign, get change_region = its id (0: none).',
  options: z.object({
    cell: z.union([z.literal('auto'), z.number().positive()]).default('auto')
      .describe('raster cell (coordinate units); "auto" (default): d·√(30/π) for the point spacing d, the M3C2 cylinder radius'),
    minCells: z.number().int().min(1).default(9).describe('fewest cells of a region (default 9, 3×3 cells: the voxel of one lone M3C2 core, 2×2 cells at the automatic scales, is speckle)'),
  }).strict(),
  inputs: { in: 'points' },
  outputs: { out: 'points' },
  requires: ['change_distance', 'change_significant'],
  produces: ['change_region'],
  create(o) {
    let info: StreamInfo;
    let regions: ReturnType<typeof deferredProduct>;
    return {
      open(inputs) {
        info = inputs.in;
        regions = deferredProduct('regions', '.geojson', REGIONS_MEDIA_TYPE);
        const have = new Set(info.dimensions.map((d) => d.name));
        const dims = have.has('change_region') ? info.dimensions : [...info.dimensions, { name: 'change_region', type: 'u32' as const, description: 'change region id (0 none)' }];
        const products = [...(info.products ?? []).filter((p) => p.name !== 'regions'), regions.product];
        return { out: { ...info, dimensions: dims, products } };
      },
      async run(io) {
        try {
          await regionsRun(io);
        } catch (e) {
          // A writer awaiting the regions learns why there are none.
          regions.reject(e as Error);
          throw e;
        }
      },
    };
    async function regionsRun(io: NodeIO): Promise<void> {
      const origin: Vec3 = defaultOrigin(info);
      const spool = new PackageSpool(io.tmpDir, Math.floor(io.memoryBudget * 0.5));
      try {
        io.report('collecting');
        const n = info.pointCount;
        const xyz = new Float64Array(3 * n), dist = new Float32Array(n), sig = new Uint8Array(n);
        const [sx, sy, sz] = info.scale, [ox, oy, oz] = info.offset;
        let m = 0;
        for await (const pkg of io.input()) {
          if (pkg.start !== m || m + pkg.count > n) throw new Error(`packages out of order or more points than the ${n} announced (a package starts at ${pkg.start})`);
          const d = pkg.attributes.change_distance, s = pkg.attributes.change_significant;
          if (!d || !s) throw new Error('a package lacks change_distance or change_significant, which the input announced');
          for (let i = 0; i < pkg.count; i++, m++) {
            xyz[3 * m] = pkg.X[i] * sx + ox - origin[0]; xyz[3 * m + 1] = pkg.Y[i] * sy + oy - origin[1]; xyz[3 * m + 2] = pkg.Z[i] * sz + oz - origin[2];
            dist[m] = d[i] as number; sig[m] = s[i] as number;
          }
          spool.put(pkg);
        }
        if (m !== n) throw new Error(`the input announced ${n} points but carried ${m}`);
        io.report('regions');
        const cell = o.cell === 'auto' ? pointSpacing(xyz) * Math.sqrt(POINTS_PER_CYLINDER / Math.PI) : o.cell;
        const r = changeRegions(xyz, dist, sig, { cell: cell > 0 ? cell : 1, minCells: o.minCells, origin });
        const units = crsUnits(info.crs);
        regions.resolve(JSON.stringify(regionsGeoJson(r.regions, info.crs, units, r.raster.cell)));
        io.report('emitting');
        for (const pkg of spool.replay()) {
          await io.checkpoint();
          pkg.attributes.change_region = Uint32Array.from(r.regionOf.subarray(pkg.start, pkg.start + pkg.count));
          await io.emit(pkg);
        }
        const area = (s: 1 | -1) => r.regions.filter((g) => g.sign === s).reduce((a, g) => a + g.area, 0);
        io.result({ regions: r.regions.length, cell: r.raster.cell, rose: r.regions.filter((g) => g.sign > 0).length, fell: r.regions.filter((g) => g.sign < 0).length, areaRose: area(1), areaFell: area(-1) });
      } finally {
        spool.close();
      }
    }
  },
});

/**
 * The regions as a GeoJSON FeatureCollection in the data's CRS (named in the 2008 "crs" member, since
 * RFC 7946 assumes WGS 84): per feature the region's id, sign, area, volumes and distances in the data's
 * units, and area and volumes in m² / m³ from the CRS units.
 */
export function regionsGeoJson(regions: ChangeRegion[], crs: CrsInfo, units: CrsUnits, cell: number): Record<string, unknown> {
  const h = units.horizontal.metres, v = units.vertical.metres;
  return {
    type: 'FeatureCollection',
    ...(crs.epsg ? { crs: { type: 'name', properties: { name: `urn:ogc:def:crs:EPSG::${crs.epsg}` } } } : {}),
    properties: { cell, units: { horizontal: units.horizontal.name, vertical: units.vertical.name, known: units.horizontal.known } },
    features: regions.map((g) => ({
      type: 'Feature',
      id: g.id,
      bbox: g.bbox,
      geometry: g.polygons.length === 1 ? { type: 'Polygon', coordinates: g.polygons[0] } : { type: 'MultiPolygon', coordinates: g.polygons },
      properties: {
        id: g.id, change: g.sign > 0 ? 'rose' : 'fell', sign: g.sign, cells: g.cells, points: g.points,
        area: g.area, volumeGained: g.volumeGained, volumeLost: g.volumeLost, meanDistance: g.meanDistance, maxAbsDistance: g.maxAbsDistance,
        area_m2: g.area * h * h, volumeGained_m3: g.volumeGained * h * h * v, volumeLost_m3: g.volumeLost * h * h * v,
      },
    })),
  };
}
