/**
 * Tiles drawn from a stored raster:
 *
 *  - XYZ image tiles (web mercator, 256 × 256 RGBA, PNG through sharp): for each output pixel, web mercator
 *    → WGS84 → the dataset's CRS (proj4) → raster cell. From zoom 12 on (tiles under ~10 km) proj4 runs on a
 *    17 × 17 lattice over the tile and the pixels interpolate it bilinearly: there the map from mercator to a
 *    projected CRS is smooth to far below a pixel (UTM's scale varies by 1e-4 over a 10 km tile), and it is
 *    250 × fewer proj4 calls; coarser tiles project their pixels inside the raster's box one by one. DTM / DSM: bilinear heights in a hypsometric tint, times a hillshade (sun from the north-west,
 *    45° up); ortho: the nearest cell's colour. Outside the data: transparent.
 *  - Terrain heightmaps (Cesium's GeographicTilingScheme: 2 × 1 tiles at level 0, y from the north):
 *    65 × 65 little-endian float32 heights from the north-west corner, in metres (the dataset's z as the
 *    ellipsoidal height, as in the 3D Tiles), bilinear on the DTM; samples outside the DTM take the nearest
 *    DTM value.
 */
import sharp from 'sharp';
import type { RasterCrs } from './crs.ts';
import type { RasterGrid } from './grid.ts';

export const TILE_SIZE = 256;
export const TERRAIN_SIZE = 65;
const LATTICE = 16;

export interface LoadedRaster {
  name: 'dtm' | 'dsm' | 'ortho';
  grid: RasterGrid;
  crs: RasterCrs;
  wgs84: [number, number, number, number] | null;
  /** Heights (NaN: none) or RGBA. */
  data: Float32Array | Uint8Array;
  heightRange?: [number, number];
  /** Hillshade per cell (heights only), 0–255. */
  shade?: Uint8Array;
  /** Heights with every no-data cell given its nearest value (the DTM, for terrain tiles). */
  filled?: Float32Array;
}

/** Bytes a loaded raster holds. */
export const loadedBytes = (r: LoadedRaster): number => r.data.byteLength + (r.shade?.byteLength ?? 0) + (r.filled?.byteLength ?? 0);

/** Lon/lat box of XYZ tile (z, x, y): [west, south, east, north]. */
export function mercatorTileBounds(z: number, x: number, y: number): [number, number, number, number] {
  const n = 2 ** z;
  const lat = (t: number): number => (Math.atan(Math.sinh(Math.PI * (1 - 2 * t))) * 180) / Math.PI;
  return [(x / n) * 360 - 180, lat((y + 1) / n), ((x + 1) / n) * 360 - 180, lat(y / n)];
}

/** Lon/lat box of Cesium geographic tile (z, x, y). */
export function geographicTileBounds(z: number, x: number, y: number): [number, number, number, number] {
  const w = 180 / 2 ** z;
  return [-180 + x * w, 90 - (y + 1) * w, -180 + (x + 1) * w, 90 - y * w];
}

const meets = (a: readonly number[], b: readonly number[]): boolean => a[0] <= b[2] && a[2] >= b[0] && a[1] <= b[3] && a[3] >= b[1];

/** Whether a tile's lon/lat box meets the raster's. */
export function tileMeetsRaster(r: LoadedRaster, box: readonly number[]): boolean {
  return !!r.wgs84 && meets(r.wgs84, box);
}

/**
 * Hillshade (Horn's gradient, sun azimuth 315°, altitude 45°), 0–255 per cell; no-data neighbours take the
 * centre's height. `xyPerZ`: horizontal units per unit of z (1 when both are metres or both feet; metres per
 * degree for a geographic CRS).
 */
