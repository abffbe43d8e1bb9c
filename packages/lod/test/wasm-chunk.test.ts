import { describe, expect, it } from 'vitest';
import { decodeRecords, standardDimensions, type DimensionInfo, type RecordLayout } from '@vantage/las';
import { buildTree } from '../src/build.ts';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { mergeRoots, processChunk, type ChunkBuilder } from '../src/chunk.ts';
import type { DatasetLayout } from '../src/layout.ts';
import { updateRanges } from '../src/ranges.ts';
import { pickRecords } from '../src/records.ts';
import type { ChunkResult } from '../src/tasks.ts';
import { TsChunk, relativeCoords } from '../src/ts-chunk.ts';
import { WasmChunk, lodKernel } from '../src/wasm-chunk.ts';
import { encodeNodePlanes } from '@vantage/codec';
import { rng } from '../../../tests/random.ts';

// The WASM octree and column gather must reproduce the TypeScript path exactly: same nodes in the same
// order, same columns, same ranges (ingest results do not depend on which path built them).

function layoutOf(pointFormat: number, base: number, extra: DimensionInfo[], extraBytes: number): RecordLayout {
  return { pointFormat, recordLength: base + extraBytes, dimensions: [...standardDimensions(pointFormat), ...extra] };
}

/** Records: a surface of points in scan-line order; attributes random, constant or slowly changing. */
function records(layout: RecordLayout, n: number, bits: number, seed: number): Uint8Array {
  const r = rng(seed);
  const rl = layout.recordLength;
  const out = new Uint8Array(n * rl);
  const dv = new DataView(out.buffer);
  for (let i = 0; i < n; i++) {
    // Byte 12 + b: random for b % 3 = 0, constant for b % 3 = 1, a slow ramp otherwise (constant high planes).
    for (let b = 12; b < rl; b++) out[i * rl + b] = b % 3 === 0 ? Math.floor(r() * 256) : b % 3 === 1 ? 0x5a : (i >> 10) & 3;
    const t = i / n;
    dv.setInt32(i * rl, 1000 + Math.floor((t * 37 % 1) * 2 ** bits), true); // scan lines
    dv.setInt32(i * rl + 4, -500 + Math.floor(t * 2 ** bits), true);
    dv.setInt32(i * rl + 8, 7 + Math.floor(2 ** (bits - 2) + Math.sin(i / 900) * 2 ** (bits - 3) + r() * 4), true);
  }
  // Repeats, so that grid cells see equal distances (ties must break the same way).
  for (let i = 0; i + 1 < n; i += 97) out.copyWithin((i + 1) * rl, i * rl, i * rl + 12);
  return out;
}

const layouts: [string, RecordLayout][] = [
  ['PDRF 1 (bit fields, i8 scan angle)', layoutOf(1, 28, [], 0)],
  ['PDRF 8 + extra bytes of every width', layoutOf(8, 38, [
    { name: 'u8x', type: 'u8', extra: true }, { name: 'i16x', type: 'i16', extra: true }, { name: 'f32x', type: 'f32', extra: true },
    { name: 'u64x', type: 'u64', extra: true }, { name: 'f64x', type: 'f64', extra: true }, { name: 'i32x', type: 'i32', extra: true },
  ], 1 + 2 + 4 + 8 + 8 + 4)],
];

