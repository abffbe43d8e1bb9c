import type { DimensionInfo, ScalarType } from './types.ts';
import { SCALAR_SIZE } from './types.ts';

/** Size in bytes of the standard part of each point data record format 0..10. */
export const PDRF_SIZE = [20, 28, 26, 34, 57, 63, 30, 36, 38, 59, 67] as const;

export function pointFormatSize(pdrf: number): number {
  const s = PDRF_SIZE[pdrf];
  if (s === undefined) throw new RangeError(`unknown point data record format ${pdrf}`);
  return s;
}

export const hasGpsTime = (f: number) => f !== 0 && f !== 2;
export const hasRgb = (f: number) => f === 2 || f === 3 || f === 5 || f === 7 || f === 8 || f === 10;
export const hasNir = (f: number) => f === 8 || f === 10;
export const hasWavePacket = (f: number) => f === 4 || f === 5 || f === 9 || f === 10;

/** Extra bytes descriptor (LASF_Spec record 4), LAS 1.4 R15. */
export interface ExtraByteDescriptor {
  name: string;
  /** 0 = untyped (`size` bytes), 1 u8, 2 i8, 3 u16, 4 i16, 5 u32, 6 i32, 7 u64, 8 i64, 9 f32, 10 f64; 11..30 deprecated 2/3-element arrays. */
  dataType: number;
  /** Byte count; required for dataType 0 (stored in `options`), derived otherwise. */
  size?: number;
  /** Raw options bits (bit0 no_data, bit1 min, bit2 max, bit3 scale, bit4 offset). Derived from the fields on write. */
  options?: number;
  description?: string;
  noData?: number;
  min?: number;
  max?: number;
  scale?: number;
  offset?: number;
}

const EB_TYPES: (ScalarType | undefined)[] = [undefined, 'u8', 'i8', 'u16', 'i16', 'u32', 'i32', 'u64', 'i64', 'f32', 'f64'];

/** The extra-bytes data type (1..10) that stores one value of a scalar type: what writers put in the descriptor. */
export function extraBytesDataType(type: ScalarType): number {
  return EB_TYPES.indexOf(type);
}

/** Scalar type and element count of an extra-bytes data type. */
export function extraByteType(d: ExtraByteDescriptor): { type: ScalarType; n: number } {
  const t = d.dataType;
  if (t === 0) return { type: 'u8', n: Math.max(0, d.size ?? d.options ?? 0) };
  if (t >= 1 && t <= 10) return { type: EB_TYPES[t]!, n: 1 };
  if (t >= 11 && t <= 20) return { type: EB_TYPES[t - 10]!, n: 2 };
  if (t >= 21 && t <= 30) return { type: EB_TYPES[t - 20]!, n: 3 };
  throw new RangeError(`unknown extra bytes data type ${t}`);
}

export function extraByteSize(d: ExtraByteDescriptor): number {
  const { type, n } = extraByteType(d);
  return SCALAR_SIZE[type] * n;
}

/** Standard dimensions of a PDRF, in record order (X/Y/Z excluded, they live in the chunk's X/Y/Z). */
export function standardDimensions(pdrf: number): DimensionInfo[] {
  pointFormatSize(pdrf);
  const d = (name: string, type: ScalarType): DimensionInfo => ({ name, type });
  const out: DimensionInfo[] = [d('intensity', 'u16')];
  if (pdrf <= 5) {
    out.push(d('returnNumber', 'u8'), d('numberOfReturns', 'u8'), d('scanDirectionFlag', 'u8'), d('edgeOfFlightLine', 'u8'),
      d('classification', 'u8'), d('synthetic', 'u8'), d('keyPoint', 'u8'), d('withheld', 'u8'), d('overlap', 'u8'),
      d('scanAngle', 'i16'), d('userData', 'u8'), d('pointSourceId', 'u16'));
  } else {
    out.push(d('returnNumber', 'u8'), d('numberOfReturns', 'u8'), d('synthetic', 'u8'), d('keyPoint', 'u8'), d('withheld', 'u8'),
      d('overlap', 'u8'), d('scannerChannel', 'u8'), d('scanDirectionFlag', 'u8'), d('edgeOfFlightLine', 'u8'),
      d('classification', 'u8'), d('userData', 'u8'), d('scanAngle', 'i16'), d('pointSourceId', 'u16'));
  }
  if (hasGpsTime(pdrf)) out.push(d('gpsTime', 'f64'));
  if (hasRgb(pdrf)) out.push(d('red', 'u16'), d('green', 'u16'), d('blue', 'u16'));
  if (hasNir(pdrf)) out.push(d('nir', 'u16'));
  if (hasWavePacket(pdrf)) {
    out.push(d('wavePacketIndex', 'u8'), d('waveformOffset', 'u64'), d('waveformSize', 'u32'), d('returnPointLocation', 'f32'),
      d('xt', 'f32'), d('yt', 'f32'), d('zt', 'f32'));
  }
  return out;
}

function sanitize(name: string): string {
  const s = name.replace(/\0.*$/s, '').trim().replace(/[^A-Za-z0-9_]+/g, '_').replace(/^_+|_+$/g, '');
  return s || 'extra';
}

/**
 * All per-point dimensions of a PDRF plus its extra bytes, in record order.
 * `recordLength` larger than the described bytes adds untyped u8 dims `extraByte_<i>` so every byte is kept.
 */
