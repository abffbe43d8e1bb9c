/**
 * Node payload codec ("vpc2"; "vpc1" payloads of older stores still decode). Environment-neutral
 * (Node and browsers): no compression here, the caller compresses the bytes (brotli at ingest; served as
 * Content-Encoding: br, which browsers decode natively).
 *
 * Layout (little endian):
 *   magic 'VPC2' | u32 count | u32 columnCount |
 *   per column: u8 nameLen, name, u8 type, u8 transform, u8 ref, u8 constPlanes, u32 byteLength | column bytes…
 * A column's bytes are its byte planes: one byte for each plane whose bytes are all equal (bit b of
 * constPlanes), then `count` bytes for each other plane, in plane order. (vpc1: no ref, no constPlanes.)
 * Positions are the dataset's integer grid coordinates. Points are stored in acquisition order
 * (input order, which for LiDAR is GPS time), so neighbouring records are neighbouring pulses: each integer
 * column is delta coded when that lowers its entropy, times always; a byte plane with one value is stored once;
 * red, blue and NIR are stored as differences from green when that is cheaper (colour channels move
 * together); every column is split into byte planes so the compressor sees the slow-changing high bytes together.
 */
import type { PointChunk, ScalarType, TypedArray } from '@vantage/las/types';
import { allocArray, SCALAR_SIZE } from '@vantage/las/types';

const MAGIC_V1 = 0x31435056; // 'VPC1'
const MAGIC = 0x32435056; // 'VPC2'
const NO_REF = 0xff;
/** Columns coded as differences from `green` when that lowers their entropy. */
const COLOUR_REF: Record<string, string> = { red: 'green', blue: 'green', nir: 'green' };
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

/**
 * The scalar type of a column's typed array (the one home of this mapping; layers use it too). Anything
 * else, e.g. a Uint8ClampedArray, is refused naming the column (`name`), not coded as if it were f64.
 */
export function scalarTypeOf(a: TypedArray, name?: string): ScalarType {
  if (a instanceof Uint8Array) return 'u8';
  if (a instanceof Int8Array) return 'i8';
  if (a instanceof Uint16Array) return 'u16';
  if (a instanceof Int16Array) return 'i16';
  if (a instanceof Uint32Array) return 'u32';
  if (a instanceof Int32Array) return 'i32';
  if (a instanceof BigUint64Array) return 'u64';
  if (a instanceof BigInt64Array) return 'i64';
  if (a instanceof Float32Array) return 'f32';
  if (a instanceof Float64Array) return 'f64';
  const kind = (a as unknown as { constructor?: { name?: string } } | null)?.constructor?.name ?? typeof a;
  throw new TypeError(`${name === undefined ? 'a column' : `column ${name}`} is a ${kind}, not a typed array of a point column type (${TYPES.join(', ')})`);
}

