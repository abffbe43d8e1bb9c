/** Test helpers: laz-perf (decoder only) as the oracle, minimal LAS/LAZ file builder. */
import { readFileSync } from 'node:fs';
import { createLazPerf } from 'laz-perf';
import { LazEncoder } from '../src/index.js';
import { rng } from '../../../tests/random.ts';
export { rng } from '../../../tests/random.ts';

type LazPerfModule = Awaited<ReturnType<typeof createLazPerf>>;
let modP: Promise<LazPerfModule> | null = null;
export function lazPerf(): Promise<LazPerfModule> {
  if (!modP) modP = createLazPerf() as Promise<LazPerfModule>;
  return modP as Promise<LazPerfModule>;
}

export const DATA = '/work/shared/data';

export interface Decoded {
  pdrf: number;
  recordLength: number;
  count: number;
  records: Uint8Array;
  fileSize: number;
}

/** Decode a whole LAS/LAZ file with laz-perf's LASZip reader. */
export async function decodeFile(path: string, maxPoints = Infinity): Promise<Decoded> {
  const m = await lazPerf();
  const file = readFileSync(path);
  return decodeBytes(m, new Uint8Array(file.buffer, file.byteOffset, file.byteLength), maxPoints);
}

export function decodeBytes(m: LazPerfModule, bytes: Uint8Array, maxPoints = Infinity): Decoded {
  const ptr = m._malloc(bytes.length);
  m.HEAPU8.set(bytes, ptr);
  const z = new m.LASZip();
  try {
    z.open(ptr, bytes.length);
    const total = z.getCount();
    const count = Math.min(total, maxPoints);
    const recordLength = z.getPointLength();
    const pdrf = z.getPointFormat();
    const out = new Uint8Array(count * recordLength);
    const pp = m._malloc(recordLength);
    for (let i = 0; i < count; i++) {
      z.getPoint(pp);
      out.set(m.HEAPU8.subarray(pp, pp + recordLength), i * recordLength);
    }
    m._free(pp);
    return { pdrf, recordLength, count, records: out, fileSize: bytes.length };
  } finally {
    z.delete();
    m._free(ptr);
  }
}

/** Decode one compressed chunk with laz-perf's ChunkDecoder. */
export async function decodeChunk(pdrf: number, recordLength: number, chunk: Uint8Array, count: number): Promise<Uint8Array> {
  const m = await lazPerf();
  const ptr = m._malloc(chunk.length + 16);
  m.HEAPU8.set(chunk, ptr);
  m.HEAPU8.fill(0, ptr + chunk.length, ptr + chunk.length + 16);
  const d = new m.ChunkDecoder();
  const pp = m._malloc(recordLength);
  const out = new Uint8Array(count * recordLength);
  try {
    d.open(pdrf, recordLength, ptr);
    for (let i = 0; i < count; i++) {
      d.getPoint(pp);
      out.set(m.HEAPU8.subarray(pp, pp + recordLength), i * recordLength);
    }
  } finally {
    d.delete();
    m._free(pp);
    m._free(ptr);
  }
  return out;
}

/** First index where two record buffers differ, -1 when equal. */
export function firstDiff(a: Uint8Array, b: Uint8Array): number {
  const n = Math.min(a.length, b.length);
  for (let i = 0; i < n; i++) if (a[i] !== b[i]) return i;
  return a.length === b.length ? -1 : n;
}

/**
 * Build a complete LAZ file: LAS 1.2 (PDRF 0-5) or 1.4 (PDRF 6+) header, the laszip VLR,
 * chunk-table offset, chunks, chunk table.
 */