export function hillshade(z: Float32Array, g: RasterGrid, xyPerZ = 1): Uint8Array {
  const { nx, ny } = g, cell = g.cell * xyPerZ;
  const out = new Uint8Array(nx * ny);
  const zen = Math.PI / 4, az = (315 * Math.PI) / 180;
  // Sun direction in x (east), y (north), up.
  const sx = Math.sin(zen) * Math.sin(az), sy = Math.sin(zen) * Math.cos(az), sz = Math.cos(zen);
  for (let j = 0; j < ny; j++) {
    for (let i = 0; i < nx; i++) {
      const c = z[j * nx + i];
      if (c !== c) continue;
      const at = (di: number, dj: number): number => {
        const ii = i + di, jj = j + dj;
        if (ii < 0 || ii >= nx || jj < 0 || jj >= ny) return c;
        const v = z[jj * nx + ii];
        return v === v ? v : c;
      };
      // Rows go south: dz/dy (north) is the negative of the row difference.
      const dzdx = ((at(1, -1) + 2 * at(1, 0) + at(1, 1)) - (at(-1, -1) + 2 * at(-1, 0) + at(-1, 1))) / (8 * cell);
      const dzdy = ((at(-1, -1) + 2 * at(0, -1) + at(1, -1)) - (at(-1, 1) + 2 * at(0, 1) + at(1, 1))) / (8 * cell);
      const len = Math.sqrt(dzdx * dzdx + dzdy * dzdy + 1);
      const v = (-dzdx * sx - dzdy * sy + sz) / len;
      out[j * nx + i] = Math.round(255 * Math.max(0, Math.min(1, v)));
    }
  }
  return out;
}

/** Every no-data cell given the value of a nearest data cell (breadth-first from the data, 4-neighbours). */
export function nearestFill(z: Float32Array, g: RasterGrid): Float32Array {
  const { nx, ny } = g, n = nx * ny;
  const out = Float32Array.from(z);
  const queue = new Int32Array(n);
  let head = 0, tail = 0;
  for (let k = 0; k < n; k++) if (out[k] === out[k]) queue[tail++] = k;
  if (tail === 0) return out.fill(0);
  while (head < tail) {
    const k = queue[head++], i = k % nx, v = out[k];
    const visit = (q: number): void => { if (out[q] !== out[q]) { out[q] = v; queue[tail++] = q; } };
    if (i > 0) visit(k - 1);
    if (i < nx - 1) visit(k + 1);
    if (k >= nx) visit(k - nx);
    if (k < n - nx) visit(k + nx);
  }
  return out;
}

/** Hypsometric tint: green lowlands, yellow, brown, to near white at the top of the range. */
const RAMP: [number, number, number, number][] = [[0, 64, 128, 72], [0.3, 150, 180, 90], [0.55, 220, 200, 120], [0.8, 160, 110, 70], [1, 245, 240, 235]];
function tint(t: number, out: number[]): void {
  t = t < 0 ? 0 : t > 1 ? 1 : t;
  let k = 1;
  while (k < RAMP.length - 1 && RAMP[k][0] < t) k++;
  const a = RAMP[k - 1], b = RAMP[k], u = (t - a[0]) / (b[0] - a[0] || 1);
  for (let c = 0; c < 3; c++) out[c] = a[c + 1] + (b[c + 1] - a[c + 1]) * u;
}

/** Below this zoom a tile spans more than ~10 km: its pixels are projected one by one (see pixelCells). */
const LATTICE_FROM_ZOOM = 12;

/**
 * Fractional cell coordinates (column, row, from cell centres) of each pixel centre of XYZ tile (z, x, y);
 * NaN for pixels outside the raster's lon/lat box. From LATTICE_FROM_ZOOM on, proj4 runs on the lattice
 * only; on coarser tiles (hundreds of km, where a projection's inverse far from its area can be finite
 * nonsense) every pixel inside the raster's box is projected exactly, and the others are left out first.
 */
