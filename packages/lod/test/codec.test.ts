import { describe, expect, it } from 'vitest';
import { decodeNode, encodeNode } from '../src/codec.ts';
import { buildTree } from '../src/build.ts';

function rng(seed: number): () => number {
  let s = seed >>> 0;
  return () => {
    s = (s + 0x6d2b79f5) >>> 0;
    let t = s;
    t = Math.imul(t ^ (t >>> 15), t | 1);
    t ^= t + Math.imul(t ^ (t >>> 7), t | 61);
    return ((t ^ (t >>> 14)) >>> 0) / 4294967296;
  };
}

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

describe('octree builder', () => {
  it('puts every point in exactly one node, inside the node cube, with subsampled inner nodes', () => {
    const n = 200_000;
    const r = rng(3);
    const bits = 16;
    const x = new Int32Array(n), y = new Int32Array(n), z = new Int32Array(n);
    for (let i = 0; i < n; i++) {
      x[i] = Math.floor(r() * 2 ** bits); y[i] = Math.floor(r() * 2 ** bits);
      z[i] = Math.floor(2 ** 12 + Math.sin(x[i] / 5000) * 1000 + r() * 50); // a surface
    }
    const nodes = buildTree({ x, y, z, count: n, rootKey: 'r', rootLevel: 0, sideBits: bits, gridSize: 64, shouldSplit: (_k, c) => c > 10_000 });
    const seen = new Uint8Array(n);
    let outside = 0;
    for (const node of nodes) {
      const side = 2 ** node.sideBits;
      let ox = 0, oy = 0, oz = 0;
      for (let i = 1; i < node.key.length; i++) {
        const d = Number(node.key[i]); const s = 2 ** (bits - i);
        if (d & 4) ox += s; if (d & 2) oy += s; if (d & 1) oz += s;
      }
      for (const p of node.points) {
        seen[p]++;
        if (!(x[p] >= ox && x[p] < ox + side && y[p] >= oy && y[p] < oy + side && z[p] >= oz && z[p] < oz + side)) outside++;
      }
      if (!node.leaf) expect(node.points.length).toBeLessThanOrEqual(64 * 64 * 64);
      else expect(node.points.length).toBeLessThanOrEqual(10_000);
    }
    expect(outside).toBe(0);
    expect(seen.every((v) => v === 1)).toBe(true);
    const root = nodes.find((nd) => nd.key === 'r')!;
    // The root subsample covers the whole extent: every quarter of the area has points.
    const quads = new Set([...root.points].map((p) => (x[p] >> (bits - 1)) * 2 + (y[p] >> (bits - 1))));
    expect(quads.size).toBe(4);
    expect(root.points.length).toBeGreaterThan(1000);
  });
});