export function buildLaz(enc: LazEncoder, records: Uint8Array, count: number, chunkPoints?: number[]): Uint8Array {
  const rl = enc.recordLength;
  const sizes: number[] = [];
  if (chunkPoints) sizes.push(...chunkPoints);
  else for (let s = 0; s < count; s += enc.chunkSize) sizes.push(Math.min(enc.chunkSize, count - s));
  const chunks: Uint8Array[] = [];
  let start = 0;
  for (const n of sizes) {
    chunks.push(enc.compressChunk(records.subarray(start * rl, (start + n) * rl), n));
    start += n;
  }
  const table = enc.chunkTable(chunks.map((c, i) => ({ bytes: c.length, points: sizes[i] })));
  const vlr = enc.laszipVlr();
  const las14 = enc.pointFormat >= 6;
  const headerSize = las14 ? 375 : 227;
  const vlrSize = 54 + vlr.data.length;
  const offsetToPoints = headerSize + vlrSize;
  const chunkBytes = chunks.reduce((s, c) => s + c.length, 0);
  const total = offsetToPoints + 8 + chunkBytes + table.length;
  const out = new Uint8Array(total);
  const dv = new DataView(out.buffer);
  out.set([0x4c, 0x41, 0x53, 0x46], 0); // LASF
  dv.setUint16(24, 0, true);
  out[24] = 1;
  out[25] = las14 ? 4 : 2;
  const ascii = (s: string, off: number) => { for (let i = 0; i < s.length; i++) out[off + i] = s.charCodeAt(i); };
  ascii('vantage', 26);
  ascii('vantage laz-encode test', 58);
  dv.setUint16(94, headerSize, true);
  dv.setUint32(96, offsetToPoints, true);
  dv.setUint32(100, 1, true); // number of VLRs
  out[104] = enc.pointFormat | 0x80; // compressed flag bit
  dv.setUint16(105, rl, true);
  dv.setUint32(107, las14 ? 0 : count, true); // legacy count
  for (let i = 0; i < 3; i++) dv.setFloat64(131 + i * 8, 0.01, true);
  // bounds left at 0 (not checked by the decoder)
  if (las14) {
    dv.setBigUint64(247, BigInt(count), true);
  }
  let p = headerSize;
  dv.setUint16(p, 0, true);
  ascii(vlr.userId, p + 2);
  dv.setUint16(p + 18, vlr.recordId, true);
  dv.setUint16(p + 20, vlr.data.length, true);
  ascii(vlr.description, p + 22);
  out.set(vlr.data, p + 54);
  p = offsetToPoints;
  dv.setBigInt64(p, BigInt(offsetToPoints + 8 + chunkBytes), true);
  p += 8;
  for (const c of chunks) {
    out.set(c, p);
    p += c.length;
  }
  out.set(table, p);
  return out;
}


export interface SynthOptions {
  seed?: number;
  extraBytes?: number;
  /** scanner channels to cycle through (PDRF 6+), e.g. [0,1,2,3] */
  channels?: number[];
  /** use nasty values: huge coordinate jumps, odd gps bit patterns, wrap-arounds */
  extreme?: boolean;
  /** keep classification / user data / flags / psid / scan angle constant (empty layers) */
  constantAttrs?: boolean;
}

/**
 * Realistic-ish synthetic records: scan lines of smooth coordinates, multi-return pulses,
 * classes, monotone gps time with some jitter, slowly varying rgb/nir, extra bytes.
 */
