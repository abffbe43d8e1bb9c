/**
 * Seed files of the fuzz campaign: small LAS/LAZ/COPC files written by the project's own writers (packages/las
 * writer, packages/laz-encode, the demo scene of packages/scene) and, when ../shared/data is there, small
 * files derived from the real samples (kept in memory and under the OS temp folder only, never in the repo).
 * Real files are shrunk (a LAS to its first records, a LAZ to its first chunks or a re-encoding of its first
 * points under its own header and VLRs) so that one fuzz case stays in the milliseconds.
 */
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { createPointWriter, dimensionsFor, openPointFile, type PointChunk, type WriterOptions } from '@vantage/las';
import { LazEncoder, VARIABLE_CHUNK_SIZE } from '@vantage/laz-encode';
import { describeScene, generateScene } from '@vantage/scene';
import { SHARED_DATA } from '../data.ts';
import { rng } from '../random.ts';

export interface Seed {
  /** e.g. "gen/las12-pdrf3" or "real/pdal/autzen-thin.las". */
  name: string;
  ext: '.las' | '.laz';
  bytes: Uint8Array;
  /** Real-derived seeds must never be written into the repository. */
  real: boolean;
}

/** Points of a random block (bounded coordinates, every standard attribute filled). */
function randomChunk(pf: number, n: number, seed: number): PointChunk {
  const r = rng(seed);
  const X = new Int32Array(n), Y = new Int32Array(n), Z = new Int32Array(n);
  const attributes: PointChunk['attributes'] = {};
  for (const d of dimensionsFor(pf)) {
    if (d.type === 'f64') attributes[d.name] = new Float64Array(n);
    else if (d.type === 'u16') attributes[d.name] = new Uint16Array(n);
    else if (d.type === 'i16') attributes[d.name] = new Int16Array(n);
    else if (d.type === 'u8') attributes[d.name] = new Uint8Array(n);
  }
  for (let i = 0; i < n; i++) {
    X[i] = Math.floor(r() * 100_000); Y[i] = Math.floor(r() * 100_000); Z[i] = Math.floor(r() * 5_000);
    const nr = 1 + Math.floor(r() * 3);
    const set = (k: string, v: number) => { const a = attributes[k]; if (a) (a as Uint8Array)[i] = v; };
    set('returnNumber', 1 + Math.floor(r() * nr)); set('numberOfReturns', nr);
    set('classification', [1, 2, 3, 5, 6, 7, 9][Math.floor(r() * 7)]!);
    set('intensity', Math.floor(r() * 65535)); set('pointSourceId', 1 + Math.floor(r() * 4));
    for (const c of ['red', 'green', 'blue', 'nir']) set(c, Math.floor(r() * 65535));
    const t = attributes.gpsTime as Float64Array | undefined;
    if (t) t[i] = 1e8 + i * 1e-4;
  }
  return { count: n, X, Y, Z, attributes };
}

async function writeSeed(dir: string, name: string, ext: '.las' | '.laz', opts: WriterOptions, chunks: Iterable<PointChunk>): Promise<Seed> {
  const file = path.join(dir, `${name.replace(/[^a-z0-9]+/gi, '-')}${ext}`);
  const w = await createPointWriter(file, opts);
  for (const c of chunks) await w.writeChunk(c);
  await w.close();
  return { name, ext, bytes: new Uint8Array(fs.readFileSync(file)), real: false };
}

const WKT = 'PROJCS["WGS 84 / UTM zone 32N",GEOGCS["WGS 84",DATUM["WGS_1984",SPHEROID["WGS 84",6378137,298.257223563]],PRIMEM["Greenwich",0],UNIT["degree",0.0174532925199433]],PROJECTION["Transverse_Mercator"],PARAMETER["latitude_of_origin",0],PARAMETER["central_meridian",9],PARAMETER["scale_factor",0.9996],PARAMETER["false_easting",500000],PARAMETER["false_northing",0],UNIT["metre",1],AUTHORITY["EPSG","32632"]]';

