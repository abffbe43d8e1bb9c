/**
 * The raster core on synthetic clouds whose surfaces are known exactly: a sloped ground plane with a hole,
 * a roofed block without ground below it, and a second patch 30 m away; GeoTIFF read back by the `geotiff`
 * npm package (and by gdalinfo when the machine has it); XYZ and terrain tiles against the grids.
 */
import { spawnSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { fromArrayBuffer } from 'geotiff';
import proj4 from 'proj4';
import { describe, expect, it } from 'vitest';
import {
  RasterAccumulator, autoResolution, closing, decodeGeoTiff, encodeGeoTiff, geographicTileBounds, gridFor, hillshade,
  nearestFill, niceStep, pointDensity, rasterCrs, renderTile, terrainTile, wgs84Bounds, NO_DATA, TERRAIN_SIZE, type LoadedRaster, type RasterGrid,
} from '../src/index.ts';

const OX = 500000, OY = 5400000;
const plane = (x: number, y: number): number => 100 + 0.1 * (x - OX) + 0.05 * (y - OY);
const RED = [65535, 0, 0], BLUE = [0, 0, 65535];
/** Block (no ground below, roof 10 m above the plane) and hole (no points at all), in local metres. */
const inBlock = (u: number, v: number): boolean => u >= 14 && u < 20 && v >= 14 && v < 20;
const inHole = (u: number, v: number): boolean => u >= 26 && u < 31 && v >= 8 && v < 13;

/** Points every 0.25 m on [0, 40)² and on the far patch [70, 80) × [0, 10) (local metres), classes and colours as above. */
function scene(): { X: Int32Array; Y: Int32Array; Z: Int32Array; classes: Uint8Array; red: Uint16Array; green: Uint16Array; blue: Uint16Array; count: number } {
  const pts: number[][] = [];
  const add = (u: number, v: number): void => {
    if (inHole(u, v)) return;
    const x = OX + u, y = OY + v, roof = inBlock(u, v);
    pts.push([x, y, plane(x, y) + (roof ? 10 : 0), roof ? 6 : 2, ...(roof ? BLUE : RED)]);
  };
  for (let u = 0.125; u < 40; u += 0.25) for (let v = 0.125; v < 40; v += 0.25) add(u, v);
  for (let u = 70.125; u < 80; u += 0.25) for (let v = 0.125; v < 10; v += 0.25) add(u, v);
  // A high-noise point above the block: never part of the DSM.
  pts.push([OX + 17, OY + 17, 400, 18, 0, 65535, 0]);
  const n = pts.length;
  const s = { X: new Int32Array(n), Y: new Int32Array(n), Z: new Int32Array(n), classes: new Uint8Array(n), red: new Uint16Array(n), green: new Uint16Array(n), blue: new Uint16Array(n), count: n };
  pts.forEach((p, i) => {
    s.X[i] = Math.round((p[0] - OX) * 1000); s.Y[i] = Math.round((p[1] - OY) * 1000); s.Z[i] = Math.round(p[2] * 1000);
    s.classes[i] = p[3]; s.red[i] = p[4]; s.green[i] = p[5]; s.blue[i] = p[6];
  });
  return s;
}

function build(cell = 0.5) {
  const s = scene();
  const grid = gridFor([OX, OY], [OX + 80, OY + 40], cell);
  const acc = new RasterAccumulator(grid, new Set(['dtm', 'dsm', 'ortho'] as const));
  // In two batches, the second first: the result must not depend on the order of the points.
  const half = s.count >> 1;
  const part = (a: number, b: number) => ({
    count: b - a, X: s.X.subarray(a, b), Y: s.Y.subarray(a, b), Z: s.Z.subarray(a, b), scale: [0.001, 0.001, 0.001] as const, offset: [OX, OY, 0] as const,
    classes: s.classes.subarray(a, b), red: s.red.subarray(a, b), green: s.green.subarray(a, b), blue: s.blue.subarray(a, b),
  });
  acc.add(part(half, s.count));
  acc.add(part(0, half));
  return { grid, acc, out: acc.finish() };
}

/** Cell of local metres (u, v). */
const cellOf = (g: RasterGrid, u: number, v: number): number => Math.floor((g.y1 - (OY + v)) / g.cell) * g.nx + Math.floor((OX + u - g.x0) / g.cell);
const centre = (g: RasterGrid, k: number): [number, number] => [g.x0 + ((k % g.nx) + 0.5) * g.cell, g.y1 - (Math.floor(k / g.nx) + 0.5) * g.cell];

describe('DTM, DSM and ortho of a known surface', () => {
  const { grid, out } = build();
  const dtm = out.dtm!, dsm = out.dsm!, ortho = out.ortho!;

  it('the DTM lies on the ground plane where there is ground, and is interpolated under the block and across the hole', () => {
    let worstData = 0, worstBlock = 0, worstHole = 0, cells = 0;
    for (let k = 0; k < dtm.length; k++) {
      const [x, y] = centre(grid, k), u = x - OX, v = y - OY;
      if (u > 40 || v > 40 || (u > 40 && u < 70)) continue;
      if (!(dtm[k] === dtm[k])) continue;
      cells++;
      const d = Math.abs(dtm[k] - plane(x, y));
      if (inBlock(u, v)) worstBlock = Math.max(worstBlock, d);
      else if (inHole(u, v)) worstHole = Math.max(worstHole, d);
      else worstData = Math.max(worstData, d);
    }
    // Cell means of points on a plane are the plane at the points' mean position: exact to the mm grid.
    expect(worstData).toBeLessThan(0.002);
    // The harmonic fill of a linear surface is linear; the multigrid's few sweeps leave a few cm.
    expect(worstBlock).toBeLessThan(0.05);
    expect(worstHole).toBeLessThan(0.05);
    expect(cells).toBeGreaterThan(80 * 80 * 0.9);
  });

  it('cells far from every point stay no-data; the gap between the patches is not invented', () => {
    // 55 m east: 15 m from either patch (30 cells), beyond the DTM's reach of 8 cells.
    const k = cellOf(grid, 55, 5);
    expect(dtm[k]).toBeNaN();
    expect(dsm[k]).toBeNaN();
    expect(ortho[k * 4 + 3]).toBe(0);
    // The far patch has its own values.
    const f = cellOf(grid, 75, 5), [x, y] = centre(grid, f);
    expect(Math.abs(dtm[f] - plane(x, y))).toBeLessThan(0.002);
  });

  it('the DSM is the highest point (roofs 10 m up, noise left out), never below the DTM; ortho is the top point\'s colour', () => {
    const b = cellOf(grid, 17, 17), [x, y] = centre(grid, b);
    expect(dsm[b] - plane(x, y)).toBeGreaterThan(9.9);
    expect(dsm[b] - plane(x, y)).toBeLessThan(10.1);
    let below = 0;
    for (let k = 0; k < dsm.length; k++) if (dsm[k] < dtm[k]) below++;
    expect(below).toBe(0);
    expect([...ortho.subarray(b * 4, b * 4 + 4)]).toEqual([0, 0, 255, 255]);
    const g = cellOf(grid, 5, 5);
    expect([...ortho.subarray(g * 4, g * 4 + 4)]).toEqual([255, 0, 0, 255]);
    // The hole (5 m, 10 cells) is wider than the DSM's reach (2 cells): no DSM or colour there.
    const h = cellOf(grid, 28.5, 10.5);
    expect(dsm[h]).toBeNaN();
    expect(ortho[h * 4 + 3]).toBe(0);
  });

  it('no ground point: the DTM refuses (NoGroundError), the DSM is still there', () => {
    const g = gridFor([0, 0], [10, 10], 1);
    const acc = new RasterAccumulator(g, new Set(['dtm', 'dsm'] as const));
    acc.add({ count: 1, X: Int32Array.of(5), Y: Int32Array.of(5), Z: Int32Array.of(3), scale: [1, 1, 1], offset: [0, 0, 0], classes: Uint8Array.of(6) });
    expect(() => acc.dtm()).toThrow(/no ground points/);
    expect(acc.dsm()[Math.floor(g.y1 - 5) * g.nx + 5]).toBe(3);
  });

  it('a closing fills gaps up to 2r cells and does not grow the outline', () => {
    const nx = 20, ny = 3, occ = new Uint8Array(nx * ny);
    for (let i = 0; i < nx; i++) if (i < 5 || (i >= 9 && i < 12) || i >= 17) occ[nx + i] = 1; // gaps of 4 and 5 cells
    const c = closing(occ, nx, ny, 2);
    expect([...c.subarray(nx, 2 * nx)].join('')).toBe('11111111111100000111');
    expect([...c.subarray(0, nx)].every((v) => v === 0)).toBe(true);
  });
});

describe('default resolution', () => {
  it('twice the point spacing, rounded to 1, 2 or 5 × 10^k; coarser when the grid would be too large', () => {
    expect(niceStep(0.67)).toBe(0.5);
    expect(niceStep(1.6)).toBe(2);
    expect(niceStep(3.3)).toBe(5);
    expect(autoResolution(9, [0, 0], [500, 500])).toBe(0.5); // 9 pts/unit²: spacing 1/3
    expect(autoResolution(0.25, [0, 0], [500, 500])).toBe(5); // spacing 2 → 4 → 5
    expect(autoResolution(100, [0, 0], [1e5, 1e5])).toBeGreaterThanOrEqual(20); // 10^10 cells at 0.2 → capped
    expect(() => autoResolution(0, [0, 0], [1, 1])).toThrow(/no point density/);
  });

  it('the density counts the area the leaves cover, not the bounding box; a read down to a level stops at its own leaves', () => {
    const node = (key: string, min: number, max: number, numPoints: number, childMask = 0) => ({ key, min: [min, min, 0] as [number, number, number], max: [max, max, 1] as [number, number, number], numPoints, childMask });
    const nodes = [node('r', 0, 100, 100, 0b11), node('r0', 0, 10, 900), node('r1', 90, 100, 1000)];
    // Two 10 m squares in opposite corners of a 100 m box: ~2000 points on ~200 m², not on 10,000.
    const d = pointDensity(nodes, 2000);
    expect(d).toBeGreaterThan(8);
    expect(d).toBeLessThan(10.5);
    // Only the root read (maxLevel 0): its box is the footprint.
    expect(pointDensity([nodes[0]!], 100)).toBeCloseTo(0.01, 4);
  });
});

describe('GeoTIFF', () => {
  const { grid, out } = build();
  const geo = { x0: grid.x0, y1: grid.y1, cell: grid.cell, epsg: 32632, geographic: false };

  it('Float32 heights read back by geotiff.js: values, no-data, pixel scale, tiepoint and EPSG GeoKeys', async () => {
    const buf = encodeGeoTiff({ kind: 'float32', width: grid.nx, height: grid.ny, data: out.dtm! }, geo);
    const tiff = await fromArrayBuffer(buf.buffer.slice(buf.byteOffset, buf.byteOffset + buf.length) as ArrayBuffer);
    const img = await tiff.getImage();
    expect([img.getWidth(), img.getHeight()]).toEqual([grid.nx, grid.ny]);
    expect(img.getOrigin().slice(0, 2)).toEqual([grid.x0, grid.y1]);
    expect(img.getResolution().slice(0, 2)).toEqual([0.5, -0.5]);
    expect(img.getGDALNoData()).toBe(NO_DATA);
    const keys = img.getGeoKeys() as Record<string, number>;
    expect(keys.ProjectedCSTypeGeoKey).toBe(32632);
    expect(keys.GTModelTypeGeoKey).toBe(1);
    expect(keys.GTRasterTypeGeoKey).toBe(1);
    const [band] = (await img.readRasters()) as unknown as Float32Array[];
    let same = 0, nodata = 0;
    for (let k = 0; k < band.length; k++) {
      const want = out.dtm![k];
      if (want !== want) { if (band[k] === NO_DATA) nodata++; } else if (band[k] === want) same++;
    }
    expect(same + nodata).toBe(band.length);
    expect(nodata).toBeGreaterThan(0);
    // The project's own reader gives the same raster back (what the tile server draws from).
    const d = decodeGeoTiff(buf);
    expect(d.kind).toBe('float32');
    expect([d.x0, d.y1, d.cell]).toEqual([grid.x0, grid.y1, grid.cell]);
    for (let k = 0; k < band.length; k++) if (!(Object.is(d.data[k], out.dtm![k]) || (d.data[k] !== d.data[k] && out.dtm![k] !== out.dtm![k]))) throw new Error(`cell ${k}`);
  });

  it('RGBA ortho read back; a CRS without EPSG is user-defined with its WKT as citation', async () => {
    const wkt = 'PROJCS["Local TM",GEOGCS["WGS 84",DATUM["WGS_1984",SPHEROID["WGS 84",6378137,298.257223563]],PRIMEM["Greenwich",0],UNIT["degree",0.0174532925199433]],PROJECTION["Transverse_Mercator"],PARAMETER["central_meridian",9],PARAMETER["scale_factor",0.9996],PARAMETER["false_easting",500000],UNIT["metre",1]]';
    const buf = encodeGeoTiff({ kind: 'rgba8', width: grid.nx, height: grid.ny, data: out.ortho! }, { ...geo, epsg: undefined, wkt });
    const img = await (await fromArrayBuffer(buf.buffer.slice(buf.byteOffset, buf.byteOffset + buf.length) as ArrayBuffer)).getImage();
    expect(img.getSamplesPerPixel()).toBe(4);
    const keys = img.getGeoKeys() as Record<string, number | string>;
    expect(keys.ProjectedCSTypeGeoKey).toBe(32767);
    expect(String(keys.PCSCitationGeoKey)).toContain('Local TM');
    expect(String(keys.GTCitationGeoKey)).toBe(wkt);
    const px = (await img.readRasters({ interleave: true })) as unknown as Uint8Array;
    expect(Buffer.from(px).equals(Buffer.from(out.ortho!))).toBe(true);
    expect(Buffer.from(decodeGeoTiff(buf).data as Uint8Array).equals(Buffer.from(out.ortho!))).toBe(true);
  });

  it('gdalinfo reads the CRS, the corner and the no-data (skipped where GDAL is not installed)', () => {
    const has = spawnSync('gdalinfo', ['--version'], { encoding: 'utf8' });
    if (has.status !== 0) return; // no GDAL on this machine: geotiff.js above is the check
    const dir = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-gtiff-'));
    try {
      const f = path.join(dir, 'dtm.tif');
      fs.writeFileSync(f, encodeGeoTiff({ kind: 'float32', width: grid.nx, height: grid.ny, data: out.dtm! }, geo));
      const info = JSON.parse(spawnSync('gdalinfo', ['-json', f], { encoding: 'utf8' }).stdout);
      expect(info.geoTransform).toEqual([grid.x0, 0.5, 0, grid.y1, 0, -0.5]);
      expect(info.bands[0].noDataValue).toBe(NO_DATA);
      expect(JSON.stringify(info.coordinateSystem)).toContain('32632');
    } finally {
      fs.rmSync(dir, { recursive: true, force: true });
    }
  });

  it('a geographic CRS: GTModelType 2 and GeographicTypeGeoKey', async () => {
    const buf = encodeGeoTiff({ kind: 'float32', width: 2, height: 1, data: Float32Array.of(1, NaN) }, { x0: 9, y1: 48, cell: 1e-5, epsg: 4326, geographic: true });
    const img = await (await fromArrayBuffer(buf.buffer.slice(buf.byteOffset, buf.byteOffset + buf.length) as ArrayBuffer)).getImage();
    expect(img.getGeoKeys()).toMatchObject({ GTModelTypeGeoKey: 2, GeographicTypeGeoKey: 4326 });
    expect(img.getResolution().slice(0, 2)).toEqual([1e-5, -1e-5]);
    expect(Array.from((await img.readRasters())[0] as Float32Array)).toEqual([1, NO_DATA]);
    expect(rasterCrs({ crs: { epsg: 4326, source: 'test' } }).geographic).toBe(true);
  });

  it('refuses files of other layouts with a clear error', () => {
    expect(() => decodeGeoTiff(Buffer.from('MM\0*garbage'))).toThrow(/not a little-endian TIFF/);
  });
});

describe('tiles', () => {
  const { grid, out } = build();
  const crs = rasterCrs({ crs: { epsg: 32632, source: 'test' } });
  const bounds: [number, number, number, number] = [grid.x0, grid.y1 - grid.ny * grid.cell, grid.x0 + grid.nx * grid.cell, grid.y1];
  const wgs84 = wgs84Bounds(crs, bounds);
  const loaded = (name: 'dtm' | 'ortho'): LoadedRaster => name === 'ortho'
    ? { name, grid, crs, wgs84, data: out.ortho! }
    : { name, grid, crs, wgs84, data: out.dtm!, heightRange: [96, 106], shade: hillshade(out.dtm!, grid), filled: nearestFill(out.dtm!, grid) };
  const utm = proj4('+proj=utm +zone=32 +datum=WGS84 +units=m +no_defs', 'EPSG:4326');
  /** Tile and pixel of local metres (u, v) at zoom z. */
  const pixel = (u: number, v: number, z: number) => {
    const [lon, lat] = utm.forward([OX + u, OY + v]);
    const n = 2 ** z, fx = ((lon + 180) / 360) * n;
    const s = Math.sin((lat * Math.PI) / 180), fy = (0.5 - Math.log((1 + s) / (1 - s)) / (4 * Math.PI)) * n;
    return { x: Math.floor(fx), y: Math.floor(fy), px: Math.floor((fx % 1) * 256), py: Math.floor((fy % 1) * 256) };
  };

  /** The RGBA of the pixel at local metres (u, v) in its XYZ tile of zoom z. */
  const rgbaAt = (name: 'dtm' | 'ortho', u: number, v: number, z: number): number[] => {
    const p = pixel(u, v, z), rgba = renderTile(loaded(name), z, p.x, p.y), k = (p.py * 256 + p.px) * 4;
    return [...rgba.subarray(k, k + 4)];
  };

  it('an ortho XYZ tile: the block blue, the ground red, the gap between the patches and the world outside transparent', () => {
    expect(rgbaAt('ortho', 17, 17, 19)).toEqual([0, 0, 255, 255]);
    expect(rgbaAt('ortho', 5, 30, 19)).toEqual([255, 0, 0, 255]);
    expect(rgbaAt('ortho', 55, 5, 19)[3]).toBe(0);
    expect(rgbaAt('ortho', 5, -20, 19)[3]).toBe(0);
    // A tile elsewhere on Earth: every pixel transparent.
    expect(renderTile(loaded('ortho'), 19, 10, 10).every((v) => v === 0)).toBe(true);
  });

  it('a DTM XYZ tile is opaque shaded relief inside the data, transparent outside', () => {
    const p = rgbaAt('dtm', 10, 10, 18);
    expect(p[3]).toBe(255);
    expect(p[0] + p[1] + p[2]).toBeGreaterThan(0);
    expect(rgbaAt('dtm', 55, 20, 18)[3]).toBe(0);
    // Higher ground is drawn in another tint than lower ground (the plane rises 4 m to the east).
    expect(rgbaAt('dtm', 2, 20, 19)).not.toEqual(rgbaAt('dtm', 38, 20, 19));
  });

  it('coarse tiles (pixels of 50 m to 5 km, projected one by one): a pixel is opaque exactly where its centre falls on a DTM cell', () => {
    for (const z of [5, 11]) {
      const p = pixel(20, 20, z), rgba = renderTile(loaded('dtm'), z, p.x, p.y), n = 2 ** z;
      let opaque = 0, wrong = 0;
      for (let py = 0; py < 256; py++) {
        for (let px = 0; px < 256; px++) {
          const lon = ((p.x + (px + 0.5) / 256) / n) * 360 - 180, lat = (Math.atan(Math.sinh(Math.PI * (1 - (2 * (p.y + (py + 0.5) / 256)) / n))) * 180) / Math.PI;
          const [ux, uy] = utm.inverse([lon, lat]);
          const i = Math.round((ux - grid.x0) / grid.cell - 0.5), j = Math.round((grid.y1 - uy) / grid.cell - 0.5);
          const onData = (ux - grid.x0) / grid.cell >= 0 && (grid.y1 - uy) / grid.cell >= 0 && i < grid.nx && j < grid.ny && out.dtm![j * grid.nx + i] === out.dtm![j * grid.nx + i];
          if (rgba[(py * 256 + px) * 4 + 3] !== (onData ? 255 : 0)) wrong++;
          if (onData) opaque++;
        }
      }
      expect(wrong).toBe(0);
      expect(opaque).toBeLessThanOrEqual(z === 5 ? 0 : 4);
    }
  });

  it('a terrain tile: 65 × 65 heights from the north-west corner equal to the DTM inside it, the nearest DTM value outside; none far away', () => {
    const r = loaded('dtm');
    const [lon, lat] = utm.forward([OX + 20, OY + 20]);
    const z = 18, w = 180 / 2 ** z, x = Math.floor((lon + 180) / w), y = Math.floor((90 - lat) / w);
    const h = terrainTile(r, z, x, y)!;
    expect(h.length).toBe(TERRAIN_SIZE * TERRAIN_SIZE);
    const box = geographicTileBounds(z, x, y);
    expect(lon >= box[0] && lon <= box[2] && lat >= box[1] && lat <= box[3]).toBe(true);
    const lo = Math.min(...Array.from(out.dtm!).filter((v) => v === v)), hi = Math.max(...Array.from(out.dtm!).filter((v) => v === v));
    let inside = 0;
    for (let j = 0; j < TERRAIN_SIZE; j++) {
      for (let i = 0; i < TERRAIN_SIZE; i++) {
        const v = h[j * TERRAIN_SIZE + i];
        expect(v).toBeGreaterThanOrEqual(lo - 1e-3);
        expect(v).toBeLessThanOrEqual(hi + 1e-3);
        const sLon = box[0] + ((box[2] - box[0]) * i) / 64, sLat = box[3] - ((box[3] - box[1]) * j) / 64;
        const [px, py] = utm.inverse([sLon, sLat]);
        if (px > OX + 1 && px < OX + 39 && py > OY + 1 && py < OY + 39 && !inBlock(px - OX, py - OY) && !inHole(px - OX, py - OY)) {
          expect(Math.abs(v - plane(px, py))).toBeLessThan(0.01);
          inside++;
        }
      }
    }
    // The tile is ~50 × 75 m, samples ~1 m apart: hundreds fall on the ground of the 40 m patch.
    expect(inside).toBeGreaterThan(300);
    expect(terrainTile(r, z, 0, 0)).toBeNull();
  });
});
