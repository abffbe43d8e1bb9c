import { describe, expect, it } from 'vitest';
import { decodeNode, encodeNode } from '../src/codec.ts';
import { rng } from '../../../tests/random.ts';


describe('node codec', () => {
  it('round-trips every column type exactly, including extreme values', () => {
    const n = 5000;
    const r = rng(7);
    const X = new Int32Array(n), Y = new Int32Array(n), Z = new Int32Array(n);
    const gps = new Float64Array(n), u64 = new BigUint64Array(n), i8 = new Int8Array(n), u16 = new Uint16Array(n);
    const f32 = new Float32Array(n), i16 = new Int16Array(n), u32 = new Uint32Array(n);
    for (let i = 0; i < n; i++) {
      X[i] = i % 97 === 0 ? -(2 ** 31) : i % 89 === 0 ? 2 ** 31 - 1 : Math.floor(r() * 2e6) - 1e6;
      Y[i] = Math.floor(r() * 1e5); Z[i] = Math.floor(r() * 100) - 50;
      gps[i] = i % 50 === 0 ? -1.5e300 : 3.2e8 + i * 1e-5 + (i % 3 === 0 ? NaN : 0);
      u64[i] = BigInt(Math.floor(r() * 2 ** 52)) * 4099n;
      i8[i] = Math.floor(r() * 256) - 128; u16[i] = i % 2 ? 65535 : 0; f32[i] = r() * 1e6; i16[i] = -32768 + (i % 3) * 32767;
      u32[i] = i % 5 === 0 ? 2 ** 32 - 1 : i;
    }
    const attributes = { gpsTime: gps, waveformOffset: u64, userData: i8, pointSourceId: u16, returnPointLocation: f32, scanAngle: i16, extra_u32: u32 };
    const dec = decodeNode(encodeNode({ count: n, X, Y, Z, attributes }));
    expect(dec.count).toBe(n);
    expect(dec.X).toEqual(X); expect(dec.Y).toEqual(Y); expect(dec.Z).toEqual(Z);
    for (const [k, v] of Object.entries(attributes)) {
      expect(new Uint8Array(dec.attributes[k].buffer)).toEqual(new Uint8Array(v.buffer)); // bit-exact (NaN too)
      expect(dec.attributes[k].constructor).toBe(v.constructor);
    }
  });

  it('refuses a column whose array is not one of the point column types, naming it (not stored as f64 garbage)', () => {
    const n = 4, X = new Int32Array(n), Y = new Int32Array(n), Z = new Int32Array(n);
    const odd = new Uint8ClampedArray(n) as unknown as Uint8Array; // e.g. canvas pixels: no scalar type of its own
    expect(() => encodeNode({ count: n, X, Y, Z, attributes: { shade: odd } })).toThrow(/column shade .*Uint8ClampedArray/);
  });

  it('rejects corrupt payloads with a clear error', () => {
    expect(() => decodeNode(new Uint8Array([1, 2, 3]))).toThrow(/bad magic/);
    const ok = encodeNode({ count: 10, X: new Int32Array(10), Y: new Int32Array(10), Z: new Int32Array(10), attributes: {} });
    expect(() => decodeNode(ok.subarray(0, ok.length - 5))).toThrow(/truncated/);
  });

  it('stores a constant column or byte plane once, bit-exact (NaN payloads, 64-bit values)', () => {
    const n = 4000;
    const r = rng(3);
    const nan = new Float64Array(new BigUint64Array([0x7ff8dead0000beefn]).buffer)[0];
    const attributes = {
      gpsTime: new Float64Array(n).fill(nan),
      userData: new Uint8Array(n).fill(7),
      pointSourceId: new Uint16Array(n).fill(0xbeef),
      waveformOffset: new BigUint64Array(n).fill(0x0123456789abcdefn),
      red: Uint16Array.from({ length: n }, () => Math.floor(r() * 256) << 8), // low plane all zero
    };
    const X = Int32Array.from({ length: n }, () => 0x1100 + Math.floor(r() * 256)); // only the low plane varies
    const payload = encodeNode({ count: n, X, Y: new Int32Array(n).fill(-1), Z: new Int32Array(n), attributes });
    // Only the varying planes cost n bytes each: X's low byte, red's high byte (plus header and one byte per constant plane).
    expect(payload.length).toBeLessThan(2 * n + 400);
    const dec = decodeNode(payload);
    expect(dec.X).toEqual(X);
    expect(dec.Y).toEqual(new Int32Array(n).fill(-1));
    for (const [k, v] of Object.entries(attributes)) {
      expect(new Uint8Array(dec.attributes[k].buffer)).toEqual(new Uint8Array(v.buffer));
      expect(dec.attributes[k].constructor).toBe(v.constructor);
    }
  });

  it('codes colour channels against green when they move together, and decodes them exactly', () => {
    const n = 6000;
    const r = rng(11);
    const green = new Uint16Array(n), red = new Uint16Array(n), blue = new Uint16Array(n), nir = new Uint16Array(n);
    for (let i = 0; i < n; i++) {
      const g = Math.floor(r() * 60000);
      green[i] = g; red[i] = g + Math.floor(r() * 9) - 4; blue[i] = (g * 1.01 + 3) & 0xffff; nir[i] = Math.floor(r() * 65536);
    }
    const attributes = { red, green, blue, nir };
    const payload = encodeNode({ count: n, X: new Int32Array(n), Y: new Int32Array(n), Z: new Int32Array(n), attributes });
    const refs = columnRefs(payload);
    expect(refs.red).toBe('green');
    expect(refs.blue).toBe('green');
    expect(refs.nir).toBeUndefined(); // unrelated to green: stored as it is
    expect(refs.green).toBeUndefined();
    const dec = decodeNode(payload);
    for (const [k, v] of Object.entries(attributes)) expect(dec.attributes[k]).toEqual(v);
    // Only some columns: positions always, a referring column with the one it refers to decoded (not returned).
    const some = decodeNode(payload, new Set(['red', 'nir']));
    expect(Object.keys(some.attributes).sort()).toEqual(['nir', 'red']);
    expect(some.attributes.red).toEqual(red);
    expect(some.attributes.nir).toEqual(nir);
    expect(some.X).toEqual(new Int32Array(n));
    expect(Object.keys(decodeNode(payload, new Set()).attributes)).toEqual([]);
    expect(() => decodeNode(payload.subarray(0, payload.length - 3), new Set(['green']))).toThrow(/truncated/);
  });

  it('still decodes vpc1 payloads of older stores', () => {
    // 'VPC1', 3 points, X/Y/Z raw i32 and intensity delta-coded u16 (values 10, 12, 9: zigzag deltas 20, 4, 5).
    const cols: [string, number, number, number[]][] = [['X', 5, 0, [1, 2, 3]], ['Y', 5, 0, [-1, 0, 1]], ['Z', 5, 0, [7, 7, 7]], ['intensity', 2, 1, [20, 4, 5]]];
    const bytes: number[] = [0x56, 0x50, 0x43, 0x31, 3, 0, 0, 0, cols.length, 0, 0, 0];
    const body: number[] = [];
    for (const [name, type, transform, values] of cols) {
      const size = type === 5 ? 4 : 2;
      bytes.push(name.length, ...Array.from(name, (c) => c.charCodeAt(0)), type, transform, 3 * size, 0, 0, 0);
      const le = values.map((v) => Array.from({ length: size }, (_, b) => (v >> (8 * b)) & 255));
      for (let b = 0; b < size; b++) for (const v of le) body.push(v[b]); // byte planes
    }
    const dec = decodeNode(new Uint8Array([...bytes, ...body]));
    expect(Array.from(dec.X)).toEqual([1, 2, 3]);
    expect(Array.from(dec.Y)).toEqual([-1, 0, 1]);
    expect(Array.from(dec.Z)).toEqual([7, 7, 7]);
    expect(Array.from(dec.attributes.intensity)).toEqual([10, 12, 9]);
  });

  it('rejects a column that refers to a missing or chained reference, or claims planes it does not have', () => {
    const n = 50;
    const red = Uint16Array.from({ length: n }, (_, i) => i * 100 + 1), green = Uint16Array.from({ length: n }, (_, i) => i * 100);
    const ok = encodeNode({ count: n, X: new Int32Array(n), Y: new Int32Array(n), Z: new Int32Array(n), attributes: { red, green } });
    const at = headerField(ok, 'red');
    expect(ok[at.ref]).not.toBe(0xff);
    const selfRef = ok.slice(); selfRef[at.ref] = at.index; // refers to itself: a chain
    expect(() => decodeNode(selfRef)).toThrow(/refers to/);
    const missing = ok.slice(); missing[at.ref] = 99;
    expect(() => decodeNode(missing)).toThrow(/column red/);
    const planes = ok.slice(); planes[at.ref + 1] = 0xf0; // planes beyond a u16's two
    expect(() => decodeNode(planes)).toThrow(/column red/);
    const transform = ok.slice(); transform[at.ref - 1] = 2; // 64-bit deltas on a u16
    expect(() => decodeNode(transform)).toThrow(/column red/);
  });
});

