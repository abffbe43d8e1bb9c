/**
 * Building a chunk's subtree (and merging subtree roots into their parent) over a ChunkBuilder, the
 * interface of the hot steps. Two implementations build the same nodes, byte for byte (tested):
 * ts-chunk.ts, the TypeScript reference, and wasm-chunk.ts, the same steps in lod.wasm.
 */
import { encodeNodePlanes, type PlaneStore } from '@vantage/codec';
import type { TypedArray } from '@vantage/las';
import { compressPlanes } from './brotli.ts';
import type { BuiltNode } from './build.ts';
import { keyOrigin, type DatasetLayout } from './layout.ts';
import { mergeRanges } from './ranges.ts';
import { readRecords, removeRecords, writeRootRecords } from './records.ts';
import type { ChunkResult, ChunkTask, EncodedNode, MergeTask } from './tasks.ts';

/** The octree of a chunk's records (see buildTree in build.ts). */
export interface TreeOptions {
  rootKey: string;
  rootLevel: number;
  /** Side of the root's cube in grid units, 2^sideBits. */
  sideBits: number;
  /** Sampling grid cells per axis of inner nodes (a power of two). */
  gridSize: number;
  /** Nodes of more points are split (< 0: every node). */
  maxLeaf: number;
  /** Levels below the root that may be split. */
  maxDepth: number;
}

/** A node's columns and each column's [min, max] (X, Y, Z: the node's bounds; 64-bit columns have none). */
export interface NodeColumns {
  X: Int32Array;
  Y: Int32Array;
  Z: Int32Array;
  attributes: Record<string, TypedArray>;
  ranges: Record<string, [number, number]>;
}

/** The hot steps of building a chunk's nodes, over the chunk's records as the builder holds them. */
export interface ChunkBuilder {
  /** Room for the chunk's records; the returned view is where to read them to. */
  records(count: number): Uint8Array;
  /** The records view again (the builder's memory may have moved since `records`). */
  recordView(count: number): Uint8Array;
  /** The octree of the loaded records, coordinates relative to `origin` (the root cube's). */
  buildTree(count: number, origin: number[], o: TreeOptions): BuiltNode[];
  /** Room for nodes of up to n points, before any `columns` (growing it later could detach views in use). */
  reserve(n: number): void;
  /** Columns of the records at `points` (indices into the loaded records), valid until the next call. */
  columns(points: Uint32Array): NodeColumns;
  /** The codec's plane store for the columns `columns` returns. */
  readonly planes: PlaneStore;
  /** Gives the builder's memory back. */
  dispose(): void;
}

/**
 * Encodes and compresses the points of built nodes. The attribute ranges cover the encoded nodes only:
 * every point is encoded by exactly one task, so the tasks' ranges together cover the dataset.
 */
export function encodeNodes(layout: DatasetLayout, builder: ChunkBuilder, built: BuiltNode[], skipKey?: string): { nodes: EncodedNode[]; ranges: Record<string, [number, number]> } {
  const ranges: Record<string, [number, number]> = {};
  const nodes: EncodedNode[] = [];
  const rootSide = 2 ** layout.cubeBits;
  const todo = built.filter((b) => b.key !== skipKey && b.points.length > 0);
  builder.reserve(todo.reduce((m, b) => Math.max(m, b.points.length), 0));
  for (const b of todo) {
    const { X, Y, Z, attributes, ranges: r } = builder.columns(b.points);
    mergeRanges(ranges, r, Object.keys(attributes));
    const { bytes, planes } = encodeNodePlanes({ count: b.points.length, X, Y, Z, attributes }, builder.planes);
    const payload = compressPlanes(bytes, planes, layout.compressionLevel);
    const min: [number, number, number] = [0, 0, 0];
    const max: [number, number, number] = [0, 0, 0];
    [r.X, r.Y, r.Z].forEach(([lo, hi], a) => {
      min[a] = lo * layout.scale[a] + layout.offset[a];
      max[a] = hi * layout.scale[a] + layout.offset[a];
    });
    // Spacing: the node's sampling grid cell, in real units (x scale; the grid is cubic in integer units).
    const side = (rootSide / 2 ** b.level) * layout.scale[0];
    const spacing = side / layout.gridSize;
    nodes.push({
      key: b.key, level: b.level, numPoints: b.points.length, min, max, spacing,
      geometricError: b.leaf ? 0 : spacing, childMask: b.childMask, payload,
    });
  }
  return { nodes, ranges };
}

/** Builds the subtree of one chunk, all but its root's points encoded; the root's are handed back. */
export function processChunk(task: ChunkTask, builder: ChunkBuilder): ChunkResult {
  const { layout, key } = task;
  const rl = layout.recordLength;
  const count = readRecords(task.files, rl, (n) => builder.records(n));
  const level = key.length - 1;
  const built = builder.buildTree(count, keyOrigin(layout, key), {
    rootKey: key, rootLevel: level, sideBits: layout.cubeBits - level, gridSize: layout.gridSize, maxLeaf: layout.maxLeafPoints, maxDepth: 2 ** 31,
  });
  const { nodes, ranges } = encodeNodes(layout, builder, built, key);
  const root = built.find((b) => b.key === key)!;
  writeRootRecords(task.rootPath, builder.recordView(count), root.points, rl);
  return { key, nodes, rootPath: task.rootPath, rootCount: root.points.length, rootChildMask: root.childMask, ranges };
}

/** Subsamples sibling roots into their parent; encodes the siblings and hands the parent's points back. */
export function mergeRoots(task: MergeTask, builder: ChunkBuilder): ChunkResult {
  const { layout, key } = task;
  const rl = layout.recordLength;
  const count = readRecords(task.inputs, rl, (n) => builder.records(n));
  const level = key.length - 1;
  const masks = new Map(task.children.map((c) => [c.key, c.childMask]));
  // The parent is split once, into the children, whatever their point counts (the final root not at all).
  const built = builder.buildTree(count, keyOrigin(layout, key), {
    rootKey: key, rootLevel: level, sideBits: layout.cubeBits - level, gridSize: layout.gridSize, maxLeaf: -1, maxDepth: masks.size > 0 ? 1 : 0,
  });
  for (const b of built) {
    // Siblings keep the structure below them; only the final root is encoded here.
    const m = b.key === key ? (masks.size ? undefined : task.childMask) : masks.get(b.key);
    if (m !== undefined) { b.childMask = m; b.leaf = m === 0; }
  }
  const finalRoot = masks.size === 0;
  const { nodes, ranges } = encodeNodes(layout, builder, built, finalRoot ? undefined : key);
  const root = built.find((b) => b.key === key)!;
  let rootCount = 0;
  if (!finalRoot) {
    writeRootRecords(task.rootPath, builder.recordView(count), root.points, rl);
    rootCount = root.points.length;
  }
  let childMask = 0;
  for (const c of task.children) childMask |= 1 << (c.key.charCodeAt(c.key.length - 1) - 48);
  removeRecords(task.inputs);
  return { key, nodes, rootPath: task.rootPath, rootCount, rootChildMask: finalRoot ? (task.childMask ?? 0) : childMask, ranges };
}
