/**
 * Node payload codec ("vpc1"). Environment-neutral (Node and browsers): no compression here,
 * the caller compresses the bytes (brotli at ingest; served as Content-Encoding: br, which browsers decode natively).
 *
 * Layout (little endian):
 *   magic 'VPC1' | u32 count | u32 columnCount | per column: u8 nameLen, name, u8 type, u8 transform, u32 byteLength | column bytes…
 * Positions are the dataset's integer grid coordinates. Points are stored in acquisition order
 * (input order, which for LiDAR is GPS time), so neighbouring records are neighbouring pulses: each integer
 * column is delta coded when that lowers its entropy, times always; every column is split into byte planes
 * so the compressor sees the slow-changing high bytes together.
 */
import type { PointChunk, ScalarType, TypedArray } from '@vantage/las/types';
import { allocArray, SCALAR_SIZE } from '@vantage/las/types';

const MAGIC = 0x31435056; // 'VPC1'
const TYPES: ScalarType[] = ['u8', 'i8', 'u16', 'i16', 'u32', 'i32', 'u64', 'i64', 'f32', 'f64'];

/** Column transforms. */
const RAW = 0;
const DELTA = 1; // integer delta (wrapping, two's complement) then zigzag
const DELTA64 = 2; // 64-bit bit-pattern delta, for f64 times and u64/i64

export interface NodeColumns {
  count: number;
  X: Int32Array;
  Y: Int32Array;
  Z: Int32Array;
  attributes: Record<string, TypedArray>;
}

function typeOf(a: TypedArray): ScalarType {
  if (a instanceof Uint8Array) return 'u8';
  if (a instanceof Int8Array) return 'i8';
  if (a instanceof Uint16Array) return 'u16';
  if (a instanceof Int16Array) return 'i16';
  if (a instanceof Uint32Array) return 'u32';
  if (a instanceof Int32Array) return 'i32';
  if (a instanceof BigUint64Array) return 'u64';
  if (a instanceof BigInt64Array) return 'i64';
  if (a instanceof Float32Array) return 'f32';
  return 'f64';
}

function asBytes(a: TypedArray): Uint8Array {
  return new Uint8Array(a.buffer, a.byteOffset, a.byteLength);
}

/** Splits n elements of `size` bytes into byte planes (reading each element once through a wide view). */
function shuffle(src: Uint8Array, size: number, n: number, dst: Uint8Array, at: number): void {
  if (size === 1) { dst.set(src.subarray(0, n), at); return; }
  if (size === 2 && src.byteOffset % 2 === 0) {
    const v = new Uint16Array(src.buffer, src.byteOffset, n);
    const lo = at, hi = at + n;
    for (let i = 0; i < n; i++) { const x = v[i]; dst[lo + i] = x; dst[hi + i] = x >>> 8; }
    return;
  }
  if ((size === 4 || size === 8) && src.byteOffset % 4 === 0) {
    const words = size >> 2;
    const v = new Uint32Array(src.buffer, src.byteOffset, n * words);
    for (let w = 0; w < words; w++) {
      const p0 = at + 4 * w * n, p1 = p0 + n, p2 = p1 + n, p3 = p2 + n;
      for (let i = 0, j = w; i < n; i++, j += words) {
        const x = v[j];
        dst[p0 + i] = x; dst[p1 + i] = x >>> 8; dst[p2 + i] = x >>> 16; dst[p3 + i] = x >>> 24;
      }
    }
    return;
  }
  for (let b = 0; b < size; b++) {
    const base = at + b * n;
    for (let i = 0, j = b; i < n; i++, j += size) dst[base + i] = src[j];
  }
}

function unshuffle(src: Uint8Array, at: number, size: number, n: number, dst: Uint8Array): void {
  if (size === 1) { dst.set(src.subarray(at, at + n)); return; }
  for (let b = 0; b < size; b++) {
    const base = at + b * n;
    for (let i = 0, j = b; i < n; i++, j += size) dst[j] = src[base + i];
  }
}

/** Delta + zigzag of 8/16/32-bit integers into an unsigned array of the same width. */
function deltaEncode(a: TypedArray, type: ScalarType, n = a.length): TypedArray {
  const out = allocArray(type.replace('i', 'u') as ScalarType, n);
  // One specialised loop per width: a loop shared by all array types is megamorphic and slow.
  switch (type) {
    case 'u8': case 'i8': deltaZigzag8(a as Uint8Array, out as Uint8Array, n); break;
    case 'u16': case 'i16': deltaZigzag16(new Int16Array(a.buffer, a.byteOffset, n), out as Uint16Array, n); break;
    default: deltaZigzag32(new Int32Array(a.buffer, a.byteOffset, n), out as Uint32Array, n);
  }
  return out;
}