/** Offsets of a vpc2 column's header fields. */
function headerField(buf: Uint8Array, column: string): { index: number; ref: number } {
  const dv = new DataView(buf.buffer, buf.byteOffset);
  const m = dv.getUint32(8, true);
  let p = 12;
  for (let i = 0; i < m; i++) {
    const l = buf[p++];
    const name = new TextDecoder().decode(buf.subarray(p, p + l));
    p += l + 2; // name, type, transform
    if (name === column) return { index: i, ref: p };
    p += 2 + 4; // ref, planes, byteLength
  }
  throw new Error(`no column ${column}`);
}

/** Each coded-against-another column of a vpc2 payload, with the column it refers to. */
function columnRefs(buf: Uint8Array): Record<string, string> {
  const dv = new DataView(buf.buffer, buf.byteOffset);
  const m = dv.getUint32(8, true);
  const names: string[] = [], refs: number[] = [];
  let p = 12;
  for (let i = 0; i < m; i++) {
    const l = buf[p++];
    names.push(new TextDecoder().decode(buf.subarray(p, p + l)));
    p += l + 2;
    refs.push(buf[p]);
    p += 2 + 4;
  }
  const out: Record<string, string> = {};
  refs.forEach((r, i) => { if (r !== 0xff) out[names[i]] = names[r]; });
  return out;
}
