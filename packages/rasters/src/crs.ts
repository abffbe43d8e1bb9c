/**
 * A raster's place on the globe: its CRS to and from WGS84 (proj4, the definition @vantage/store derives
 * from the dataset's CRS) and its heights in metres (the same rule as the 3D Tiles frame: tileFrame).
 */
import proj4 from 'proj4';
import { projDefinition, type DatasetMeta } from '@vantage/store';
import { tileFrame } from '@vantage/export';

export interface RasterCrs {
  /** proj4 definition, or null when the dataset has no usable CRS. */
  def: string | null;
  epsg?: number;
  wkt?: string;
  geographic: boolean;
  /** Metres per unit of z. */
  heightUnit: number;
  /** Dataset x/y → lon/lat degrees (null without a CRS). */
  toWgs84: ((x: number, y: number) => [number, number]) | null;
  /** lon/lat degrees → dataset x/y (null without a CRS). */
  fromWgs84: ((lon: number, lat: number) => [number, number]) | null;
}

export function rasterCrs(meta: Pick<DatasetMeta, 'crs'> & Partial<DatasetMeta>): RasterCrs {
  const def = projDefinition(meta.crs) ?? null;
  const epsg = meta.crs.epsg, wkt = meta.crs.wkt;
  if (!def) return { def: null, epsg, wkt, geographic: false, heightUnit: 1, toWgs84: null, fromWgs84: null };
  let conv: proj4.Converter;
  try { conv = proj4(def, 'EPSG:4326'); } catch { return { def: null, epsg, wkt, geographic: false, heightUnit: 1, toWgs84: null, fromWgs84: null }; }
  const p = proj4.Proj(def) as unknown as { projName?: string };
  const heightUnit = meta.min && meta.max && meta.id ? (tileFrame(meta as DatasetMeta).heightUnit ?? 1) : 1;
  return {
    def, epsg, wkt, geographic: p.projName === 'longlat', heightUnit,
    toWgs84: (x, y) => conv.forward([x, y]) as [number, number],
    fromWgs84: (lon, lat) => conv.inverse([lon, lat]) as [number, number],
  };
}

/**
 * The lon/lat box of a rectangle of the dataset's CRS: its edges sampled (16 points each, so that the
 * curved image of a projected edge is bounded), null without a CRS or where proj4 gives no finite answer.
 */
export function wgs84Bounds(crs: RasterCrs, b: [number, number, number, number]): [number, number, number, number] | null {
  if (!crs.toWgs84) return null;
  let w = Infinity, s = Infinity, e = -Infinity, n = -Infinity;
  const N = 16;
  for (let k = 0; k <= N; k++) {
    const t = k / N;
    for (const [x, y] of [[b[0] + t * (b[2] - b[0]), b[1]], [b[0] + t * (b[2] - b[0]), b[3]], [b[0], b[1] + t * (b[3] - b[1])], [b[2], b[1] + t * (b[3] - b[1])]]) {
      const [lon, lat] = crs.toWgs84(x, y);
      if (!Number.isFinite(lon) || !Number.isFinite(lat)) return null;
      w = Math.min(w, lon); e = Math.max(e, lon); s = Math.min(s, lat); n = Math.max(n, lat);
    }
  }
  return [w, s, e, n];
}
