/**
 * The vpl1 layer format: one encoder (the store's writers, in Node) and one decoder (the store, the server's
 * tests and the viewer's workers), so what Node writes is what the browser reads.
 */
import zlib from 'node:zlib';
import { describe, expect, it } from 'vitest';
import { LAYER_TYPES, decodeLayerNode, encodeLayerNode, noDataFor, type LayerColumn } from '../src/index.ts';
import { rng } from '../../../tests/random.ts';

/** One column of every layer type, extremes and no-data values included. */
function everyType(n: number): Record<string, LayerColumn> {
  const r = rng(11);
  const cols: Record<string, LayerColumn> = {
    u8: new Uint8Array(n), i8: new Int8Array(n), u16: new Uint16Array(n), i16: new Int16Array(n),
    u32: new Uint32Array(n), i32: new Int32Array(n), f32: new Float32Array(n), 'höhe über grund': new Float64Array(n),
  };
  const range = [0xff, 0x100, 0xffff, 0x10000, 0xffffffff, 2 ** 32];
  Object.values(cols).forEach((a, k) => {
    for (let i = 0; i < n; i++) a[i] = k < 6 ? Math.floor(r() * range[k]) - (k % 2 ? range[k] / 2 : 0) : (r() - 0.5) * 1e6;
    const t = LAYER_TYPES[k];
    a[0] = noDataFor(t);
    if (t !== 'f32' && t !== 'f64') { a[1] = k % 2 ? -noDataFor(t) - 1 : 0; }
    else { a[1] = -0; a[2] = t === 'f32' ? 3.4e38 : 1.7e308; }
  });
  return cols;
}

const bytesOf = (a: ArrayBufferView) => new Uint8Array(a.buffer, a.byteOffset, a.byteLength);

describe('vpl1 layer payloads', () => {
  it('what Node encodes (and brotli carries) decodes bit-exact, copied or viewed in place', () => {
    const n = 1001; // odd: columns end off the 8-byte grid, so padding is exercised
    const cols = everyType(n);
    const raw = encodeLayerNode(n, cols);
    // As served: the stored brotli bytes, decompressed (by the browser) into a fresh buffer.
    const served = new Uint8Array(zlib.brotliDecompressSync(zlib.brotliCompressSync(raw)));
    for (const view of [false, true]) {
      const d = decodeLayerNode(served, { view });
      expect(d.count).toBe(n);
      expect(Object.keys(d.attributes)).toEqual(Object.keys(cols));
      for (const [k, v] of Object.entries(cols)) {
        expect(d.attributes[k].constructor).toBe(v.constructor);
        expect(bytesOf(d.attributes[k])).toEqual(bytesOf(v)); // bit-exact: -0, NaN, extremes
        // In place: the payload's own buffer (the worker transfers it once); copies each have their own.
        if (view) expect(d.attributes[k].buffer).toBe(served.buffer);
        else expect(d.attributes[k].byteLength).toBe(d.attributes[k].buffer.byteLength);
      }
    }
    // Unaligned input (a view into a bigger buffer at an odd offset) decodes too, by copying.
    const shifted = new Uint8Array(raw.length + 3); shifted.set(raw, 3);
    const d = decodeLayerNode(shifted.subarray(3), { view: true });
    for (const [k, v] of Object.entries(cols)) expect(bytesOf(d.attributes[k])).toEqual(bytesOf(v));
  });

  it('an empty node and a layer without columns round-trip', () => {
    expect(decodeLayerNode(encodeLayerNode(0, { a: new Float32Array(0) }))).toEqual({ count: 0, attributes: { a: new Float32Array(0) } });
    expect(decodeLayerNode(encodeLayerNode(7, {}))).toEqual({ count: 7, attributes: {} });
  });

  it('the encoder refuses what the format cannot hold', () => {
    expect(() => encodeLayerNode(2, { x: new BigInt64Array(2) })).toThrow(/64-bit/);
    expect(() => encodeLayerNode(2, { x: new BigUint64Array(2) })).toThrow(/64-bit/);
    expect(() => encodeLayerNode(2, { x: new Uint8ClampedArray(2) as unknown as Uint8Array })).toThrow(/column x .*Uint8ClampedArray/);
    expect(() => encodeLayerNode(3, { x: new Float32Array(2) })).toThrow(/layer column x has 2 values for 3 points/);
    expect(() => encodeLayerNode(1, { '': new Uint8Array(1) })).toThrow(/1-255 bytes/);
    expect(() => encodeLayerNode(1, { ['x'.repeat(256)]: new Uint8Array(1) })).toThrow(/1-255 bytes/);
  });

  it('rejects corrupt payloads with an error naming the column and the problem', () => {
    const good = encodeLayerNode(4, { height: Float32Array.from([1, 2, 3, 4]), cls: Uint8Array.from([1, 2, 3, 4]) });
    // header: 12 bytes, then "height": len(1) name(6) type(1) offset(4) length(4) at 12..27
    const type = 12 + 1 + 6, off = type + 1, len = off + 4;
    const patched = (at: number, write: (dv: DataView) => void) => {
      const b = good.slice(); write(new DataView(b.buffer, at)); return b;
    };
    const cases: [Uint8Array, RegExp][] = [
      [new Uint8Array(3), /bad magic/],
      [zlib.brotliCompressSync(good), /bad magic/], // still compressed
      [good.slice(0, 20), /header truncated at column 1 of 2/],
      [patched(8, (dv) => dv.setUint32(0, 3, true)), /column 3 of 3 has an empty name/], // the padding read as a header
      [good.slice(0, 29), /header truncated at column 2 of 2/],
      [patched(off, (dv) => dv.setUint32(0, 8, true)), /column "height" starts at byte 8, inside the header \(41 bytes\)/],
      [patched(type, (dv) => dv.setUint8(0, 6)), /column "height" has type code 6, not a layer type/],
      [patched(type, (dv) => dv.setUint8(0, 42)), /column "height" has type code 42/],
      [patched(len, (dv) => dv.setUint32(0, 12, true)), /column "height" holds 12 bytes, 4 f32 values need 16/],
      [patched(4, (dv) => dv.setUint32(0, 5, true)), /column "height" holds 16 bytes, 5 f32 values need 20/],
      [patched(off, (dv) => dv.setUint32(0, good.length - 8, true)), /column "height" ends at byte \d+, past the payload's \d+/],
      [patched(off, (dv) => dv.setUint32(0, 0xfffffff0, true)), /column "height" ends at byte/],
      [patched(off, (dv) => dv.setUint32(0, 42, true)), /column "height" starts at byte 42, not a multiple of its 4-byte values/],
      [good.slice(0, good.length - 5), /column "cls" ends at byte 68, past the payload.s 67/],
    ];
    for (const [bytes, msg] of cases) {
      for (const view of [false, true]) expect(() => decodeLayerNode(bytes, { view }), String(msg)).toThrow(msg);
    }
  });
});
