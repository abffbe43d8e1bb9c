/**
 * The project's GeoTIFF format, both ways: `encodeGeoTiff` writes a raster as a little-endian baseline TIFF
 * with GeoTIFF 1.1 keys, and `decodeGeoTiff` reads back what it wrote (the tile server draws its tiles from
 * the stored file, so there is one copy of each product on disk).
 *
 *  - Float32 heights (DTM, DSM): one sample, SampleFormat 3, GDAL_NODATA = NO_DATA (-9999; NaN in memory).
 *  - UInt8 RGBA (ortho): four samples, ExtraSamples = unassociated alpha (0 where there is no data).
 *  - Strips of ~64 KiB, deflate (node:zlib, Compression 8) with a predictor: horizontal differencing (2) for
 *    UInt8, the floating-point predictor (3) for Float32 (byte planes per row, then differencing).
 *  - ModelPixelScale + ModelTiepoint (pixel (0, 0)'s corner at (x0, y1): PixelIsArea), and the CRS as
 *    ProjectedCSTypeGeoKey / GeographicTypeGeoKey from the EPSG code, or user-defined (32767) with the WKT as
 *    the citation in GeoAsciiParams when there is no EPSG code.
 */
import zlib from 'node:zlib';

/** The no-data value written to Float32 files (cells without data are NaN in memory). */
export const NO_DATA = -9999;

export interface GeoReference {
  /** West edge of column 0 and north edge of row 0, in the CRS's units. */
  x0: number;
  y1: number;
  /** Cell size (both axes), CRS units. */
  cell: number;
  /** EPSG code of the CRS, when it has one. */
  epsg?: number;
  /** WKT of the CRS (cited when there is no EPSG code). */
  wkt?: string;
  /** Geographic (lon/lat) rather than projected. */
  geographic: boolean;
}

export type RasterData =
  | { kind: 'float32'; width: number; height: number; data: Float32Array }
  | { kind: 'rgba8'; width: number; height: number; data: Uint8Array };

// TIFF tag numbers.
const T = {
  width: 256, height: 257, bits: 258, compression: 259, photometric: 262, stripOffsets: 273, samples: 277,
  rowsPerStrip: 278, stripBytes: 279, planar: 284, predictor: 317, extraSamples: 338, sampleFormat: 339,
  pixelScale: 33550, tiepoint: 33922, geoKeys: 34735, geoDoubles: 34736, geoAscii: 34737, gdalNoData: 42113,
} as const;
// TIFF field types.
const SHORT = 3, LONG = 4, DOUBLE = 12, ASCII = 2;
const TYPE_SIZE: Record<number, number> = { 1: 1, 2: 1, 3: 2, 4: 4, 12: 8 };
// GeoKey ids.
const GK = { model: 1024, rasterType: 1025, citation: 1026, geographic: 2048, geogCitation: 2049, projected: 3072, pcsCitation: 3073 } as const;
const USER_DEFINED = 32767;
const STRIP_BYTES = 64 * 1024;

interface Entry { tag: number; type: number; values: number[] | string }

/** The GeoKey directory, its double and ASCII params for a CRS. */
function geoKeys(g: GeoReference): { keys: number[]; ascii: string } {
  const keys: [number, number, number, number][] = [];
  let ascii = '';
  const cite = (key: number, text: string): void => {
    const s = text.replace(/\|/g, '/') + '|';
    keys.push([key, T.geoAscii, s.length, ascii.length]);
    ascii += s;
  };
  keys.push([GK.model, 0, 1, g.geographic ? 2 : 1]);
  keys.push([GK.rasterType, 0, 1, 1]); // PixelIsArea: the tiepoint is a cell corner
  const code = g.epsg && g.epsg > 0 && g.epsg < USER_DEFINED ? g.epsg : USER_DEFINED;
  if (code === USER_DEFINED && g.wkt) cite(GK.citation, g.wkt);
  keys.push([g.geographic ? GK.geographic : GK.projected, 0, 1, code]);
  if (code === USER_DEFINED && g.wkt) cite(g.geographic ? GK.geogCitation : GK.pcsCitation, g.wkt);
  keys.sort((a, b) => a[0] - b[0]);
  return { keys: [1, 1, 0, keys.length, ...keys.flat()], ascii };
}

/** Horizontal differencing on one row of `spp`-sample bytes (predictor 2), in place. */
function diffBytes(row: Uint8Array, spp: number): void {
  for (let i = row.length - 1; i >= spp; i--) row[i] = (row[i] - row[i - spp]) & 0xff;
}

/** One Float32 row as the floating-point predictor (3) stores it: byte planes, most significant first, differenced. */
function floatRow(src: Float32Array, from: number, width: number, out: Uint8Array): void {
  const bytes = new Uint8Array(src.buffer, src.byteOffset + from * 4, width * 4);
  for (let i = 0; i < width; i++) for (let b = 0; b < 4; b++) out[(3 - b) * width + i] = bytes[i * 4 + b];
  diffBytes(out, 1);
}

