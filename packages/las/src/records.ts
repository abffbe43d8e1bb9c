import type { DimensionInfo, PointChunk, ScalarType, TypedArray } from './types.ts';
import { SCALAR_SIZE, allocArray } from './types.ts';
import { hasGpsTime, hasNir, hasRgb, hasWavePacket, pointFormatSize } from './formats.ts';

/** What decodeRecords/encodeRecords need to know about a record layout. */
export interface RecordLayout {
  pointFormat: number;
  recordLength: number;
  dimensions: DimensionInfo[];
}

/** How decodeRecords reads one attribute from a record (also the field table of the WASM gather in ingest). */
export type RecordField =
  | { kind: 'scalar'; name: string; type: ScalarType; off: number }
  | { kind: 'i8as16'; name: string; off: number }
  | { kind: 'bits'; name: string; off: number; shift: number; mask: number }
  | { kind: 'zero'; name: string; type: ScalarType };

type Field = RecordField;
interface Compiled { fields: Field[]; dims: DimensionInfo[] }

const cache = new WeakMap<DimensionInfo[], Map<string, Compiled>>();

function standardFields(f: number): Map<string, Field> {
  const m = new Map<string, Field>();
  const s = (name: string, type: ScalarType, off: number) => m.set(name, { kind: 'scalar', name, type, off });
  const b = (name: string, off: number, shift: number, mask: number) => m.set(name, { kind: 'bits', name, off, shift, mask });
  s('intensity', 'u16', 12);
  if (f <= 5) {
    b('returnNumber', 14, 0, 7); b('numberOfReturns', 14, 3, 7); b('scanDirectionFlag', 14, 6, 1); b('edgeOfFlightLine', 14, 7, 1);
    b('classification', 15, 0, 31); b('synthetic', 15, 5, 1); b('keyPoint', 15, 6, 1); b('withheld', 15, 7, 1);
    m.set('overlap', { kind: 'zero', name: 'overlap', type: 'u8' });
    m.set('scanAngle', { kind: 'i8as16', name: 'scanAngle', off: 16 });
    s('userData', 'u8', 17); s('pointSourceId', 'u16', 18);
    if (hasGpsTime(f)) s('gpsTime', 'f64', 20);
    if (hasRgb(f)) { const o = f === 2 ? 20 : 28; s('red', 'u16', o); s('green', 'u16', o + 2); s('blue', 'u16', o + 4); }
  } else {
    b('returnNumber', 14, 0, 15); b('numberOfReturns', 14, 4, 15);
    b('synthetic', 15, 0, 1); b('keyPoint', 15, 1, 1); b('withheld', 15, 2, 1); b('overlap', 15, 3, 1);
    b('scannerChannel', 15, 4, 3); b('scanDirectionFlag', 15, 6, 1); b('edgeOfFlightLine', 15, 7, 1);
    s('classification', 'u8', 16); s('userData', 'u8', 17); s('scanAngle', 'i16', 18); s('pointSourceId', 'u16', 20);
    s('gpsTime', 'f64', 22);
    if (hasRgb(f)) { s('red', 'u16', 30); s('green', 'u16', 32); s('blue', 'u16', 34); }
    if (hasNir(f)) s('nir', 'u16', 36);
  }
  if (hasWavePacket(f)) {
    const o = f === 4 ? 28 : f === 5 ? 34 : f === 9 ? 30 : 38;
    s('wavePacketIndex', 'u8', o); s('waveformOffset', 'u64', o + 1); s('waveformSize', 'u32', o + 9);
    s('returnPointLocation', 'f32', o + 13); s('xt', 'f32', o + 17); s('yt', 'f32', o + 21); s('zt', 'f32', o + 25);
  }
  return m;
}

function compile(layout: RecordLayout): Compiled {
  const key = `${layout.pointFormat}/${layout.recordLength}`;
  let byKey = cache.get(layout.dimensions);
  const hit = byKey?.get(key);
  if (hit) return hit;
  const base = pointFormatSize(layout.pointFormat);
  if (layout.recordLength < base) throw new RangeError(`record length ${layout.recordLength} < ${base} for PDRF ${layout.pointFormat}`);
  const std = standardFields(layout.pointFormat);
  const fields: Field[] = [];
  let extraOff = base;
  for (const d of layout.dimensions) {
    if (d.extra) {
      const size = SCALAR_SIZE[d.type];
      if (extraOff + size > layout.recordLength) throw new RangeError(`extra dimension ${d.name} runs past record length ${layout.recordLength}`);
      fields.push({ kind: 'scalar', name: d.name, type: d.type, off: extraOff });
      extraOff += size;
      continue;
    }
    const f = std.get(d.name);
    if (f) fields.push(f); // unknown non-extra names are ignored
  }
  const c: Compiled = { fields, dims: layout.dimensions };
  if (!byKey) cache.set(layout.dimensions, (byKey = new Map()));
  byKey.set(key, c);
  return c;
}

