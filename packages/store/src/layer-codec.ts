/**
 * Layer node payloads ("vpl1"): the per-point columns one attribute layer holds for one octree node.
 * Environment-neutral (no Node APIs); the store compresses the bytes with brotli, as node payloads.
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

export const LAYER_MAGIC = 0x314c5056; // 'VPL1'
export const LAYER_NAME_RE = /^[a-z][a-z0-9_-]{0,63}$/;
const TYPES: ScalarType[] = ['u8', 'i8', 'u16', 'i16', 'u32', 'i32', 'u64', 'i64', 'f32', 'f64'];

export type LayerType = 'u8' | 'i8' | 'u16' | 'i16' | 'u32' | 'i32' | 'f32' | 'f64';
export const LAYER_TYPES: readonly LayerType[] = ['u8', 'i8', 'u16', 'i16', 'u32', 'i32', 'f32', 'f64'];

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

export function layerTypeOf(a: TypedArray): LayerType {
  if (a instanceof Uint8Array) return 'u8';
  if (a instanceof Int8Array) return 'i8';
  if (a instanceof Uint16Array) return 'u16';
  if (a instanceof Int16Array) return 'i16';
  if (a instanceof Uint32Array) return 'u32';
  if (a instanceof Int32Array) return 'i32';
  if (a instanceof Float32Array) return 'f32';
  if (a instanceof Float64Array) return 'f64';
  throw new Error('64-bit integer columns cannot be stored in a layer');
}

export function allocLayerColumn(type: LayerType, n: number): Exclude<TypedArray, BigInt64Array | BigUint64Array> {
  return allocArray(type, n) as Exclude<TypedArray, BigInt64Array | BigUint64Array>;
}

export function encodeLayerNode(count: number, columns: Record<string, TypedArray>): Uint8Array {
  const enc = new TextEncoder();
  const cols = Object.entries(columns).map(([name, a]) => {
    const nm = enc.encode(name);
    if (!nm.length || nm.length > 255) throw new Error(`layer column name "${name}" must be 1-255 bytes`);
    if (a.length !== count) throw new Error(`layer column ${name} has ${a.length} values for ${count} points`);
    return { nm, type: layerTypeOf(a), a };
  });
  let header = 12;
  for (const c of cols) header += 1 + c.nm.length + 1 + 4 + 4;
  let p = Math.ceil(header / 8) * 8;
  const offsets = cols.map((c) => {
    const at = p;
    p = Math.ceil((p + c.a.byteLength) / 8) * 8;
    return at;
  });
  const out = new Uint8Array(Math.max(p, header));
  const dv = new DataView(out.buffer);
  dv.setUint32(0, LAYER_MAGIC, true);
  dv.setUint32(4, count, true);
  dv.setUint32(8, cols.length, true);
  let h = 12;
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

export function decodeLayerNode(buf: Uint8Array): { count: number; attributes: Record<string, TypedArray> } {
  const dv = new DataView(buf.buffer, buf.byteOffset, buf.byteLength);
  if (buf.byteLength < 12 || dv.getUint32(0, true) !== LAYER_MAGIC) throw new Error('Not a Vantage layer payload (bad magic)');
  const count = dv.getUint32(4, true);
  const m = dv.getUint32(8, true);
  const dec = new TextDecoder();
  const attributes: Record<string, TypedArray> = {};
  let p = 12;
  for (let i = 0; i < m; i++) {
    if (p >= buf.byteLength) throw new Error('Corrupt layer payload: header truncated');
    const l = buf[p++];
    const name = dec.decode(buf.subarray(p, p + l)); p += l;
    const type = TYPES[buf[p++]];
    const off = dv.getUint32(p, true); p += 4;
    const len = dv.getUint32(p, true); p += 4;
    if (!type || type === 'u64' || type === 'i64' || len !== count * SCALAR_SIZE[type] || off + len > buf.byteLength) {
      throw new Error(`Corrupt layer payload: column ${name}`);
    }
    const a = allocArray(type, count);
    new Uint8Array(a.buffer).set(buf.subarray(off, off + len));
    attributes[name] = a;
  }
  return { count, attributes };
}
