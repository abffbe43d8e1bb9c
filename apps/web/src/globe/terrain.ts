/**
 * Terrain and orthophoto derived from the clouds (GET /api/datasets/:id/rasters, packages/rasters): the DTM's
 * heightmap tiles as Cesium terrain, the orthophoto's XYZ tiles as an imagery layer. Tiles are fetched with
 * the page's credentials (the session cookie, a share link's header). Without a DTM the globe keeps the
 * ellipsoid.
 */
import {
  Rectangle, Math as CMath, GeographicTilingScheme, CustomHeightmapTerrainProvider, ImageryLayer, Resource, UrlTemplateImageryProvider, type TerrainProvider,
} from 'cesium';
import { authHeaders } from '../api.ts';

/** One raster of a dataset, as the rasters route lists it (the agreed interface of issue 15). */
export interface RasterInfo {
  name: 'dtm' | 'dsm' | 'ortho'; version: string; width: number; height: number; resolution: number; crs: string | null;
  bounds: [number, number, number, number]; wgs84: [number, number, number, number] | null; heightRange?: [number, number];
  geotiff: string; tiles: string; terrain?: string;
}

/** The server's heightmap tiles: 65 × 65 float32 heights, GeographicTilingScheme (2 × 1 tiles at level 0). */
const SIZE = 65;

export async function listRasters(dataset: string): Promise<RasterInfo[]> {
  const res = await fetch(`/api/datasets/${encodeURIComponent(dataset)}/rasters`, { headers: authHeaders() });
  // An older server (no rasters route) has none to offer: the globe keeps the ellipsoid.
  if (res.status === 404) return [];
  if (!res.ok) throw new Error(`GET /api/datasets/${dataset}/rasters: HTTP ${res.status}`);
  const body = (await res.json()) as { rasters?: RasterInfo[] };
  return Array.isArray(body.rasters) ? body.rasters : [];
}

const fill = (t: string, z: number, x: number, y: number) =>
  new URL(t.replace('{z}', String(z)).replace('{x}', String(x)).replace('{y}', String(y)), location.href).href;

/**
 * Terrain from the DTMs of the datasets (the first whose extent a tile touches gives its heights). A tile
 * that touches no DTM is flat (height 0) without a request; one the server answers 404 `no_data` too. Other
 * failures are reported once and the tile is flat, so the globe stays usable.
 */
export function dtmTerrain(dtms: RasterInfo[], report: (message: string) => void): TerrainProvider {
  const tiling = new GeographicTilingScheme();
  const flat = () => new Float32Array(SIZE * SIZE);
  let reported = false;
  const boxes = dtms.map((r) => ({ r, rect: Rectangle.fromDegrees(...r.wgs84!) }));
  return new CustomHeightmapTerrainProvider({
    width: SIZE, height: SIZE, tilingScheme: tiling,
    callback: async (x, y, level) => {
      const rect = tiling.tileXYToRectangle(x, y, level);
      const hit = boxes.find((b) => Rectangle.intersection(rect, b.rect));
      if (!hit) return flat();
      try {
        const res = await fetch(fill(hit.r.terrain!, level, x, y), { headers: authHeaders() });
        if (res.status === 404) return flat();
        if (!res.ok) throw new Error(`HTTP ${res.status}`);
        const buf = await res.arrayBuffer();
        if (buf.byteLength !== SIZE * SIZE * 4) throw new Error(`a terrain tile of ${buf.byteLength} bytes, not ${SIZE * SIZE * 4}`);
        return new Float32Array(buf);
      } catch (e) {
        if (!reported) { reported = true; report(`Terrain tiles could not be loaded (${(e as Error).message}): parts of the ground are flat`); }
        return flat();
      }
    },
  });
}

/**
 * The deepest web-mercator zoom worth asking for: where a tile pixel is about one raster cell (Cesium draws
 * deeper levels from it). 156543 m is a zoom-0 pixel at the equator; `resolution` is in the dataset's
 * units, taken as metres (feet CRSs get one level more than needed, which is harmless).
 */
export function orthoMaxZoom(r: RasterInfo): number {
  const lat = r.wgs84 ? (r.wgs84[1] + r.wgs84[3]) / 2 : 0;
  const z = Math.log2((156543.03 * Math.cos(CMath.toRadians(lat))) / Math.max(r.resolution, 0.01));
  return Math.max(0, Math.min(22, Math.ceil(z)));
}

/** The orthophoto as an imagery layer over its extent only (no request elsewhere). */
export function orthoLayer(r: RasterInfo): ImageryLayer {
  const provider = new UrlTemplateImageryProvider({
    url: new Resource({ url: new URL(r.tiles, location.href).href.replace(/%7B/g, '{').replace(/%7D/g, '}'), headers: authHeaders() }),
    rectangle: r.wgs84 ? Rectangle.fromDegrees(...r.wgs84) : undefined,
    maximumLevel: orthoMaxZoom(r), tileWidth: 256, tileHeight: 256,
  });
  return new ImageryLayer(provider, {});
}