/** Files made by the project's writers: every point family, LAS 1.2 and 1.4, LAZ with several chunks. */
export async function generatedSeeds(dir: string): Promise<Seed[]> {
  const base = { scale: [0.01, 0.01, 0.01] as [number, number, number], offset: [500_000, 5_400_000, 0] as [number, number, number] };
  const out: Seed[] = [];
  const eb = [{ name: 'amplitude', dataType: 3 }, { name: 'deviation', dataType: 9, scale: 0.5 }];
  for (const [pf, version, ext, n] of [
    [0, '1.2', '.las', 200], [1, '1.2', '.las', 300], [2, '1.2', '.las', 150], [3, '1.2', '.las', 400],
    [6, '1.4', '.las', 300], [7, '1.4', '.las', 250], [8, '1.4', '.las', 200],
    [1, '1.2', '.laz', 700], [3, '1.2', '.laz', 500], [0, '1.2', '.laz', 300],
    [6, '1.4', '.laz', 600], [7, '1.4', '.laz', 450], [8, '1.4', '.laz', 350],
  ] as const) {
    out.push(await writeSeed(dir, `gen/${ext.slice(1)}${version.replace('.', '')}-pdrf${pf}`, ext, {
      ...base, pointFormat: pf, version, lazChunkSize: 200, crs: pf >= 6 ? { source: 'wkt', wkt: WKT } : { source: 'geotiff', epsg: 32632 },
    }, [randomChunk(pf, n, 100 + pf)]));
  }
  // Extra bytes, in both families, compressed and not.
  for (const [pf, ext] of [[3, '.las'], [7, '.laz'], [1, '.laz']] as const) {
    out.push(await writeSeed(dir, `gen/extrabytes-pdrf${pf}${ext}`, ext, {
      ...base, pointFormat: pf, version: pf >= 6 ? '1.4' : '1.2', extraBytes: eb, lazChunkSize: 150,
    }, [randomChunk(pf, 400, 7 + pf)]));
  }
  // An empty file (0 points) is valid LAS: its mutations exercise the count checks.
  out.push(await writeSeed(dir, 'gen/empty-las14', '.las', { ...base, pointFormat: 6, version: '1.4' }, []));
  out.push(await writeSeed(dir, 'gen/empty-laz12', '.laz', { ...base, pointFormat: 1, version: '1.2' }, []));
  // The demo scene (realistic attribute statistics for the LAZ coders).
  const scene = { points: 1_500, seed: 3 };
  const sc = describeScene(scene);
  for (const ext of ['.las', '.laz'] as const) {
    out.push(await writeSeed(dir, `gen/scene${ext}`, ext, {
      pointFormat: sc.pointFormat, version: '1.4', scale: sc.scale, offset: sc.offset, crs: { ...sc.crs, source: 'wkt' }, lazChunkSize: 500,
    }, generateScene(scene, 700)));
  }
  out.push(copcLike(out.find((s) => s.name === 'gen/laz14-pdrf6')!));
  return out;
}

const u32 = (b: Uint8Array, o: number) => new DataView(b.buffer, b.byteOffset, b.byteLength).getUint32(o, true);

/**
 * A COPC-shaped LAZ: the "copc" info VLR (user "copc", record 1, 160 bytes) inserted as the first VLR, as
 * COPC requires, with the offsets behind it moved. The reader treats COPC as LAZ with that flag.
 */
function copcLike(laz: Seed): Seed {
  const b = laz.bytes;
  const dv = new DataView(b.buffer, b.byteOffset, b.byteLength);
  const headerSize = dv.getUint16(94, true), opd = u32(b, 96);
  const vlr = new Uint8Array(54 + 160);
  const vdv = new DataView(vlr.buffer);
  vlr.set(new TextEncoder().encode('copc'), 2);
  vdv.setUint16(18, 1, true);
  vdv.setUint16(20, 160, true);
  vlr.set(new TextEncoder().encode('COPC info VLR'), 22);
  const out = new Uint8Array(b.length + vlr.length);
  out.set(b.subarray(0, headerSize), 0);
  out.set(vlr, headerSize);
  out.set(b.subarray(headerSize), headerSize + vlr.length);
  const odv = new DataView(out.buffer);
  const shift = vlr.length;
  odv.setUint32(96, opd + shift, true);
  odv.setUint32(100, u32(b, 100) + 1, true);
  const tablePtr = opd + shift;
  odv.setBigInt64(tablePtr, odv.getBigInt64(tablePtr, true) + BigInt(shift), true);
  if (b[25]! >= 4 && odv.getBigUint64(235, true) > 0n) odv.setBigUint64(235, odv.getBigUint64(235, true) + BigInt(shift), true);
  return { name: 'gen/copc-like', ext: '.laz', bytes: out, real: false };
}

/** Real LAS: header and VLRs kept, the first `keep` records, counts patched, EVLRs and waveform pointers dropped. */
async function shrinkLas(file: string, keep: number): Promise<Uint8Array> {
  const r = await openPointFile(file);
  try {
    const h = r.header;
    const n = Math.min(keep, h.pointCount);
    const all = fs.readFileSync(file);
    const out = new Uint8Array(h.offsetToPointData + n * h.recordLength);
    out.set(all.subarray(0, out.length));
    patchCount(out, h.versionMinor, n);
    return out;
  } finally {
    await r.close();
  }
}

function patchCount(out: Uint8Array, minor: number, n: number): void {
  const dv = new DataView(out.buffer, out.byteOffset, out.byteLength);
  dv.setUint32(107, n, true);
  for (let k = 0; k < 5; k++) dv.setUint32(111 + 4 * k, k === 0 ? n : 0, true);
  if (minor >= 3) dv.setBigUint64(227, 0n, true);
  if (minor >= 4) {
    dv.setBigUint64(235, 0n, true); dv.setUint32(243, 0, true); dv.setBigUint64(247, BigInt(n), true);
    for (let k = 0; k < 15; k++) dv.setBigUint64(255 + 8 * k, BigInt(k === 0 ? n : 0), true);
  }
}

