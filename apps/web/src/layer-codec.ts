/**
 * Decoder of layer node payloads (vpl1, docs/api.md): the per-point columns of one attribute layer for one
 * node. Columns start at 8-byte aligned offsets, so they are viewed in place (no copy) when the buffer is.
 */
const MAGIC = 0x314c5056; // 'VPL1'
type Ctor = { new (b: ArrayBufferLike, o: number, n: number): ArrayLike<number> & ArrayBufferView; BYTES_PER_ELEMENT: number };
const TYPES: (Ctor | null)[] = [Uint8Array, Int8Array, Uint16Array, Int16Array, Uint32Array, Int32Array, null, null, Float32Array, Float64Array];

export interface LayerColumns { count: number; columns: Record<string, ArrayLike<number> & ArrayBufferView> }

export function decodeLayer(buf: ArrayBuffer): LayerColumns {
  const dv = new DataView(buf);
  if (buf.byteLength < 12 || dv.getUint32(0, true) !== MAGIC) throw new Error('not a vpl1 layer payload');
  const count = dv.getUint32(4, true), m = dv.getUint32(8, true);
  const bytes = new Uint8Array(buf);
  const dec = new TextDecoder();
  const columns: LayerColumns['columns'] = {};
  let p = 12;
  for (let i = 0; i < m; i++) {
    const l = bytes[p++];
    const name = dec.decode(bytes.subarray(p, p + l)); p += l;
    const T = TYPES[bytes[p++]];
    const off = dv.getUint32(p, true), len = dv.getUint32(p + 4, true); p += 8;
    if (!T || len !== count * T.BYTES_PER_ELEMENT || off + len > buf.byteLength || off % T.BYTES_PER_ELEMENT) throw new Error(`corrupt vpl1 column ${name}`);
    columns[name] = new T(buf, off, count);
  }
  return { count, columns };
}
