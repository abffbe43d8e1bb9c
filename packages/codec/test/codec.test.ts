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

  it('rejects corrupt payloads with a clear error', () => {
    expect(() => decodeNode(new Uint8Array([1, 2, 3]))).toThrow(/bad magic/);
    const ok = encodeNode({ count: 10, X: new Int32Array(10), Y: new Int32Array(10), Z: new Int32Array(10), attributes: {} });
    expect(() => decodeNode(ok.subarray(0, ok.length - 5))).toThrow(/truncated/);
  });
});