function deltaZigzag8(src: Uint8Array | Int8Array, out: Uint8Array, n: number): void {
  let prev = 0;
  for (let i = 0; i < n; i++) {
    const v = src[i];
    const d = ((v - prev) << 24) >> 24;
    out[i] = (d << 1) ^ (d >> 31);
    prev = v;
  }
}

function deltaZigzag16(src: Int16Array, out: Uint16Array, n: number): void {
  let prev = 0;
  for (let i = 0; i < n; i++) {
    const v = src[i];
    const d = ((v - prev) << 16) >> 16;
    out[i] = (d << 1) ^ (d >> 31);
    prev = v;
  }
}

function deltaZigzag32(src: Int32Array, out: Uint32Array, n: number): void {
  let prev = 0;
  for (let i = 0; i < n; i++) {
    const v = src[i];
    const d = (v - prev) | 0;
    out[i] = (d << 1) ^ (d >> 31);
    prev = v;
  }
}

function deltaDecode(enc: TypedArray, type: ScalarType): TypedArray {
  const n = enc.length;
  const out = allocArray(type, n) as Int32Array;
  const src = enc as Uint32Array;
  let prev = 0;
  for (let i = 0; i < n; i++) {
    const z = src[i];
    const d = (z >>> 1) ^ -(z & 1);
    prev = (prev + d) | 0;
    out[i] = prev; // typed array stores wrap to the column's width
  }
  return out;
}

/** 64-bit delta on bit patterns (two u32 halves), zigzag folded. Lossless for any f64/u64/i64. */
function delta64Encode(a: TypedArray): Uint32Array {
  const n = a.length;
  const w = new Uint32Array(a.buffer, a.byteOffset, n * 2);
  const out = new Uint32Array(n * 2);
  let pl = 0, ph = 0;
  for (let i = 0; i < n; i++) {
    const l = w[2 * i], h = w[2 * i + 1];
    let dl = (l - pl) >>> 0;
    let dh = (h - ph - (l < pl ? 1 : 0)) >>> 0;
    // zigzag on the 64-bit value (dh:dl): (d << 1) ^ (d >> 63)
    const sign = dh >>> 31 ? 0xffffffff : 0;
    const zl = ((dl << 1) ^ sign) >>> 0;
    const zh = (((dh << 1) | (dl >>> 31)) ^ sign) >>> 0;
    out[2 * i] = zl; out[2 * i + 1] = zh;
    pl = l; ph = h;
  }
  return out;
}

function delta64Decode(enc: Uint32Array, type: ScalarType, n: number): TypedArray {
  const out = allocArray(type, n);
  const w = new Uint32Array(out.buffer, 0, n * 2);
  let pl = 0, ph = 0;
  for (let i = 0; i < n; i++) {
    const zl = enc[2 * i], zh = enc[2 * i + 1];
    const sign = zl & 1 ? 0xffffffff : 0;
    const dl = (((zl >>> 1) | (zh << 31)) ^ sign) >>> 0;
    const dh = ((zh >>> 1) ^ sign) >>> 0;
    const l = (pl + dl) >>> 0;
    const h = (ph + dh + (l < pl ? 1 : 0)) >>> 0;
    w[2 * i] = l; w[2 * i + 1] = h;
    pl = l; ph = h;
  }
  return out;
}

/** Order-0 entropy in bits of each byte plane, summed: a cheap stand-in for the compressed size. */
function planeEntropy(bytes: Uint8Array, size: number, n: number): number {
  const hist = new Uint32Array(256);
  let bits = 0;
  for (let b = 0; b < size; b++) {
    hist.fill(0);
    for (let i = b; i < n * size; i += size) hist[bytes[i]]++;
    for (let v = 0; v < 256; v++) {
      const c = hist[v];
      if (c) bits -= c * Math.log2(c / n);
    }
  }
  return bits;
}

