import { describe, expect, it } from 'vitest';
import { allocArray, decodeRecords, dimensionsFor, encodeRecords, pointFormatSize, type ExtraByteDescriptor, type PointChunk } from '../src/index.ts';
import { sameArray } from './helpers.ts';

// deterministic PRNG
function rng(seed: number) { return () => { seed = (seed * 1664525 + 1013904223) >>> 0; return seed; }; }

const RANGES: Record<string, [number, number]> = {
  returnNumber: [0, 7], numberOfReturns: [0, 7], scanDirectionFlag: [0, 1], edgeOfFlightLine: [0, 1], synthetic: [0, 1], keyPoint: [0, 1],
  withheld: [0, 1], overlap: [0, 1], scannerChannel: [0, 3], classification: [0, 31],
};

function synth(pf: number, n: number, extra: ExtraByteDescriptor[] = []): { chunk: PointChunk; layout: { pointFormat: number; recordLength: number; dimensions: ReturnType<typeof dimensionsFor> } } {
  const dims = dimensionsFor(pf, extra);
  const recordLength = pointFormatSize(pf) + dims.filter((d) => d.extra).reduce((s, d) => s + ({ u8: 1, i8: 1, u16: 2, i16: 2, u32: 4, i32: 4, u64: 8, i64: 8, f32: 4, f64: 8 })[d.type], 0);
  const r = rng(pf * 7919 + 1);
  const X = Int32Array.from({ length: n }, () => r() | 0), Y = Int32Array.from({ length: n }, () => r() | 0), Z = Int32Array.from({ length: n }, () => r() | 0);
  const attributes: PointChunk['attributes'] = {};
  for (const d of dims) {
    const a = allocArray(d.type, n);
    for (let i = 0; i < n; i++) {
      let [lo, hi] = RANGES[d.name] ?? [0, 0];
      if (pf >= 6 && (d.name === 'returnNumber' || d.name === 'numberOfReturns')) hi = 15;
      if (pf >= 6 && d.name === 'classification') hi = 255;
      const v = r();
      if (d.name === 'overlap' && pf < 6) (a as Uint8Array)[i] = 0;
      else if (RANGES[d.name]) (a as Uint8Array)[i] = lo + (v % (hi - lo + 1));
      else if (d.name === 'scanAngle') (a as Int16Array)[i] = pf < 6 ? (v % 181) - 90 : (v % 30001) - 15000;
      else switch (d.type) {
        case 'u64': (a as BigUint64Array)[i] = (BigInt(v) << 32n) | BigInt(r()); break;
        case 'i64': (a as BigInt64Array)[i] = BigInt.asIntN(64, (BigInt(v) << 32n) | BigInt(r())); break;
        case 'f32': (a as Float32Array)[i] = (v / 1e5) - 20000; break;
        case 'f64': (a as Float64Array)[i] = v * 1e-3 + 1e9; break;
        default: (a as Uint32Array)[i] = v; // wraps to the type's width
      }
    }
    attributes[d.name] = a;
  }
  return { chunk: { count: n, X, Y, Z, attributes }, layout: { pointFormat: pf, recordLength, dimensions: dims } };
}

const ALL_EB: ExtraByteDescriptor[] = [
  { name: 'u8', dataType: 1 }, { name: 'i8', dataType: 2 }, { name: 'u16', dataType: 3, scale: 0.01, offset: 5 }, { name: 'i16', dataType: 4 },
  { name: 'u32', dataType: 5, noData: 0 }, { name: 'i32', dataType: 6 }, { name: 'u64', dataType: 7 }, { name: 'i64', dataType: 8 },
  { name: 'f32', dataType: 9 }, { name: 'f64', dataType: 10 }, { name: 'raw', dataType: 0, size: 3 }, { name: 'intensity', dataType: 1 }, { name: 'vec', dataType: 23 },
];

