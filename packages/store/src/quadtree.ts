import fs from 'node:fs';
import { createRequire } from 'node:module';
import proj4 from 'proj4';

const require = createRequire(import.meta.url);

/** proj4 string of an EPSG code from epsg-index's per-code files (loaded on demand, not the 8 MB index). */
export function epsgProj4(code: number): string | undefined {
  if (!Number.isInteger(code) || code <= 0) return undefined;
  try {
    const file = require.resolve(`epsg-index/s/${code}.json`);
    const rec = JSON.parse(fs.readFileSync(file, 'utf8')) as { proj4?: string };
    return rec.proj4 || undefined;
  } catch {
    return undefined;
  }
}

/**
 * The overarching quadtree that joins every dataset of a store.
 * Datasets with a usable CRS live in the 'wgs84' frame (longitude/latitude), the others in a
 * 'local' frame of their own coordinates. A dataset sits in the deepest cell that holds its whole
 * footprint, so adding one never moves the others.
 */
export type Frame = 'wgs84' | 'local';
export type Rect = [number, number, number, number]; // minx, miny, maxx, maxy

export const MAX_QUAD_DEPTH = 24;
const ROOTS: Record<Frame, Rect> = {
  wgs84: [-180, -90, 180, 90],
  local: [-(2 ** 31), -(2 ** 31), 2 ** 31, 2 ** 31],
};

export function rootRect(frame: Frame): Rect {
  return [...ROOTS[frame]] as Rect;
}

/** Bounds of a cell; key digits: 0 = SW, 1 = SE, 2 = NW, 3 = NE. */
export function cellRect(frame: Frame, key: string): Rect {
  let [x0, y0, x1, y1] = ROOTS[frame];
  for (const ch of key) {
    const q = ch.charCodeAt(0) - 48;
    const mx = (x0 + x1) / 2;
    const my = (y0 + y1) / 2;
    if (q & 1) x0 = mx; else x1 = mx;
    if (q & 2) y0 = my; else y1 = my;
  }
  return [x0, y0, x1, y1];
}

/** Deepest cell that contains the whole rectangle. */
export function quadKeyFor(frame: Frame, r: Rect, maxDepth = MAX_QUAD_DEPTH): string {
  let key = '';
  let [x0, y0, x1, y1] = ROOTS[frame];
  for (let d = 0; d < maxDepth; d++) {
    const mx = (x0 + x1) / 2;
    const my = (y0 + y1) / 2;
    let q = 0;
    if (r[0] >= mx) q |= 1; else if (r[2] > mx) break;
    if (r[1] >= my) q |= 2; else if (r[3] > my) break;
    key += String(q);
    if (q & 1) x0 = mx; else x1 = mx;
    if (q & 2) y0 = my; else y1 = my;
  }
  return key;
}

export function intersects(a: Rect, b: Rect): boolean {
  return a[0] <= b[2] && b[0] <= a[2] && a[1] <= b[3] && b[1] <= a[3];
}

export interface CrsLike { wkt?: string; epsg?: number }

/** A proj4 definition for the CRS, or undefined when proj4 cannot use it. */
export function projDefinition(crs: CrsLike): string | undefined {
  if (crs.epsg) {
    const e = crs.epsg;
    if (e === 4326 || e === 4269 || e === 3857) return `EPSG:${e}`;
    const def = epsgProj4(e);
    if (def) return def;
  }
  if (crs.wkt && /^\s*(PROJCS|GEOGCS|PROJCRS|GEOGCRS)/i.test(crs.wkt)) {
    try {
      proj4(crs.wkt, 'EPSG:4326', [0, 0]);
      return crs.wkt;
    } catch {
      return undefined;
    }
  }
  return undefined;
}

/**
 * Footprint of a dataset in the quadtree: lon/lat when its CRS converts to plausible
 * longitudes and latitudes, else its own x/y in the local frame (with the reason).
 */
export function footprintOf(crs: CrsLike, min: number[], max: number[]): { frame: Frame; footprint: Rect; note?: string } {
  const local = { frame: 'local' as const, footprint: [min[0], min[1], max[0], max[1]] as Rect };
  const def = projDefinition(crs);
  if (!def) return { ...local, note: crs.wkt || crs.epsg ? 'CRS not usable by proj4' : 'no CRS' };
  try {
    const conv = proj4(def, 'EPSG:4326');
    let x0 = Infinity, y0 = Infinity, x1 = -Infinity, y1 = -Infinity;
    // Sample the edges: projected boxes are curved in lon/lat.
    for (let i = 0; i <= 8; i++) {
      for (let j = 0; j <= 8; j++) {
        if (i !== 0 && i !== 8 && j !== 0 && j !== 8) continue;
        const x = min[0] + ((max[0] - min[0]) * i) / 8;
        const y = min[1] + ((max[1] - min[1]) * j) / 8;
        const [lon, lat] = conv.forward([x, y]);
        if (!Number.isFinite(lon) || !Number.isFinite(lat)) return { ...local, note: 'CRS gives no finite lon/lat' };
        x0 = Math.min(x0, lon); y0 = Math.min(y0, lat); x1 = Math.max(x1, lon); y1 = Math.max(y1, lat);
      }
    }
    if (x0 < -180 || x1 > 180 || y0 < -90 || y1 > 90) return { ...local, note: 'coordinates do not fit the CRS (lon/lat out of range)' };
    return { frame: 'wgs84', footprint: [x0, y0, x1, y1] };
  } catch (e) {
    return { ...local, note: `CRS conversion failed: ${(e as Error).message}` };
  }
}
