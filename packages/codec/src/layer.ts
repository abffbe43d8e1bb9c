/**
 * Layer node payloads ("vpl1"): the per-point columns one attribute layer holds for one octree node.
 * Environment-neutral (Node and browsers, no Node APIs): the store compresses the bytes with brotli, as node
 * payloads, the server sends them as stored, and the viewer's workers decode them with this same module.
 *
 * Layout (little endian):
 *   magic 'VPL1' | u32 count | u32 columnCount |
 *   per column: u8 nameLen, name (UTF-8), u8 type, u32 byteOffset, u32 byteLength |
 *   zero padding | column bytes…
 * `type` uses the type codes of the node codec (0 u8, 1 i8, 2 u16, 3 i16, 4 u32, 5 i32, 8 f32, 9 f64; 64-bit integers are
 * not allowed in layers). `byteOffset` counts from the start of the payload and is a multiple of 8, so a
 * decoder can view each column in place; `byteLength` = count × the type's size. Values are raw: point i of
 * the node (in the node's stored order, the order of `decodeNode`) is element i of every column. Points
 * without a value hold the attribute's no-data value (see `noDataFor`).
 */
import type { ScalarType, TypedArray } from '@vantage/las/types';
import { allocArray, SCALAR_SIZE } from '@vantage/las/types';
import { scalarTypeOf } from './codec.ts';

export const LAYER_MAGIC = 0x314c5056; // 'VPL1'
const TYPES: ScalarType[] = ['u8', 'i8', 'u16', 'i16', 'u32', 'i32', 'u64', 'i64', 'f32', 'f64'];
const HEADER = 12;
/** Bytes a column's header entry takes besides its name: name length, type, offset, length. */
const ENTRY = 1 + 1 + 4 + 4;

export type LayerType = 'u8' | 'i8' | 'u16' | 'i16' | 'u32' | 'i32' | 'f32' | 'f64';
export const LAYER_TYPES: readonly LayerType[] = ['u8', 'i8', 'u16', 'i16', 'u32', 'i32', 'f32', 'f64'];
/** A layer column: any typed array but the 64-bit integer ones. */
export type LayerColumn = Exclude<TypedArray, BigInt64Array | BigUint64Array>;

/** No-data value of a column type: the largest unsigned value, the smallest signed one, NaN for floats. */
export function noDataFor(type: LayerType): number {
  switch (type) {
    case 'u8': return 0xff;
    case 'u16': return 0xffff;
    case 'u32': return 0xffffffff;
    case 'i8': return -0x80;
    case 'i16': return -0x8000;
    case 'i32': return -0x80000000;
    default: return NaN;
  }
}

export function layerTypeOf(a: TypedArray, name?: string): LayerType {
  const type = scalarTypeOf(a, name === undefined ? undefined : `layer column ${name}`);
  if (type === 'u64' || type === 'i64') throw new Error('64-bit integer columns cannot be stored in a layer');
  return type;
}

export function allocLayerColumn(type: LayerType, n: number): LayerColumn {
  return allocArray(type, n) as LayerColumn;
}

const align8 = (n: number) => Math.ceil(n / 8) * 8;

export function encodeLayerNode(count: number, columns: Record<string, TypedArray>): Uint8Array {
  const enc = new TextEncoder();
  const cols = Object.entries(columns).map(([name, a]) => {
    const nm = enc.encode(name);
    if (!nm.length || nm.length > 255) throw new Error(`layer column name "${name}" must be 1-255 bytes`);
    if (a.length !== count) throw new Error(`layer column ${name} has ${a.length} values for ${count} points`);
    return { nm, type: layerTypeOf(a, name), a };
  });
  let header = HEADER;
  for (const c of cols) header += ENTRY + c.nm.length;
  let p = align8(header);
  const offsets = cols.map((c) => {
    const at = p;
    p = align8(p + c.a.byteLength);
    return at;
  });
  const out = new Uint8Array(Math.max(p, header));
  const dv = new DataView(out.buffer);
  dv.setUint32(0, LAYER_MAGIC, true);
  dv.setUint32(4, count, true);
  dv.setUint32(8, cols.length, true);
  let h = HEADER;
  cols.forEach((c, i) => {
    out[h++] = c.nm.length;
    out.set(c.nm, h); h += c.nm.length;
    out[h++] = TYPES.indexOf(c.type);
    dv.setUint32(h, offsets[i], true); h += 4;
    dv.setUint32(h, c.a.byteLength, true); h += 4;
    out.set(new Uint8Array(c.a.buffer, c.a.byteOffset, c.a.byteLength), offsets[i]);
  });
  return out;
}