describe('encode/decode round trip', () => {
  for (let pf = 0; pf <= 10; pf++) {
    it(`PDRF ${pf}`, () => {
      const { chunk, layout } = synth(pf, 1000);
      expect(layout.recordLength).toBe(pointFormatSize(pf));
      const bytes = encodeRecords(layout, chunk);
      expect(bytes.length).toBe(1000 * layout.recordLength);
      const back = decodeRecords(layout, bytes, 1000);
      expect(sameArray(back.X, chunk.X) && sameArray(back.Y, chunk.Y) && sameArray(back.Z, chunk.Z)).toBe(true);
      expect(Object.keys(back.attributes)).toEqual(layout.dimensions.map((d) => d.name));
      for (const k of Object.keys(chunk.attributes)) expect(sameArray(back.attributes[k]!, chunk.attributes[k]!), k).toBe(true);
      // bytes → chunk → bytes is byte-exact for arbitrary record bytes
      const r = rng(pf);
      const raw = Uint8Array.from({ length: 500 * layout.recordLength }, () => r() & 0xff);
      expect(Buffer.from(encodeRecords(layout, decodeRecords(layout, raw, 500))).equals(Buffer.from(raw))).toBe(true);
    });
  }
  it('PDRF 8 and 3 with every extra-bytes type (incl. untyped, name clash, deprecated 3-vector)', () => {
    for (const pf of [3, 8]) {
      const { chunk, layout } = synth(pf, 300, ALL_EB);
      const names = layout.dimensions.filter((d) => d.extra).map((d) => d.name);
      expect(names).toEqual(['u8', 'i8', 'u16', 'i16', 'u32', 'i32', 'u64', 'i64', 'f32', 'f64', 'raw_0', 'raw_1', 'raw_2', 'intensity_2', 'vec_0', 'vec_1', 'vec_2']);
      expect(new Set(layout.dimensions.map((d) => d.name)).size).toBe(layout.dimensions.length);
      const u16 = layout.dimensions.find((d) => d.name === 'u16')!;
      expect([u16.scale, u16.offset, u16.type]).toEqual([0.01, 5, 'u16']);
      const back = decodeRecords(layout, encodeRecords(layout, chunk), 300);
      for (const k of Object.keys(chunk.attributes)) expect(sameArray(back.attributes[k]!, chunk.attributes[k]!), k).toBe(true);
      const r = rng(99);
      const raw = Uint8Array.from({ length: 300 * layout.recordLength }, () => r() & 0xff);
      expect(Buffer.from(encodeRecords(layout, decodeRecords(layout, raw, 300))).equals(Buffer.from(raw))).toBe(true);
    }
  });
  it('missing attributes encode as 0; trailing undocumented bytes become u8 dims', () => {
    const layout = { pointFormat: 1, recordLength: 30, dimensions: dimensionsFor(1, [], 30) };
    expect(layout.dimensions.slice(-2).map((d) => d.name)).toEqual(['extraByte_0', 'extraByte_1']);
    const bytes = encodeRecords(layout, { count: 2, X: Int32Array.of(1, 2), Y: Int32Array.of(3, 4), Z: Int32Array.of(5, 6), attributes: {} });
    const c = decodeRecords(layout, bytes, 2);
    expect(Array.from(c.Z)).toEqual([5, 6]);
    expect(Array.from(c.attributes.intensity as Uint16Array)).toEqual([0, 0]);
  });
  it('decode is not pathologically slow (> 0.5 M points/s for PDRF 7 even on a loaded CI box; ~8-15 M/s idle)', () => {
    const { chunk, layout } = synth(7, 200_000);
    const bytes = encodeRecords(layout, chunk);
    decodeRecords(layout, bytes, 200_000);
    const t = performance.now();
    for (let k = 0; k < 5; k++) decodeRecords(layout, bytes, 200_000);
    const rate = 1e6 / ((performance.now() - t) / 1000);
    expect(rate).toBeGreaterThan(5e5);
  });
});