/**
 * Real LAZ: its header and VLRs (LASzip VLR included) with either its own first chunks, when they are
 * small, or its first `keep` points re-encoded by packages/laz-encode in chunks of `chunk` points.
 */
async function shrinkLaz(file: string, keep: number, chunk: number): Promise<Uint8Array> {
  const r = await openPointFile(file);
  try {
    const h = r.header;
    const all = fs.readFileSync(file);
    const lz = h.laszip!;
    const variable = lz.chunkSize === VARIABLE_CHUNK_SIZE;
    const chunks = r.lazChunks ?? [];
    let taken = 0, points = 0;
    while (taken < chunks.length && points + chunks[taken]!.points <= keep && (variable || taken === 0 || chunks[taken - 1]!.points === lz.chunkSize)) {
      points += chunks[taken]!.points;
      taken++;
    }
    const enc = new LazEncoder(h.pointFormat, h.recordLength, { chunkSize: variable || taken ? lz.chunkSize : chunk });
    let body: Uint8Array[];
    let table: Uint8Array;
    if (taken > 0) {
      const own = chunks.slice(0, taken);
      body = own.map((c) => all.subarray(c.offset, c.offset + c.bytes));
      table = enc.chunkTable(own);
    } else {
      const recs: Uint8Array[] = [];
      for await (const b of r.records({ maxPoints: chunk })) {
        recs.push(b.data.slice(0, Math.min(b.count, keep - points) * h.recordLength));
        points += Math.min(b.count, keep - points);
        if (points >= keep) break;
      }
      body = recs.map((d) => enc.compressChunk(d, d.length / h.recordLength));
      table = enc.chunkTable(recs.map((d, i) => ({ points: d.length / h.recordLength, bytes: body[i]!.length })));
    }
    const head = all.subarray(0, h.offsetToPointData);
    const dataBytes = body.reduce((s, c) => s + c.length, 0);
    const out = new Uint8Array(head.length + 8 + dataBytes + table.length);
    out.set(head, 0);
    const dv = new DataView(out.buffer);
    dv.setBigInt64(head.length, BigInt(head.length + 8 + dataBytes), true);
    let p = head.length + 8;
    for (const c of body) { out.set(c, p); p += c.length; }
    out.set(table, p);
    if (taken === 0) {
      // The LASzip VLR's chunk size must match the re-encoded chunks (offset 12 of its payload).
      const lzVlr = h.vlrs.find((v) => v.userId === 'laszip encoded' && v.recordId === 22204)!;
      dv.setUint32(lzVlr.dataOffset! + 12, chunk, true);
    }
    patchCount(out, h.versionMinor, points);
    return out;
  } finally {
    await r.close();
  }
}

/** The real sample files used as seeds (relative to ../shared/data), with how they are shrunk. */
const REAL: { rel: string; keep: number }[] = [
  { rel: 'change/autzen-bmx-2010.las', keep: 900 },
  { rel: 'pdal/autzen-thin.las', keep: 1_000 },
  { rel: 'pdal/mvk-thin.las', keep: 1_000 },
  { rel: 'pdal/4_6_crop.las', keep: 1_000 },
  { rel: 'pdal/autzen_trim_7.las', keep: 800 },
  { rel: 'laspy/vegetation_1_3.las', keep: 1_000 },
  { rel: 'laspy/simple1_4.las', keep: 1_000 },
  { rel: 'isprs/samp21-utm.laz', keep: 3_000 },
  { rel: 'laspy/plane.laz', keep: 2_000 },
  { rel: 'lidr/Megaplot.laz', keep: 2_000 },
  { rel: 'lastools/house.laz', keep: 2_000 },
  { rel: 'pdal/lone-star.copc.laz', keep: 2_000 },
  { rel: 'pdal/las_with_several_extra_byte_bloc.laz', keep: 1_500 },
];

export async function realSeeds(): Promise<Seed[]> {
  const out: Seed[] = [];
  for (const { rel, keep } of REAL) {
    const file = path.join(SHARED_DATA, rel);
    if (!fs.existsSync(file)) continue;
    const laz = rel.endsWith('.laz');
    const bytes = laz ? await shrinkLaz(file, keep, 500) : await shrinkLas(file, keep);
    out.push({ name: `real/${rel}`, ext: laz ? '.laz' : '.las', bytes, real: true });
  }
  return out;
}

/** Every seed: generated ones always, real-derived ones when the sample data is there (and `real` is not false). */
export async function allSeeds(opts: { real?: boolean } = {}): Promise<Seed[]> {
  const dir = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-seeds-'));
  try {
    return [...await generatedSeeds(dir), ...(opts.real === false ? [] : await realSeeds())];
  } finally {
    fs.rmSync(dir, { recursive: true, force: true });
  }
}