export function synthRecords(pdrf: number, count: number, opt: SynthOptions = {}): { records: Uint8Array; recordLength: number } {
  const base = ({ 0: 20, 1: 28, 2: 26, 3: 34, 6: 30, 7: 36, 8: 38 } as Record<number, number>)[pdrf];
  const eb = opt.extraBytes ?? 0;
  const rl = base + eb;
  const out = new Uint8Array(count * rl);
  const dv = new DataView(out.buffer);
  const R = rng(opt.seed ?? 1);
  const ri = (n: number) => Math.floor(R() * n);
  const las14 = pdrf >= 6;
  const channels = opt.channels ?? [0];
  let x = 100000, y = 200000, z = 5000;
  let t = 123456.789;
  let ret = 1, nret = 1;
  let r = 30000, g = 20000, b = 10000, nir = 40000;
  let psid = 17, cls = 2, user = 0, angle = 0;
  let chIdx = 0;
  const ebState = new Uint8Array(eb);
  for (let i = 0; i < count; i++) {
    const o = i * rl;
    if (ret >= nret) {
      // new pulse
      nret = 1 + (R() < 0.3 ? ri(las14 ? 6 : 5) : 0);
      ret = 1;
      x += 30 + ri(20) - 10;
      if (i % 500 === 0) { y += 50; x = 100000 + ri(100); psid = R() < 0.2 ? psid + 1 : psid; }
      t += 0.00001 + (R() < 0.01 ? R() * 5 : 0);
      if (R() < 0.05) chIdx = (chIdx + 1 + ri(3)) % channels.length;
    } else {
      ret++;
    }
    z += ri(41) - 20;
    let zz = z - (ret - 1) * (50 + ri(200));
    let xx = x, yy = y + ri(5);
    let gpsLo: number | null = null, gpsHi = 0;
    if (opt.extreme) {
      const e = ri(40);
      if (e === 0) xx = (ri(0x100000000) | 0);
      if (e === 1) yy = -0x80000000;
      if (e === 2) zz = 0x7fffffff;
      if (e === 3) { gpsLo = ri(0x100000000); gpsHi = ri(0x100000000) | 0; }
      if (e === 4) { gpsLo = 0; gpsHi = 0x7ff80000; } // NaN
      if (e === 5) { gpsLo = 0; gpsHi = 0x80000000 | 0; } // -0.0
      if (e === 6) t = -t;
    }
    dv.setInt32(o, xx, true);
    dv.setInt32(o + 4, yy, true);
    dv.setInt32(o + 8, zz, true);
    const constant = opt.constantAttrs;
    dv.setUint16(o + 12, constant ? 77 : opt.extreme && ri(10) === 0 ? ri(65536) : 100 + ri(200) * (ret === 1 ? 2 : 1), true);
    if (!constant) {
      if (R() < 0.02) cls = [1, 2, 3, 4, 5, 6, 9][ri(7)];
      if (R() < 0.01) user = ri(256);
      if (R() < 0.1) angle += ri(3) - 1;
    }
    const sdf = constant ? 1 : (i >> 7) & 1;
    const eof = constant ? 0 : (i % 500 === 499 ? 1 : 0);
    let tt = t;
    if (las14) {
      dv.setUint8(o + 14, (ret & 15) | ((nret & 15) << 4));
      const cflags = constant ? 0 : R() < 0.01 ? ri(16) : 0;
      dv.setUint8(o + 15, cflags | ((channels[chIdx] & 3) << 4) | (sdf << 6) | (eof << 7));
      dv.setUint8(o + 16, constant ? 6 : opt.extreme && ri(50) === 0 ? ri(256) : cls);
      dv.setUint8(o + 17, constant ? 9 : user);
      dv.setInt16(o + 18, constant ? -1234 : opt.extreme && ri(30) === 0 ? ri(65536) - 32768 : angle * 100, true);
      dv.setUint16(o + 20, constant ? 4242 : psid, true);
      if (gpsLo !== null) { dv.setUint32(o + 22, gpsLo, true); dv.setInt32(o + 26, gpsHi, true); }
      else dv.setFloat64(o + 22, tt, true);
    } else {
      dv.setUint8(o + 14, (ret & 7) | ((nret & 7) << 3) | (sdf << 6) | (eof << 7));
      dv.setUint8(o + 15, constant ? 6 : opt.extreme && ri(50) === 0 ? ri(256) : cls);
      dv.setInt8(o + 16, constant ? -5 : Math.max(-90, Math.min(90, angle)));
      dv.setUint8(o + 17, constant ? 9 : user);
      dv.setUint16(o + 18, constant ? 4242 : psid, true);
      if (pdrf === 1 || pdrf === 3) {
        if (gpsLo !== null) { dv.setUint32(o + 20, gpsLo, true); dv.setInt32(o + 24, gpsHi, true); }
        else dv.setFloat64(o + 20, tt, true);
      }
    }
    const rgbOff = pdrf === 2 ? 20 : pdrf === 3 ? 28 : pdrf >= 7 ? 30 : -1;
    if (rgbOff >= 0) {
      if (!constant) {
        r = Math.max(0, Math.min(65535, r + ri(513) - 256));
        g = R() < 0.1 ? r : Math.max(0, Math.min(65535, g + ri(513) - 256));
        b = R() < 0.1 ? r : Math.max(0, Math.min(65535, b + ri(257) - 128));
        if (R() < 0.05) { g = r; b = r; }
        if (opt.extreme && ri(20) === 0) { r = ri(65536); g = ri(65536); b = ri(65536); }
        nir = Math.max(0, Math.min(65535, nir + ri(101) - 50));
      }
      dv.setUint16(o + rgbOff, r, true);
      dv.setUint16(o + rgbOff + 2, g, true);
      dv.setUint16(o + rgbOff + 4, b, true);
      if (pdrf === 8) dv.setUint16(o + rgbOff + 6, nir, true);
    }
    for (let k = 0; k < eb; k++) {
      if (k === 0) ebState[k] = (ebState[k] + ri(3)) & 255; // slowly varying
      else if (k === 1) ebState[k] = ri(256); // noise
      else if (k === 2) ebState[k] = constant ? 0 : ret; // structured
      else ebState[k] = R() < 0.05 ? ri(256) : ebState[k]; // rarely changing
      out[o + base + k] = ebState[k];
    }
  }
  return { records: out, recordLength: rl };
}