/** Chooses raw or delta coding for an integer column, whichever has the lower byte-plane entropy. */
function chooseTransform(name: string, a: TypedArray, type: ScalarType): { transform: number; encoded: TypedArray } {
  if (name === 'gpsTime' || type === 'u64' || type === 'i64') {
    return type === 'f64' || type === 'u64' || type === 'i64' ? { transform: DELTA64, encoded: delta64Encode(a) } : { transform: RAW, encoded: a };
  }
  if (type === 'f32' || type === 'f64' || a.length < 2) return { transform: RAW, encoded: a };
  const size = SCALAR_SIZE[type];
  // A contiguous sample is enough to tell which coding wins.
  const m = Math.min(a.length, 2048);
  const rawBits = planeEntropy(asBytes(a), size, m);
  const deltaBits = planeEntropy(asBytes(deltaEncode(a, type, m)), size, m);
  return deltaBits < rawBits * 0.97 ? { transform: DELTA, encoded: deltaEncode(a, type) } : { transform: RAW, encoded: a };
}

/** Encodes columns into one uncompressed, compressor-friendly buffer. */
export function encodeNode(cols: NodeColumns): Uint8Array {
  const n = cols.count;
  const entries: { name: string; type: ScalarType; transform: number; data: Uint8Array; size: number }[] = [];
  const add = (name: string, arr: TypedArray): void => {
    if (arr.length < n) throw new Error(`Column ${name} has ${arr.length} values for ${n} points`);
    const a = arr.length === n ? arr : (arr.subarray(0, n) as TypedArray);
    const type = typeOf(a);
    const { transform, encoded } = chooseTransform(name, a, type);
    entries.push({ name, type, transform, data: asBytes(encoded), size: SCALAR_SIZE[type] });
  };
  add('X', cols.X); add('Y', cols.Y); add('Z', cols.Z);
  for (const [name, arr] of Object.entries(cols.attributes)) add(name, arr);

  const enc = new TextEncoder();
  const names = entries.map((e) => enc.encode(e.name));
  let headerSize = 12;
  for (const nm of names) headerSize += 1 + nm.length + 1 + 1 + 4;
  let total = headerSize;
  for (const e of entries) total += e.data.length;
  const out = new Uint8Array(total);
  const dv = new DataView(out.buffer);
  dv.setUint32(0, MAGIC, true);
  dv.setUint32(4, n, true);
  dv.setUint32(8, entries.length, true);
  let p = 12;
  entries.forEach((e, i) => {
    out[p++] = names[i].length; out.set(names[i], p); p += names[i].length;
    out[p++] = TYPES.indexOf(e.type); out[p++] = e.transform;
    dv.setUint32(p, e.data.length, true); p += 4;
  });
  for (const e of entries) {
    // 64-bit deltas are stored as u32 pairs: shuffle as 8-byte elements.
    shuffle(e.data, e.transform === DELTA64 ? 8 : e.size, n, out, p);
    p += e.data.length;
  }
  return out;
}

export function decodeNode(buf: Uint8Array): PointChunk {
  const dv = new DataView(buf.buffer, buf.byteOffset, buf.byteLength);
  if (buf.byteLength < 12 || dv.getUint32(0, true) !== MAGIC) throw new Error('Not a Vantage node payload (bad magic)');
  const n = dv.getUint32(4, true);
  const m = dv.getUint32(8, true);
  const dec = new TextDecoder();
  const heads: { name: string; type: ScalarType; transform: number; len: number }[] = [];
  let p = 12;
  for (let i = 0; i < m; i++) {
    const l = buf[p++];
    const name = dec.decode(buf.subarray(p, p + l)); p += l;
    const type = TYPES[buf[p++]];
    const transform = buf[p++];
    const len = dv.getUint32(p, true); p += 4;
    if (!type || len !== n * SCALAR_SIZE[type]) throw new Error(`Corrupt node payload: column ${name}`);
    heads.push({ name, type, transform, len });
  }
  const cols: Record<string, TypedArray> = {};
  for (const h of heads) {
    if (p + h.len > buf.byteLength) throw new Error(`Corrupt node payload: column ${h.name} truncated`);
    const size = SCALAR_SIZE[h.type];
    const raw = new Uint8Array(h.len);
    unshuffle(buf, p, h.transform === DELTA64 ? 8 : size, n, raw);
    p += h.len;
    let arr: TypedArray;
    if (h.transform === DELTA) {
      const u = allocArray(h.type.replace('i', 'u') as ScalarType, n);
      asBytes(u).set(raw);
      arr = deltaDecode(u, h.type);
    } else if (h.transform === DELTA64) {
      arr = delta64Decode(new Uint32Array(raw.buffer), h.type, n);
    } else {
      arr = allocArray(h.type, n);
      asBytes(arr).set(raw);
    }
    cols[h.name] = arr;
  }
  const { X, Y, Z, ...attributes } = cols;
  return { count: n, X: X as Int32Array, Y: Y as Int32Array, Z: Z as Int32Array, attributes };
}