export interface LayerNodeColumns { count: number; attributes: Record<string, LayerColumn> }

/**
 * Decodes a vpl1 payload; throws an Error naming the column and the problem when the bytes are not one.
 * By default every column is a fresh array with a buffer of its own (safe to keep, mutate or transfer);
 * with `view`, columns are views into `buf` where their alignment allows (no copy: the browser's workers
 * transfer the one buffer), copies elsewhere.
 */
export function decodeLayerNode(buf: Uint8Array, opts: { view?: boolean } = {}): LayerNodeColumns {
  const dv = new DataView(buf.buffer, buf.byteOffset, buf.byteLength);
  if (buf.byteLength < HEADER || dv.getUint32(0, true) !== LAYER_MAGIC) throw new Error('Not a Vantage layer payload (bad magic, expected vpl1)');
  const count = dv.getUint32(4, true);
  const m = dv.getUint32(8, true);
  const dec = new TextDecoder();
  const entries: { name: string; code: number; off: number; len: number }[] = [];
  let p = HEADER;
  for (let i = 0; i < m; i++) {
    if (p >= buf.byteLength || p + ENTRY + buf[p] > buf.byteLength) throw new Error(`Corrupt vpl1 layer payload: header truncated at column ${i + 1} of ${m}`);
    const l = buf[p++];
    if (!l) throw new Error(`Corrupt vpl1 layer payload: column ${i + 1} of ${m} has an empty name`);
    const name = dec.decode(buf.subarray(p, p + l)); p += l;
    const code = buf[p++];
    entries.push({ name, code, off: dv.getUint32(p, true), len: dv.getUint32(p + 4, true) });
    p += 8;
  }
  const attributes: Record<string, LayerColumn> = {};
  for (const e of entries) {
    if (e.off < p && e.len > 0) throw new Error(`Corrupt vpl1 layer payload: column "${e.name}" starts at byte ${e.off}, inside the header (${p} bytes)`);
    attributes[e.name] = column(buf, e.name, e.code, e.off, e.len, count, !!opts.view);
  }
  return { count, attributes };
}

function column(buf: Uint8Array, name: string, code: number, off: number, len: number, count: number, view: boolean): LayerColumn {
  const type = TYPES[code];
  const bad = (why: string) => new Error(`Corrupt vpl1 layer payload: column "${name}" ${why}`);
  if (!type || type === 'u64' || type === 'i64') throw bad(`has type code ${code}, not a layer type`);
  const size = SCALAR_SIZE[type];
  if (len !== count * size) throw bad(`holds ${len} bytes, ${count} ${type} values need ${count * size}`);
  if (off + len > buf.byteLength) throw bad(`ends at byte ${off + len}, past the payload's ${buf.byteLength}`);
  if (off % size) throw bad(`starts at byte ${off}, not a multiple of its ${size}-byte values`);
  const at = buf.byteOffset + off;
  if (view && at % size === 0) return viewOf(type as LayerType, buf.buffer, at, count);
  const a = allocLayerColumn(type as LayerType, count);
  new Uint8Array(a.buffer).set(buf.subarray(off, off + len));
  return a;
}

function viewOf(type: LayerType, b: ArrayBufferLike, at: number, n: number): LayerColumn {
  switch (type) {
    case 'u8': return new Uint8Array(b, at, n);
    case 'i8': return new Int8Array(b, at, n);
    case 'u16': return new Uint16Array(b, at, n);
    case 'i16': return new Int16Array(b, at, n);
    case 'u32': return new Uint32Array(b, at, n);
    case 'i32': return new Int32Array(b, at, n);
    case 'f32': return new Float32Array(b, at, n);
    default: return new Float64Array(b, at, n);
  }
}