function readScalar(dv: DataView, type: ScalarType, off: number, stride: number, n: number, out: TypedArray): void {
  let p = off;
  switch (type) {
    case 'u8': { const o = out as Uint8Array; for (let i = 0; i < n; i++, p += stride) o[i] = dv.getUint8(p); break; }
    case 'i8': { const o = out as Int8Array; for (let i = 0; i < n; i++, p += stride) o[i] = dv.getInt8(p); break; }
    case 'u16': { const o = out as Uint16Array; for (let i = 0; i < n; i++, p += stride) o[i] = dv.getUint16(p, true); break; }
    case 'i16': { const o = out as Int16Array; for (let i = 0; i < n; i++, p += stride) o[i] = dv.getInt16(p, true); break; }
    case 'u32': { const o = out as Uint32Array; for (let i = 0; i < n; i++, p += stride) o[i] = dv.getUint32(p, true); break; }
    case 'i32': { const o = out as Int32Array; for (let i = 0; i < n; i++, p += stride) o[i] = dv.getInt32(p, true); break; }
    case 'u64': { const o = out as BigUint64Array; for (let i = 0; i < n; i++, p += stride) o[i] = dv.getBigUint64(p, true); break; }
    case 'i64': { const o = out as BigInt64Array; for (let i = 0; i < n; i++, p += stride) o[i] = dv.getBigInt64(p, true); break; }
    // floats go through their bit patterns so NaN payloads survive a round trip byte-exactly (little-endian host)
    case 'f32': { const o = new Uint32Array(out.buffer, out.byteOffset, n); for (let i = 0; i < n; i++, p += stride) o[i] = dv.getUint32(p, true); break; }
    case 'f64': {
      const o = new Uint32Array(out.buffer, out.byteOffset, 2 * n);
      for (let i = 0; i < 2 * n; i += 2, p += stride) { o[i] = dv.getUint32(p, true); o[i + 1] = dv.getUint32(p + 4, true); }
      break;
    }
  }
}

function writeScalar(dv: DataView, type: ScalarType, off: number, stride: number, n: number, src: TypedArray): void {
  let p = off;
  if (src instanceof BigInt64Array || src instanceof BigUint64Array) {
    for (let i = 0; i < n; i++, p += stride) {
      const v = src[i]!;
      switch (type) {
        case 'u64': dv.setBigUint64(p, BigInt.asUintN(64, v), true); break;
        case 'i64': dv.setBigInt64(p, BigInt.asIntN(64, v), true); break;
        default: writeOne(dv, type, p, Number(v));
      }
    }
    return;
  }
  if (type === 'f32' && src instanceof Float32Array) {
    const s = new Uint32Array(src.buffer, src.byteOffset, n);
    for (let i = 0; i < n; i++, p += stride) dv.setUint32(p, s[i]!, true);
    return;
  }
  if (type === 'f64' && src instanceof Float64Array) {
    const s = new Uint32Array(src.buffer, src.byteOffset, 2 * n);
    for (let i = 0; i < 2 * n; i += 2, p += stride) { dv.setUint32(p, s[i]!, true); dv.setUint32(p + 4, s[i + 1]!, true); }
    return;
  }
  const s = src as Exclude<TypedArray, BigInt64Array | BigUint64Array>;
  switch (type) {
    case 'u8': for (let i = 0; i < n; i++, p += stride) dv.setUint8(p, s[i]!); break;
    case 'i8': for (let i = 0; i < n; i++, p += stride) dv.setInt8(p, s[i]!); break;
    case 'u16': for (let i = 0; i < n; i++, p += stride) dv.setUint16(p, s[i]!, true); break;
    case 'i16': for (let i = 0; i < n; i++, p += stride) dv.setInt16(p, s[i]!, true); break;
    case 'u32': for (let i = 0; i < n; i++, p += stride) dv.setUint32(p, s[i]!, true); break;
    case 'i32': for (let i = 0; i < n; i++, p += stride) dv.setInt32(p, s[i]!, true); break;
    case 'f32': for (let i = 0; i < n; i++, p += stride) dv.setFloat32(p, s[i]!, true); break;
    case 'f64': for (let i = 0; i < n; i++, p += stride) dv.setFloat64(p, s[i]!, true); break;
    default: for (let i = 0; i < n; i++, p += stride) writeOne(dv, type, p, s[i]!);
  }
}