describe('lod.wasm chunk building', () => {
  for (const [name, layout] of layouts) {
    it(`builds the same octree and columns as the TypeScript path: ${name}`, async () => {
      const n = 150_000, bits = 15;
      const rec = records(layout, n, bits, 11);
      const origin = [1000, -500, 7];
      const w = new WasmChunk(await lodKernel(), layout);
      try {
        w.records(n).set(rec);
        for (const [gridSize, maxLeaf, maxDepth] of [[64, 8_000, 2 ** 31], [128, 20_000, 2 ** 31], [16, -1, 1], [32, -1, 0]]) {
          const got = w.buildTree(n, origin, { rootKey: 'r4', rootLevel: 1, sideBits: bits, gridSize, maxLeaf, maxDepth });
          const want = buildTree({
            ...relativeCoords(rec, n, layout.recordLength, origin), count: n, rootKey: 'r4', rootLevel: 1, sideBits: bits, gridSize,
            shouldSplit: (k, c) => k.length - 2 < maxDepth && c > maxLeaf,
          });
          expect(got.map((b) => [b.key, b.level, b.sideBits, b.childMask, b.leaf, b.points.length])).toEqual(
            want.map((b) => [b.key, b.level, b.sideBits, b.childMask, b.leaf, b.points.length]));
          for (let i = 0; i < got.length; i++) expect(Buffer.from(got[i].points.buffer).equals(Buffer.from(want[i].points.buffer))).toBe(true);
          if (maxDepth > 1) expect(got.length).toBeGreaterThan(9);
        }

        const nodes = w.buildTree(n, origin, { rootKey: 'r', rootLevel: 0, sideBits: bits, gridSize: 64, maxLeaf: 8_000, maxDepth: 2 ** 31 });
        w.reserve(Math.max(...nodes.map((b) => b.points.length)));
        for (const b of nodes) {
          const got = w.columns(b.points);
          const want = decodeRecords(layout, pickRecords(rec, layout.recordLength, b.points), b.points.length);
          const ranges: Record<string, [number, number]> = {};
          updateRanges(ranges, want.attributes);
          for (const [k, a] of [['X', want.X], ['Y', want.Y], ['Z', want.Z]] as const) {
            expect(Array.from((got as Record<string, unknown>)[k] as Int32Array)).toEqual(Array.from(a));
            expect(got.ranges[k]).toEqual([Math.min(...a), Math.max(...a)]);
          }
          expect(Object.keys(got.attributes)).toEqual(Object.keys(want.attributes));
          for (const [k, a] of Object.entries(want.attributes)) {
            const g = got.attributes[k];
            expect(g.constructor).toBe(a.constructor);
            expect(Buffer.from(g.buffer, g.byteOffset, g.byteLength).equals(Buffer.from(a.buffer, a.byteOffset, a.byteLength))).toBe(true);
            expect(got.ranges[k]).toEqual(ranges[k]);
          }
          // The payload: byte planes from lod.wasm equal the TypeScript codec's, plane starts included.
          const cols = { count: b.points.length, X: got.X, Y: got.Y, Z: got.Z, attributes: got.attributes };
          const fast = encodeNodePlanes(cols, w.planes);
          const slow = encodeNodePlanes({ ...want, count: b.points.length });
          expect(Buffer.from(fast.bytes).equals(Buffer.from(slow.bytes))).toBe(true);
          expect(fast.planes).toEqual(slow.planes);
        }
        // Records read after the columns' allocations still see the loaded data.
        expect(Buffer.from(w.recordView(n)).equals(Buffer.from(rec))).toBe(true);
      } finally {
        w.dispose();
      }
    });
  }

  for (const [name, layout] of layouts) {
    it(`builds the same chunk and merges, byte for byte, with the TypeScript and the WASM builder: ${name}`, async () => {
      const bits = 15, n = 120_000;
      const dl: DatasetLayout = {
        ...layout, scale: [0.01, 0.01, 0.01], offset: [500, 1000, 0], cubeMin: [1000, -500, 7], cubeBits: bits + 1,
        gridSize: 64, maxLeafPoints: 8_000, compressionLevel: 2,
      };
      const kernel = await lodKernel();
      const builders: [string, () => ChunkBuilder][] = [['ts', () => new TsChunk(dl)], ['wasm', () => new WasmChunk(kernel, dl)]];
      const dir = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-chunk-'));
      try {
        // Two sibling chunks (octants 0 and 4 of the root: x below and above the middle), in two files each.
        const rl = layout.recordLength;
        const sib = records(layout, n, bits, 5);
        const dv = new DataView(sib.buffer);
        for (let i = n / 2; i < n; i++) dv.setInt32(i * rl, dv.getInt32(i * rl, true) + 2 ** bits, true);
        const file = (name: string, from: number, to: number): { path: string; count: number } => {
          const p = path.join(dir, name);
          fs.writeFileSync(p, sib.subarray(from * rl, to * rl));
          return { path: p, count: to - from };
        };
        const chunks = [
          { key: 'r0', files: [file('r0a', 0, n / 4), file('r0b', n / 4, n / 2)] },
          { key: 'r4', files: [file('r4a', n / 2, (3 * n) / 4), file('r4b', (3 * n) / 4, n)] },
        ];
        const out: Record<string, { results: ChunkResult[]; roots: Buffer[] }> = {};
        for (const [b, make] of builders) {
          const results: ChunkResult[] = [];
          const roots: Buffer[] = [];
          const run = <T>(f: (builder: ChunkBuilder) => T): T => {
            const builder = make();
            try { return f(builder); } finally { builder.dispose(); }
          };
          for (const c of chunks) {
            const r = run((builder) => processChunk({ kind: 'chunk', key: c.key, files: c.files, count: n / 2, rootPath: path.join(dir, `${b}-${c.key}.bin`), layout: dl }, builder));
            results.push(r);
            roots.push(fs.readFileSync(r.rootPath));
          }
          const merged = run((builder) => mergeRoots({
            kind: 'merge', key: 'r', inputs: results.map((r) => ({ path: r.rootPath, count: r.rootCount })), rootPath: path.join(dir, `${b}-r.bin`),
            children: results.map((r) => ({ key: r.key, childMask: r.rootChildMask })), layout: dl,
          }, builder));
          results.push(merged);
          roots.push(fs.readFileSync(merged.rootPath));
          results.push(run((builder) => mergeRoots({
            kind: 'merge', key: 'r', inputs: [{ path: merged.rootPath, count: merged.rootCount }], rootPath: path.join(dir, `${b}-final.bin`),
            children: [], childMask: merged.rootChildMask, layout: dl,
          }, builder)));
          out[b] = { results, roots };
        }
        const plain = (rs: ChunkResult[]) => rs.map((r) => ({ ...r, rootPath: undefined, nodes: r.nodes.map((nd) => ({ ...nd, payload: Buffer.from(nd.payload).toString('base64') })) }));
        expect(out.ts.results.flatMap((r) => r.nodes).length).toBeGreaterThan(10);
        expect(plain(out.wasm.results)).toEqual(plain(out.ts.results));
        for (let i = 0; i < out.ts.roots.length; i++) expect(out.wasm.roots[i].equals(out.ts.roots[i])).toBe(true);
      } finally {
        fs.rmSync(dir, { recursive: true, force: true });
      }
    });
  }

  it('rejects a grid size that is not a power of two', async () => {
    const layout = layoutOf(1, 28, [], 0);
    const w = new WasmChunk(await lodKernel(), layout);
    try {
      w.records(10).set(records(layout, 10, 8, 1));
      expect(() => w.buildTree(10, [0, 0, 0], { rootKey: 'r', rootLevel: 0, sideBits: 8, gridSize: 48, maxLeaf: 1, maxDepth: 3 })).toThrow(/bad arguments/);
    } finally {
      w.dispose();
    }
  });
});