export function dimensionsFor(pdrf: number, extraBytes: ExtraByteDescriptor[] = [], recordLength?: number): DimensionInfo[] {
  const dims = standardDimensions(pdrf);
  const used = new Set<string>(['X', 'Y', 'Z', ...dims.map((d) => d.name)]);
  const unique = (base: string) => {
    let n = base;
    for (let i = 2; used.has(n); i++) n = `${base}_${i}`;
    used.add(n);
    return n;
  };
  let bytes = pointFormatSize(pdrf);
  for (const eb of extraBytes) {
    const { type, n } = extraByteType(eb);
    const base = sanitize(eb.name);
    const opt = eb.options ?? 0;
    for (let i = 0; i < n; i++) {
      const dim: DimensionInfo = { name: unique(n > 1 || eb.dataType === 0 ? `${base}_${i}` : base), type, extra: true };
      if (eb.description) dim.description = eb.description;
      if (eb.dataType !== 0) {
        if (eb.scale !== undefined && (eb.options === undefined || opt & 8) && eb.scale !== 0) dim.scale = eb.scale;
        if (eb.offset !== undefined && (eb.options === undefined || opt & 16)) dim.offset = eb.offset;
        if (eb.noData !== undefined && (eb.options === undefined || opt & 1)) dim.noData = eb.noData;
      }
      dims.push(dim);
      bytes += SCALAR_SIZE[type];
    }
  }
  if (recordLength !== undefined) {
    for (let i = 0; bytes < recordLength; i++, bytes++) dims.push({ name: unique(`extraByte_${i}`), type: 'u8', extra: true, description: 'undocumented extra byte' });
  }
  return dims;
}

// ---- extra bytes VLR (de)serialisation ----

const dec = new TextDecoder('latin1');
export function readCString(b: Uint8Array, off: number, len: number): string {
  let e = off;
  const end = Math.min(off + len, b.length);
  while (e < end && b[e] !== 0) e++;
  return dec.decode(b.subarray(off, e));
}
export function writeCString(b: Uint8Array, off: number, len: number, s: string): void {
  for (let i = 0; i < len; i++) b[off + i] = i < s.length ? s.charCodeAt(i) & 0xff : 0;
}

function readAny(dv: DataView, off: number, type: ScalarType): number {
  switch (type) {
    case 'u64': case 'u32': case 'u16': case 'u8': return Number(dv.getBigUint64(off, true));
    case 'i64': case 'i32': case 'i16': case 'i8': return Number(dv.getBigInt64(off, true));
    default: return dv.getFloat64(off, true);
  }
}
function writeAny(dv: DataView, off: number, type: ScalarType, v: number): void {
  switch (type) {
    case 'u64': case 'u32': case 'u16': case 'u8': dv.setBigUint64(off, BigInt(Math.max(0, Math.trunc(v))), true); break;
    case 'i64': case 'i32': case 'i16': case 'i8': dv.setBigInt64(off, BigInt(Math.trunc(v)), true); break;
    default: dv.setFloat64(off, v, true);
  }
}

/** Parse the payload of one LASF_Spec/4 VLR (192 bytes per descriptor). Throws RangeError on an unknown data type (the header reader then keeps those bytes untyped). */
export function parseExtraBytes(data: Uint8Array): ExtraByteDescriptor[] {
  const out: ExtraByteDescriptor[] = [];
  const dv = new DataView(data.buffer, data.byteOffset, data.byteLength);
  for (let q = 0; q + 192 <= data.length; q += 192) {
    const dataType = data[q + 2]!;
    const options = data[q + 3]!;
    const d: ExtraByteDescriptor = { name: readCString(data, q + 4, 32), dataType, options, description: readCString(data, q + 160, 32) };
    if (dataType === 0) { d.size = options; out.push(d); continue; }
    const { type } = extraByteType(d); // throws on unknown type
    if (options & 1) d.noData = readAny(dv, q + 40, type);
    if (options & 2) d.min = readAny(dv, q + 64, type);
    if (options & 4) d.max = readAny(dv, q + 88, type);
    if (options & 8) d.scale = dv.getFloat64(q + 112, true);
    if (options & 16) d.offset = dv.getFloat64(q + 136, true);
    d.size = extraByteSize(d);
    out.push(d);
  }
  return out;
}

export function serializeExtraBytes(list: ExtraByteDescriptor[]): Uint8Array {
  const data = new Uint8Array(192 * list.length);
  const dv = new DataView(data.buffer);
  list.forEach((d, i) => {
    const q = i * 192;
    data[q + 2] = d.dataType;
    let options = 0;
    if (d.dataType === 0) options = d.size ?? d.options ?? 0;
    else {
      const { type } = extraByteType(d);
      if (d.noData !== undefined) { options |= 1; writeAny(dv, q + 40, type, d.noData); }
      if (d.min !== undefined) { options |= 2; writeAny(dv, q + 64, type, d.min); }
      if (d.max !== undefined) { options |= 4; writeAny(dv, q + 88, type, d.max); }
      if (d.scale !== undefined) { options |= 8; for (let k = 0; k < 3; k++) dv.setFloat64(q + 112 + 8 * k, d.scale, true); }
      if (d.offset !== undefined) { options |= 16; for (let k = 0; k < 3; k++) dv.setFloat64(q + 136 + 8 * k, d.offset, true); }
    }
    data[q + 3] = options;
    writeCString(data, q + 4, 32, d.name);
    writeCString(data, q + 160, 32, d.description ?? '');
  });
  return data;
}