/** A raster as a GeoTIFF file. */
export function encodeGeoTiff(r: RasterData, g: GeoReference): Buffer {
  const { width, height } = r;
  if (!(width > 0 && height > 0)) throw new RangeError(`a GeoTIFF needs at least one cell (got ${width} × ${height})`);
  const isFloat = r.kind === 'float32';
  const spp = isFloat ? 1 : 4, rowBytes = width * (isFloat ? 4 : 4);
  if (r.data.length !== width * height * spp) throw new RangeError(`raster data holds ${r.data.length} values, ${width} × ${height} × ${spp} expected`);
  const rowsPerStrip = Math.max(1, Math.min(height, Math.floor(STRIP_BYTES / rowBytes)));
  const strips: Buffer[] = [];
  const row = new Uint8Array(rowBytes);
  let data: Float32Array | null = null;
  if (isFloat) {
    // NaN (no data) is written as NO_DATA: GDAL_NODATA compares values, and not every reader takes "nan".
    data = Float32Array.from(r.data, (v) => (v === v ? v : NO_DATA));
  }
  for (let y0 = 0; y0 < height; y0 += rowsPerStrip) {
    const rows = Math.min(rowsPerStrip, height - y0);
    const raw = new Uint8Array(rows * rowBytes);
    for (let y = 0; y < rows; y++) {
      if (data) floatRow(data, (y0 + y) * width, width, row);
      else { row.set((r.data as Uint8Array).subarray((y0 + y) * rowBytes, (y0 + y + 1) * rowBytes)); diffBytes(row, 4); }
      raw.set(row, y * rowBytes);
    }
    strips.push(zlib.deflateSync(raw, { level: 6 }));
  }
  const gk = geoKeys(g);
  const entries: Entry[] = [
    { tag: T.width, type: LONG, values: [width] },
    { tag: T.height, type: LONG, values: [height] },
    { tag: T.bits, type: SHORT, values: isFloat ? [32] : [8, 8, 8, 8] },
    { tag: T.compression, type: SHORT, values: [8] },
    { tag: T.photometric, type: SHORT, values: [isFloat ? 1 : 2] },
    { tag: T.stripOffsets, type: LONG, values: strips.map(() => 0) },
    { tag: T.samples, type: SHORT, values: [spp] },
    { tag: T.rowsPerStrip, type: LONG, values: [rowsPerStrip] },
    { tag: T.stripBytes, type: LONG, values: strips.map((s) => s.length) },
    { tag: T.planar, type: SHORT, values: [1] },
    { tag: T.predictor, type: SHORT, values: [isFloat ? 3 : 2] },
    ...(isFloat ? [] : [{ tag: T.extraSamples, type: SHORT, values: [2] }]),
    { tag: T.sampleFormat, type: SHORT, values: isFloat ? [3] : [1, 1, 1, 1] },
    { tag: T.pixelScale, type: DOUBLE, values: [g.cell, g.cell, 0] },
    { tag: T.tiepoint, type: DOUBLE, values: [0, 0, 0, g.x0, g.y1, 0] },
    { tag: T.geoKeys, type: SHORT, values: gk.keys },
    ...(gk.ascii ? [{ tag: T.geoAscii, type: ASCII, values: gk.ascii }] : []),
    ...(isFloat ? [{ tag: T.gdalNoData, type: ASCII, values: String(NO_DATA) }] : []),
  ];
  // Layout: header (8), IFD, the values that do not fit in an entry, then the strips.
  const ifdSize = 2 + entries.length * 12 + 4;
  const extra: Buffer[] = [];
  let extraAt = 8 + ifdSize;
  const ifd = Buffer.alloc(ifdSize);
  ifd.writeUInt16LE(entries.length, 0);
  const payloads = entries.map((e) => valueBytes(e));
  const dataStart = extraAt + payloads.reduce((s, p) => s + (p.length > 4 ? p.length + (p.length & 1) : 0), 0);
  // Strip offsets are known once the layout is: fill them before encoding.
  let at = dataStart;
  const offsets = strips.map((s) => { const o = at; at += s.length; return o; });
  const so = entries.findIndex((e) => e.tag === T.stripOffsets);
  entries[so].values = offsets;
  payloads[so] = valueBytes(entries[so]);
  entries.forEach((e, k) => {
    const p = payloads[k], base = 2 + k * 12;
    ifd.writeUInt16LE(e.tag, base);
    ifd.writeUInt16LE(e.type, base + 2);
    ifd.writeUInt32LE(typeof e.values === 'string' ? p.length : e.values.length, base + 4);
    if (p.length <= 4) p.copy(ifd, base + 8);
    else {
      ifd.writeUInt32LE(extraAt, base + 8);
      const padded = p.length & 1 ? Buffer.concat([p, Buffer.alloc(1)]) : p;
      extra.push(padded);
      extraAt += padded.length;
    }
  });
  ifd.writeUInt32LE(0, ifdSize - 4);
  const header = Buffer.from([0x49, 0x49, 42, 0, 8, 0, 0, 0]);
  return Buffer.concat([header, ifd, ...extra, ...strips]);
}