function pixelCells(r: LoadedRaster, z: number, x: number, y: number): { fx: Float64Array; fy: Float64Array } | null {
  const from = r.crs.fromWgs84;
  if (!from || !r.wgs84) return null;
  const n = 2 ** z, L = LATTICE, g = r.grid, S = TILE_SIZE;
  const fx = new Float64Array(S * S), fy = new Float64Array(S * S);
  const latOf = (ty: number): number => (Math.atan(Math.sinh(Math.PI * (1 - 2 * ty))) * 180) / Math.PI;
  if (z < LATTICE_FROM_ZOOM) {
    const [w, s, e, nn] = r.wgs84;
    for (let py = 0; py < S; py++) {
      const lat = latOf((y + (py + 0.5) / S) / n);
      for (let px = 0; px < S; px++) {
        const lon = ((x + (px + 0.5) / S) / n) * 360 - 180, k = py * S + px;
        if (lon < w || lon > e || lat < s || lat > nn) { fx[k] = NaN; fy[k] = NaN; continue; }
        const [qx, qy] = from(lon, lat);
        fx[k] = (qx - g.x0) / g.cell - 0.5;
        fy[k] = (g.y1 - qy) / g.cell - 0.5;
      }
    }
    return { fx, fy };
  }
  const lx = new Float64Array((L + 1) * (L + 1)), ly = new Float64Array((L + 1) * (L + 1));
  for (let b = 0; b <= L; b++) {
    const lat = latOf((y + b / L) / n);
    for (let a = 0; a <= L; a++) {
      const lon = ((x + a / L) / n) * 360 - 180;
      const [px, py] = from(lon, lat);
      lx[b * (L + 1) + a] = (px - g.x0) / g.cell - 0.5;
      ly[b * (L + 1) + a] = (g.y1 - py) / g.cell - 0.5;
    }
  }
  for (let py = 0; py < S; py++) {
    const v = ((py + 0.5) / S) * L, b = Math.min(L - 1, Math.floor(v)), tv = v - b;
    for (let px = 0; px < S; px++) {
      const u = ((px + 0.5) / S) * L, a = Math.min(L - 1, Math.floor(u)), tu = u - a;
      const k = b * (L + 1) + a;
      const lerp = (arr: Float64Array): number =>
        (arr[k] * (1 - tu) + arr[k + 1] * tu) * (1 - tv) + (arr[k + L + 1] * (1 - tu) + arr[k + L + 2] * tu) * tv;
      fx[py * S + px] = lerp(lx);
      fy[py * S + px] = lerp(ly);
    }
  }
  return { fx, fy };
}

/** RGBA pixels of XYZ tile (z, x, y) (all transparent where the raster has no data). */
export function renderTile(r: LoadedRaster, z: number, x: number, y: number): Uint8Array {
  const S = TILE_SIZE, out = new Uint8Array(S * S * 4);
  if (!tileMeetsRaster(r, mercatorTileBounds(z, x, y))) return out;
  const cells = pixelCells(r, z, x, y);
  if (!cells) return out;
  const { nx, ny } = r.grid, { fx, fy } = cells;
  const col = [0, 0, 0];
  const [lo, hi] = r.heightRange ?? [0, 1];
  for (let p = 0; p < S * S; p++) {
    const u = fx[p], v = fy[p];
    // Pixel centre outside the grid (half a cell beyond the outer centres is still inside the outer cells).
    if (!(u >= -0.5 && u < nx - 0.5 && v >= -0.5 && v < ny - 0.5)) continue;
    const ci = Math.min(nx - 1, Math.max(0, Math.round(u))), cj = Math.min(ny - 1, Math.max(0, Math.round(v)));
    if (r.name === 'ortho') {
      const d = r.data as Uint8Array, k = (cj * nx + ci) * 4;
      if (!d[k + 3]) continue;
      out.set(d.subarray(k, k + 4), p * 4);
      continue;
    }
    const h = bilinearHeight(r.data as Float32Array, nx, ny, u, v);
    if (h !== h) continue;
    const shade = bilinearShade(r.shade!, r.data as Float32Array, nx, ny, u, v) / 255;
    tint(hi > lo ? (h - lo) / (hi - lo) : 0.5, col);
    const f = 0.3 + 0.7 * shade;
    out[p * 4] = Math.round(col[0] * f); out[p * 4 + 1] = Math.round(col[1] * f); out[p * 4 + 2] = Math.round(col[2] * f); out[p * 4 + 3] = 255;
  }
  return out;
}

