import { jsPlaneStore, type PlaneStore } from '@vantage/codec';
import { decodeRecords } from '@vantage/las';
import { buildTree, type BuiltNode } from './build.ts';
import type { ChunkBuilder, NodeColumns, TreeOptions } from './chunk.ts';
import type { DatasetLayout } from './layout.ts';
import { updateRanges } from './ranges.ts';
import { pickRecords } from './records.ts';

/** Reads the X/Y/Z integers of the records relative to an origin. */
export function relativeCoords(records: Uint8Array, count: number, recordLength: number, origin: number[]): { x: Int32Array; y: Int32Array; z: Int32Array } {
  const dv = new DataView(records.buffer, records.byteOffset, records.byteLength);
  const x = new Int32Array(count), y = new Int32Array(count), z = new Int32Array(count);
  const [ox, oy, oz] = origin;
  for (let i = 0, p = 0; i < count; i++, p += recordLength) {
    x[i] = dv.getInt32(p, true) - ox;
    y[i] = dv.getInt32(p + 4, true) - oy;
    z[i] = dv.getInt32(p + 8, true) - oz;
  }
  return { x, y, z };
}

function minMax(v: Int32Array): [number, number] {
  let lo = 2 ** 31, hi = -(2 ** 31);
  for (let i = 0; i < v.length; i++) { const q = v[i]; lo = Math.min(lo, q); hi = Math.max(hi, q); }
  return [lo, hi];
}

/**
 * The chunk builder in TypeScript: the reference the WASM builder reproduces, and the builder while
 * lod.wasm is not built (or under VANTAGE_JS_CHUNK=1). Each node's records are copied out and decoded
 * (decodeRecords), the octree is build.ts's, the byte planes the codec's own.
 */
export class TsChunk implements ChunkBuilder {
  private recs = new Uint8Array(0);
  readonly planes: PlaneStore = jsPlaneStore;

  constructor(private readonly layout: DatasetLayout) {}

  records(count: number): Uint8Array {
    this.recs = new Uint8Array(count * this.layout.recordLength);
    return this.recs;
  }

  recordView(count: number): Uint8Array {
    return this.recs.subarray(0, count * this.layout.recordLength);
  }

  buildTree(count: number, origin: number[], o: TreeOptions): BuiltNode[] {
    const rootDepth = o.rootKey.length;
    return buildTree({
      ...relativeCoords(this.recs, count, this.layout.recordLength, origin), count,
      rootKey: o.rootKey, rootLevel: o.rootLevel, sideBits: o.sideBits, gridSize: o.gridSize,
      shouldSplit: (k, n) => k.length - rootDepth < o.maxDepth && n > o.maxLeaf,
    });
  }

  reserve(): void {
    // every node's columns are fresh arrays
  }

  columns(points: Uint32Array): NodeColumns {
    const { X, Y, Z, attributes } = decodeRecords(this.layout, pickRecords(this.recs, this.layout.recordLength, points), points.length);
    const ranges: Record<string, [number, number]> = {};
    updateRanges(ranges, attributes);
    ranges.X = minMax(X); ranges.Y = minMax(Y); ranges.Z = minMax(Z);
    return { X, Y, Z, attributes, ranges };
  }

  dispose(): void {
    this.recs = new Uint8Array(0);
  }
}