/** The typed array of `type` over a fresh byte buffer (no copy). */
function typedView(raw: Uint8Array, type: ScalarType, n: number): TypedArray {
  switch (type) {
    case 'u8': return raw;
    case 'i8': return new Int8Array(raw.buffer, 0, n);
    case 'u16': return new Uint16Array(raw.buffer, 0, n);
    case 'i16': return new Int16Array(raw.buffer, 0, n);
    case 'u32': return new Uint32Array(raw.buffer, 0, n);
    case 'i32': return new Int32Array(raw.buffer, 0, n);
    case 'u64': return new BigUint64Array(raw.buffer, 0, n);
    case 'i64': return new BigInt64Array(raw.buffer, 0, n);
    case 'f32': return new Float32Array(raw.buffer, 0, n);
    default: return new Float64Array(raw.buffer, 0, n);
  }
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

/** Joins byte planes back into n elements of `size` bytes (written through a wide view when aligned). */
function unshuffle(src: Uint8Array, at: number, size: number, n: number, dst: Uint8Array): void {
  if (size === 1) { dst.set(src.subarray(at, at + n)); return; }
  if (size === 2 && dst.byteOffset % 2 === 0) {
    const v = new Uint16Array(dst.buffer, dst.byteOffset, n);
    const lo = at, hi = at + n;
    for (let i = 0; i < n; i++) v[i] = src[lo + i] | (src[hi + i] << 8);
    return;
  }
  if ((size === 4 || size === 8) && dst.byteOffset % 4 === 0) {
    const words = size >> 2;
    const v = new Uint32Array(dst.buffer, dst.byteOffset, n * words);
    for (let w = 0; w < words; w++) {
      const p0 = at + 4 * w * n, p1 = p0 + n, p2 = p1 + n, p3 = p2 + n;
      for (let i = 0, j = w; i < n; i++, j += words) v[j] = src[p0 + i] | (src[p1 + i] << 8) | (src[p2 + i] << 16) | (src[p3 + i] << 24);
    }
    return;
  }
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

/** Undoes delta + zigzag: `bytes` holds the zigzag values (width of `type`); returns the column. */
function deltaDecode(bytes: Uint8Array, type: ScalarType, n: number): TypedArray {
  const out = allocArray(type, n);
  // One loop per width, on unsigned views: stores wrap to the width, and each loop stays monomorphic.
  const size = SCALAR_SIZE[type];
  if (size === 1) {
    const o = new Uint8Array(out.buffer, 0, n);
    let prev = 0;
    for (let i = 0; i < n; i++) { const z = bytes[i]; prev = (prev + ((z >>> 1) ^ -(z & 1))) | 0; o[i] = prev; }
  } else if (size === 2) {
    const src = new Uint16Array(bytes.buffer, bytes.byteOffset, n), o = new Uint16Array(out.buffer, 0, n);
    let prev = 0;
    for (let i = 0; i < n; i++) { const z = src[i]; prev = (prev + ((z >>> 1) ^ -(z & 1))) | 0; o[i] = prev; }
  } else {
    const src = new Uint32Array(bytes.buffer, bytes.byteOffset, n), o = new Int32Array(out.buffer, 0, n);
    let prev = 0;
    for (let i = 0; i < n; i++) { const z = src[i]; prev = (prev + ((z >>> 1) ^ -(z & 1))) | 0; o[i] = prev; }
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

/** Bit b set: byte b of every element equals byte b of the first (one pass through a wide view). */
function constantPlanes(bytes: Uint8Array, size: number, n: number): number {
  if (n === 0) return (1 << size) - 1;
  let acc = 0, acc2 = 0;
  // In blocks, stopping once every plane has varied (most columns with varying low bytes stop at once).
  const BLOCK = 1024;
  if (size === 1) {
    const c = bytes[0];
    for (let s = 1; s < n && !acc; s += BLOCK) {
      const e = Math.min(n, s + BLOCK);
      for (let i = s; i < e; i++) acc |= bytes[i] ^ c;
    }
  } else if (size === 2 && bytes.byteOffset % 2 === 0) {
    const v = new Uint16Array(bytes.buffer, bytes.byteOffset, n); const c = v[0];
    for (let s = 1; s < n && !((acc & 0xff) && (acc & 0xff00)); s += BLOCK) {
      const e = Math.min(n, s + BLOCK);
      for (let i = s; i < e; i++) acc |= v[i] ^ c;
    }
  } else if ((size === 4 || size === 8) && bytes.byteOffset % 4 === 0) {
    const w = size >> 2;
    const v = new Uint32Array(bytes.buffer, bytes.byteOffset, n * w);
    const c = v[0];
    const all = (a: number): boolean => (a & 0xff) !== 0 && (a & 0xff00) !== 0 && (a & 0xff0000) !== 0 && (a & 0xff000000) !== 0;
    if (w === 1) {
      for (let s = 1; s < n && !all(acc); s += BLOCK) {
        const e = Math.min(n, s + BLOCK);
        for (let i = s; i < e; i++) acc |= v[i] ^ c;
      }
    } else {
      const c2 = v[1];
      for (let s = 1; s < n && !(all(acc) && all(acc2)); s += BLOCK) {
        const e = Math.min(n, s + BLOCK);
        for (let i = 2 * s; i < 2 * e; i += 2) { acc |= v[i] ^ c; acc2 |= v[i + 1] ^ c2; }
      }
    }
  } else {
    let mask = 0;
    for (let b = 0; b < size; b++) {
      let same = true;
      for (let i = size + b; i < n * size; i += size) if (bytes[i] !== bytes[b]) { same = false; break; }
      if (same) mask |= 1 << b;
    }
    return mask;
  }
  let mask = 0;
  for (let b = 0; b < size; b++) {
    const byte = b < 4 ? (acc >>> (8 * b)) & 255 : (acc2 >>> (8 * (b - 4))) & 255;
    if (byte === 0) mask |= 1 << b;
  }
  return mask;
}

const popcount = (m: number): number => { let c = 0; for (; m; m &= m - 1) c++; return c; };

/** a − b, wrapping in the width of a (same-typed 8/16/32-bit integer columns). */
function subtract(a: TypedArray, b: TypedArray, type: ScalarType): TypedArray {
  const n = a.length;
  const out = allocArray(type, n);
  if (SCALAR_SIZE[type] === 2) {
    const x = a as Uint16Array, y = b as Uint16Array, o = out as Uint16Array;
    for (let i = 0; i < n; i++) o[i] = x[i] - y[i];
  } else if (SCALAR_SIZE[type] === 1) {
    const x = a as Uint8Array, y = b as Uint8Array, o = out as Uint8Array;
    for (let i = 0; i < n; i++) o[i] = x[i] - y[i];
  } else {
    const x = a as Int32Array, y = b as Int32Array, o = out as Int32Array;
    for (let i = 0; i < n; i++) o[i] = x[i] - y[i];
  }
  return out;
}

function add(a: TypedArray, b: TypedArray, type: ScalarType): TypedArray {
  const n = a.length;
  const out = allocArray(type, n);
  if (SCALAR_SIZE[type] === 2) {
    const x = a as Uint16Array, y = b as Uint16Array, o = out as Uint16Array;
    for (let i = 0; i < n; i++) o[i] = x[i] + y[i];
  } else if (SCALAR_SIZE[type] === 1) {
    const x = a as Uint8Array, y = b as Uint8Array, o = out as Uint8Array;
    for (let i = 0; i < n; i++) o[i] = x[i] + y[i];
  } else {
    const x = a as Int32Array, y = b as Int32Array, o = out as Int32Array;
    for (let i = 0; i < n; i++) o[i] = x[i] + y[i];
  }
  return out;
}

const isSmallInt = (t: ScalarType): boolean => t !== 'f32' && t !== 'f64' && t !== 'u64' && t !== 'i64';

/**
 * Chooses the coding of a column from a sample: raw or delta, of the values or (with a reference column)
 * of their differences from it, whichever has the lowest byte-plane entropy. (A column whose planes are
 * all constant is stored raw whatever this says: see PlaneStore.)
 */
function chooseCoding(name: string, a: TypedArray, type: ScalarType, ref?: TypedArray): { transform: number; useRef: boolean } {
  const size = SCALAR_SIZE[type];
  if (name === 'gpsTime' || type === 'u64' || type === 'i64') {
    return { transform: type === 'f64' || type === 'u64' || type === 'i64' ? DELTA64 : RAW, useRef: false };
  }
  if (!isSmallInt(type) || a.length < 2) return { transform: RAW, useRef: false };
  // A contiguous sample is enough to tell which coding wins.
  const m = Math.min(a.length, 2048);
  const sample = a.subarray(0, m) as TypedArray;
  const cands: { bits: number; transform: number; useRef: boolean }[] = [
    { bits: planeEntropy(asBytes(sample), size, m) * 0.97, transform: RAW, useRef: false },
    { bits: planeEntropy(asBytes(deltaEncode(sample, type, m)), size, m), transform: DELTA, useRef: false },
  ];
  let best = cands[0].bits <= cands[1].bits ? cands[0] : cands[1];
  if (ref) {
    // The reference has to earn its keep (3 %), so unrelated channels stay as they are.
    const diff = subtract(sample, ref.subarray(0, m) as TypedArray, type);
    const raw = planeEntropy(asBytes(diff), size, m) * 0.97;
    const delta = planeEntropy(asBytes(deltaEncode(diff, type, m)), size, m);
    const c = raw <= delta ? { bits: raw, transform: RAW, useRef: true } : { bits: delta, transform: DELTA, useRef: true };
    if (c.bits < best.bits * 0.97) best = c;
  }
  return { transform: best.transform, useRef: best.useRef };
}

/**
 * Codes a column and lays out its byte planes as the payload stores them: one byte for each plane whose
 * bytes are all equal (bit b of `mask`), then the other planes in plane order. When every plane of the
 * values themselves is constant, they are stored raw and without reference (`raw`). Ingest plugs in a
 * WASM implementation; `bytes` may be a view that is only valid until the store's next call.
 */
export interface PlaneStore {
  store(a: TypedArray, ref: TypedArray | undefined, size: number, transform: number): { mask: number; bytes: Uint8Array; raw: boolean };
}

/** The TypeScript PlaneStore. */
export const jsPlaneStore: PlaneStore = {
  store(a, ref, size, transform) {
    const n = a.length;
    const type = scalarTypeOf(a);
    const full = (1 << SCALAR_SIZE[type]) - 1;
    const raw = constantPlanes(asBytes(a), SCALAR_SIZE[type], n) === full;
    let encoded = a;
    if (raw) { size = SCALAR_SIZE[type]; } else {
      const src = ref ? subtract(a, ref, type) : a;
      encoded = transform === DELTA64 ? delta64Encode(src) : transform === DELTA ? deltaEncode(src, type) : src;
    }
    const data = asBytes(encoded);
    const mask = raw ? full : constantPlanes(data, size, n);
    const k = popcount(mask);
    const bytes = new Uint8Array(k + (size - k) * n);
    let p = 0;
    for (let b = 0; b < size; b++) if (mask & (1 << b)) bytes[p++] = data[b] ?? 0;
    if (k === 0) shuffle(data, size, n, bytes, 0);
    else if (k < size) {
      const planes = new Uint8Array(size * n);
      shuffle(data, size, n, planes, 0);
      for (let b = 0; b < size; b++) if (!(mask & (1 << b))) { bytes.set(planes.subarray(b * n, (b + 1) * n), p); p += n; }
    }
    return { mask, bytes, raw };
  },
};

/** Encodes columns into one uncompressed, compressor-friendly buffer. */
export function encodeNode(cols: NodeColumns): Uint8Array {
  return encodeNodePlanes(cols).bytes;
}

/**
 * encodeNode, plus the offset where each stored byte plane starts: a compressor that starts a new block
 * there gives every plane entropy codes of its own instead of codes fitted to a mix of planes.
 */
export function encodeNodePlanes(cols: NodeColumns, planeStore: PlaneStore = jsPlaneStore): { bytes: Uint8Array; planes: number[] } {
  const n = cols.count;
  const entries: { name: Uint8Array; type: ScalarType; transform: number; ref: number; size: number; mask: number; bytes: Uint8Array }[] = [];
  const columns: [string, TypedArray][] = [['X', cols.X], ['Y', cols.Y], ['Z', cols.Z], ...Object.entries(cols.attributes)];
  const index = new Map(columns.map(([name], i) => [name, i]));
  for (const [name, arr] of columns) {
    if (arr.length < n) throw new Error(`Column ${name} has ${arr.length} values for ${n} points`);
  }
  const view = (arr: TypedArray): TypedArray => (arr.length === n ? arr : (arr.subarray(0, n) as TypedArray));
  const enc = new TextEncoder();
  let total = 12;
  for (const [name, arr] of columns) {
    const a = view(arr);
    const type = scalarTypeOf(a, name);
    const refName = COLOUR_REF[name];
    const refIdx = refName === undefined ? undefined : index.get(refName);
    // A reference is itself never coded against another column, so decoding needs one pass.
    const refArr = refIdx !== undefined && scalarTypeOf(view(columns[refIdx][1]), refName) === type && isSmallInt(type) ? view(columns[refIdx][1]) : undefined;
    const c = chooseCoding(name, a, type, refArr);
    const size = c.transform === DELTA64 ? 8 : SCALAR_SIZE[type]; // 64-bit deltas are u32 pairs: 8-byte elements
    const s = planeStore.store(a, c.useRef ? refArr : undefined, size, c.transform);
    const nm = enc.encode(name);
    entries.push({
      name: nm, type, transform: s.raw ? RAW : c.transform, ref: !s.raw && c.useRef ? refIdx! : NO_REF,
      size: s.raw ? SCALAR_SIZE[type] : size, mask: s.mask, bytes: s.bytes,
    });
    total += 1 + nm.length + 1 + 1 + 1 + 1 + 4 + s.bytes.length;
  }

  const out = new Uint8Array(total);
  const dv = new DataView(out.buffer);
  dv.setUint32(0, MAGIC, true);
  dv.setUint32(4, n, true);
  dv.setUint32(8, entries.length, true);
  let p = 12;
  for (const e of entries) {
    out[p++] = e.name.length; out.set(e.name, p); p += e.name.length;
    out[p++] = TYPES.indexOf(e.type); out[p++] = e.transform; out[p++] = e.ref; out[p++] = e.mask;
    dv.setUint32(p, e.bytes.length, true); p += 4;
  }
  const starts: number[] = [];
  for (const e of entries) {
    out.set(e.bytes, p);
    let q = p + popcount(e.mask);
    for (let b = 0; b < e.size; b++) if (!(e.mask & (1 << b))) { starts.push(q); q += n; }
    p += e.bytes.length;
  }
  return { bytes: out, planes: starts };
}

/**
 * Decodes a node payload. With `only`, just X/Y/Z and the named attributes are decoded (and the columns
 * they are coded against): a pass that needs positions and a class, such as an export's counting pass,
 * skips the unshuffling of the rest. The payload is checked as a whole either way.
 */
export function decodeNode(buf: Uint8Array, only?: ReadonlySet<string>): PointChunk {
  const dv = new DataView(buf.buffer, buf.byteOffset, buf.byteLength);
  const magic = buf.byteLength >= 12 ? dv.getUint32(0, true) : 0;
  if (magic !== MAGIC && magic !== MAGIC_V1) throw new Error('Not a Vantage node payload (bad magic)');
  const v2 = magic === MAGIC;
  const n = dv.getUint32(4, true);
  const m = dv.getUint32(8, true);
  const dec = new TextDecoder();
  const heads: { name: string; type: ScalarType; transform: number; ref: number; planes: number; len: number }[] = [];
  let p = 12;
  for (let i = 0; i < m; i++) {
    if (p + 1 > buf.byteLength) throw new Error('Corrupt node payload: header truncated');
    const l = buf[p++];
    if (p + l + (v2 ? 8 : 6) > buf.byteLength) throw new Error('Corrupt node payload: header truncated');
    const name = dec.decode(buf.subarray(p, p + l)); p += l;
    const type = TYPES[buf[p++]];
    const transform = buf[p++];
    const ref = v2 ? buf[p++] : NO_REF;
    const planes = v2 ? buf[p++] : 0;
    const len = dv.getUint32(p, true); p += 4;
    const size = type === undefined ? 0 : transform === DELTA64 ? 8 : SCALAR_SIZE[type];
    const c = popcount(planes);
    const want = type === undefined || planes >> size ? -1 : c + (size - c) * n;
    const badTransform = transform > DELTA64 || (transform === DELTA && !isSmallInt(type)) || (transform === DELTA64 && SCALAR_SIZE[type] !== 8);
    if (len !== want || badTransform || (ref !== NO_REF && ref >= m)) throw new Error(`Corrupt node payload: column ${name}`);
    heads.push({ name, type, transform, ref, planes, len });
  }
  for (const h of heads) {
    const r = heads[h.ref];
    if (r && (r.ref !== NO_REF || r.type !== h.type || !isSmallInt(h.type))) throw new Error(`Corrupt node payload: column ${h.name} refers to ${r.name}`);
  }
  // The columns to decode: all, or those asked for and what they are coded against.
  const wanted = (name: string): boolean => !only || name === 'X' || name === 'Y' || name === 'Z' || only.has(name);
  const need = heads.map((h) => wanted(h.name));
  heads.forEach((h, i) => { if (need[i] && h.ref !== NO_REF) need[h.ref] = true; });
  const decoded: (TypedArray | undefined)[] = [];
  for (const [i, h] of heads.entries()) {
    if (p + h.len > buf.byteLength) throw new Error(`Corrupt node payload: column ${h.name} truncated`);
    if (!need[i]) {
      p += h.len;
      decoded.push(undefined);
      continue;
    }
    const size = h.transform === DELTA64 ? 8 : SCALAR_SIZE[h.type];
    const raw = new Uint8Array(n * SCALAR_SIZE[h.type]);
    if (h.planes === 0) {
      unshuffle(buf, p, size, n, raw);
    } else {
      // Expand to full planes (constant ones filled), then interleave as usual.
      const planesBuf = new Uint8Array(size * n);
      let q = p;
      for (let b = 0; b < size; b++) if (h.planes & (1 << b)) planesBuf.fill(buf[q++], b * n, (b + 1) * n);
      for (let b = 0; b < size; b++) {
        if (h.planes & (1 << b)) continue;
        planesBuf.set(buf.subarray(q, q + n), b * n); q += n;
      }
      unshuffle(planesBuf, 0, size, n, raw);
    }
    p += h.len;
    let arr: TypedArray;
    if (h.transform === DELTA) {
      arr = deltaDecode(raw, h.type, n);
    } else if (h.transform === DELTA64) {
      arr = delta64Decode(new Uint32Array(raw.buffer), h.type, n);
    } else {
      arr = typedView(raw, h.type, n);
    }
    decoded.push(arr);
  }
  const cols: Record<string, TypedArray> = {};
  heads.forEach((h, i) => {
    const d = decoded[i];
    if (d && wanted(h.name)) cols[h.name] = h.ref === NO_REF ? d : add(d, decoded[h.ref]!, h.type);
  });
  const { X, Y, Z, ...attributes } = cols;
  return { count: n, X: X as Int32Array, Y: Y as Int32Array, Z: Z as Int32Array, attributes };
}