/** Bilinear height between cell centres; a missing corner gives the nearest cell's value (NaN when that has none). */
function bilinearHeight(z: Float32Array, nx: number, ny: number, u: number, v: number): number {
  const cu = u < 0 ? 0 : u > nx - 1 ? nx - 1 : u, cv = v < 0 ? 0 : v > ny - 1 ? ny - 1 : v;
  const i0 = Math.min(Math.floor(cu), Math.max(0, nx - 2)), j0 = Math.min(Math.floor(cv), Math.max(0, ny - 2));
  const i1 = Math.min(i0 + 1, nx - 1), j1 = Math.min(j0 + 1, ny - 1), tu = cu - i0, tv = cv - j0;
  const a = z[j0 * nx + i0], b = z[j0 * nx + i1], c = z[j1 * nx + i0], d = z[j1 * nx + i1];
  const h = (a * (1 - tu) + b * tu) * (1 - tv) + (c * (1 - tu) + d * tu) * tv;
  if (h === h) return h;
  return z[Math.min(ny - 1, Math.max(0, Math.round(v))) * nx + Math.min(nx - 1, Math.max(0, Math.round(u)))];
}

function bilinearShade(s: Uint8Array, z: Float32Array, nx: number, ny: number, u: number, v: number): number {
  const i = Math.min(nx - 1, Math.max(0, Math.round(u))), j = Math.min(ny - 1, Math.max(0, Math.round(v)));
  const cu = u < 0 ? 0 : u > nx - 1 ? nx - 1 : u, cv = v < 0 ? 0 : v > ny - 1 ? ny - 1 : v;
  const i0 = Math.min(Math.floor(cu), Math.max(0, nx - 2)), j0 = Math.min(Math.floor(cv), Math.max(0, ny - 2));
  const i1 = Math.min(i0 + 1, nx - 1), j1 = Math.min(j0 + 1, ny - 1), tu = cu - i0, tv = cv - j0;
  const ks = [j0 * nx + i0, j0 * nx + i1, j1 * nx + i0, j1 * nx + i1];
  if (ks.some((k) => z[k] !== z[k])) return s[j * nx + i];
  return (s[ks[0]] * (1 - tu) + s[ks[1]] * tu) * (1 - tv) + (s[ks[2]] * (1 - tu) + s[ks[3]] * tu) * tv;
}

/** A tile's RGBA as PNG. */
export async function tilePng(rgba: Uint8Array): Promise<Buffer> {
  return sharp(Buffer.from(rgba.buffer, rgba.byteOffset, rgba.byteLength), { raw: { width: TILE_SIZE, height: TILE_SIZE, channels: 4 } })
    .png({ compressionLevel: 6 }).toBuffer();
}

/**
 * Terrain heightmap of geographic tile (z, x, y): 65 × 65 float32 metres, rows from the north; null when the
 * tile does not meet the DTM.
 */
export function terrainTile(r: LoadedRaster, z: number, x: number, y: number): Float32Array | null {
  const box = geographicTileBounds(z, x, y);
  if (!tileMeetsRaster(r, box) || !r.crs.fromWgs84 || !r.filled) return null;
  const { nx, ny, x0, y1, cell } = r.grid, f = r.filled, from = r.crs.fromWgs84;
  const N = TERRAIN_SIZE, out = new Float32Array(N * N);
  const centre = f[(ny >> 1) * nx + (nx >> 1)];
  const hu = r.crs.heightUnit;
  for (let j = 0; j < N; j++) {
    const lat = box[3] - ((box[3] - box[1]) * j) / (N - 1);
    for (let i = 0; i < N; i++) {
      const lon = box[0] + ((box[2] - box[0]) * i) / (N - 1);
      const [px, py] = from(lon, lat);
      // Far from the CRS's area proj4 may give no finite answer: such a sample is far from the DTM too.
      const h = Number.isFinite(px) && Number.isFinite(py) ? bilinearHeight(f, nx, ny, (px - x0) / cell - 0.5, (y1 - py) / cell - 0.5) : centre;
      out[j * N + i] = h * hu;
    }
  }
  return out;
}