function valueBytes(e: Entry): Buffer {
  if (typeof e.values === 'string') return Buffer.from(e.values + '\0', 'latin1');
  const size = TYPE_SIZE[e.type];
  const b = Buffer.alloc(e.values.length * size);
  e.values.forEach((v, i) => {
    if (e.type === SHORT) b.writeUInt16LE(v, i * 2);
    else if (e.type === LONG) b.writeUInt32LE(v, i * 4);
    else b.writeDoubleLE(v, i * 8);
  });
  return b;
}

/**
 * A GeoTIFF that `encodeGeoTiff` wrote, decoded: the raster (no-data back to NaN) and its cell grid. Other
 * TIFF layouts (tiles, big-endian, other predictors) are refused with an error naming what differs.
 */
export function decodeGeoTiff(buf: Buffer, name = 'GeoTIFF'): RasterData & { x0: number; y1: number; cell: number } {
  if (buf.length < 8 || buf.readUInt16LE(0) !== 0x4949 || buf.readUInt16LE(2) !== 42) throw new Error(`${name}: not a little-endian TIFF`);
  const ifdAt = buf.readUInt32LE(4);
  const n = buf.readUInt16LE(ifdAt);
  const tags = new Map<number, number[]>();
  for (let k = 0; k < n; k++) {
    const base = ifdAt + 2 + k * 12;
    const tag = buf.readUInt16LE(base), type = buf.readUInt16LE(base + 2), count = buf.readUInt32LE(base + 4);
    const size = TYPE_SIZE[type] ?? 1;
    const at = count * size <= 4 ? base + 8 : buf.readUInt32LE(base + 8);
    const vals: number[] = [];
    if (type === SHORT || type === LONG || type === DOUBLE) {
      for (let i = 0; i < count; i++) vals.push(type === SHORT ? buf.readUInt16LE(at + 2 * i) : type === LONG ? buf.readUInt32LE(at + 4 * i) : buf.readDoubleLE(at + 8 * i));
    }
    tags.set(tag, vals);
  }
  const one = (t: number, what: string): number => {
    const v = tags.get(t);
    if (!v?.length) throw new Error(`${name}: no ${what} tag`);
    return v[0];
  };
  const width = one(T.width, 'ImageWidth'), height = one(T.height, 'ImageLength');
  const spp = one(T.samples, 'SamplesPerPixel'), fmt = one(T.sampleFormat, 'SampleFormat'), pred = tags.get(T.predictor)?.[0] ?? 1;
  const isFloat = spp === 1 && fmt === 3;
  if (!isFloat && !(spp === 4 && fmt === 1)) throw new Error(`${name}: ${spp} samples of format ${fmt}: only Float32 heights and RGBA bytes are read`);
  if (one(T.compression, 'Compression') !== 8) throw new Error(`${name}: only deflate-compressed strips are read`);
  const offsets = tags.get(T.stripOffsets) ?? [], counts = tags.get(T.stripBytes) ?? [];
  const rowsPerStrip = one(T.rowsPerStrip, 'RowsPerStrip');
  const [sx] = tags.get(T.pixelScale) ?? [];
  const tie = tags.get(T.tiepoint) ?? [];
  if (!(sx > 0) || tie.length < 6) throw new Error(`${name}: no ModelPixelScale / ModelTiepoint`);
  const rowBytes = width * 4;
  const out = new Uint8Array(width * height * 4);
  for (let s = 0; s < offsets.length; s++) {
    const raw = zlib.inflateSync(buf.subarray(offsets[s], offsets[s] + counts[s]));
    const rows = Math.min(rowsPerStrip, height - s * rowsPerStrip);
    for (let y = 0; y < rows; y++) {
      const row = raw.subarray(y * rowBytes, (y + 1) * rowBytes), dst = (s * rowsPerStrip + y) * rowBytes;
      if (isFloat) {
        if (pred !== 3) throw new Error(`${name}: Float32 strips need predictor 3`);
        for (let i = 1; i < row.length; i++) row[i] = (row[i] + row[i - 1]) & 0xff;
        for (let i = 0; i < width; i++) for (let b = 0; b < 4; b++) out[dst + i * 4 + b] = row[(3 - b) * width + i];
      } else {
        if (pred !== 2) throw new Error(`${name}: RGBA strips need predictor 2`);
        for (let i = 4; i < row.length; i++) row[i] = (row[i] + row[i - 4]) & 0xff;
        out.set(row, dst);
      }
    }
  }
  const geo = { x0: tie[3], y1: tie[4], cell: sx };
  if (!isFloat) return { kind: 'rgba8', width, height, data: out, ...geo };
  const data = new Float32Array(out.buffer);
  for (let i = 0; i < data.length; i++) if (data[i] === NO_DATA) data[i] = NaN;
  return { kind: 'float32', width, height, data, ...geo };
}