function writeOne(dv: DataView, type: ScalarType, p: number, v: number): void {
  switch (type) {
    case 'u8': dv.setUint8(p, v); break;
    case 'i8': dv.setInt8(p, v); break;
    case 'u16': dv.setUint16(p, v, true); break;
    case 'i16': dv.setInt16(p, v, true); break;
    case 'u32': dv.setUint32(p, v, true); break;
    case 'i32': dv.setInt32(p, v, true); break;
    case 'u64': dv.setBigUint64(p, BigInt.asUintN(64, BigInt(Math.trunc(v))), true); break;
    case 'i64': dv.setBigInt64(p, BigInt.asIntN(64, BigInt(Math.trunc(v))), true); break;
    case 'f32': dv.setFloat32(p, v, true); break;
    case 'f64': dv.setFloat64(p, v, true); break;
  }
}

/** The attributes decodeRecords produces for a layout, in its order, and where each comes from. */
export function recordFields(layout: RecordLayout): readonly RecordField[] {
  return compile(layout).fields;
}

/** Decode `count` raw point records (standard LAS layout) into a struct-of-arrays chunk. */
export function decodeRecords(layout: RecordLayout, data: Uint8Array, count: number): PointChunk {
  const rl = layout.recordLength;
  if (data.length < count * rl) throw new RangeError(`decodeRecords: ${data.length} bytes < ${count} × ${rl}`);
  const { fields } = compile(layout);
  const dv = new DataView(data.buffer, data.byteOffset, count * rl);
  const X = new Int32Array(count), Y = new Int32Array(count), Z = new Int32Array(count);
  for (let i = 0, p = 0; i < count; i++, p += rl) {
    X[i] = dv.getInt32(p, true); Y[i] = dv.getInt32(p + 4, true); Z[i] = dv.getInt32(p + 8, true);
  }
  const attributes: Record<string, TypedArray> = {};
  for (const f of fields) {
    switch (f.kind) {
      case 'scalar': { const a = allocArray(f.type, count); readScalar(dv, f.type, f.off, rl, count, a); attributes[f.name] = a; break; }
      case 'i8as16': { const a = new Int16Array(count); for (let i = 0, p = f.off; i < count; i++, p += rl) a[i] = dv.getInt8(p); attributes[f.name] = a; break; }
      case 'bits': {
        const a = new Uint8Array(count);
        const { shift, mask } = f;
        for (let i = 0, p = f.off; i < count; i++, p += rl) a[i] = (data[p]! >> shift) & mask;
        attributes[f.name] = a; break;
      }
      case 'zero': attributes[f.name] = allocArray(f.type, count); break;
    }
  }
  return { count, X, Y, Z, attributes };
}

/**
 * Encode a chunk into raw records of `layout` (inverse of decodeRecords). Missing attributes are written as 0;
 * values are truncated to the field width (e.g. classification to 5 bits for PDRF 0-5, scanAngle to i8).
 */
export function encodeRecords(layout: RecordLayout, chunk: PointChunk): Uint8Array {
  const rl = layout.recordLength;
  const n = chunk.count;
  const { fields } = compile(layout);
  const out = new Uint8Array(n * rl);
  const dv = new DataView(out.buffer);
  const { X, Y, Z } = chunk;
  for (let i = 0, p = 0; i < n; i++, p += rl) {
    dv.setInt32(p, X[i]!, true); dv.setInt32(p + 4, Y[i]!, true); dv.setInt32(p + 8, Z[i]!, true);
  }
  for (const f of fields) {
    const src = chunk.attributes[f.name];
    if (!src || f.kind === 'zero') continue;
    if (src.length < n) throw new RangeError(`encodeRecords: attribute ${f.name} has ${src.length} values < ${n}`);
    switch (f.kind) {
      case 'scalar': writeScalar(dv, f.type, f.off, rl, n, src); break;
      case 'i8as16': {
        const s = src as Int16Array;
        for (let i = 0, p = f.off; i < n; i++, p += rl) dv.setInt8(p, Number(s[i]!));
        break;
      }
      case 'bits': {
        const { shift, mask } = f;
        if (src instanceof BigInt64Array || src instanceof BigUint64Array) {
          for (let i = 0, p = f.off; i < n; i++, p += rl) out[p] |= (Number(src[i]!) & mask) << shift;
        } else {
          const s = src as Uint8Array;
          for (let i = 0, p = f.off; i < n; i++, p += rl) out[p] |= (s[i]! & mask) << shift;
        }
        break;
      }
    }
  }
  return out;
}
