import fs from 'node:fs';
import { decodeRecords, type RecordLayout, type TypedArray } from '@vantage/las';
import { buildTree, type BuiltNode } from './build.ts';
import { distributePart, type DistributeResult, type DistributeTask } from './distribute.ts';
import { encodeNodePlanes } from '@vantage/codec';
import { compressPlanes } from './brotli.ts';
import { KernelNotBuiltError } from '@vantage/wasm-kernels';
import { WasmChunk, lodKernel } from './wasm-chunk.ts';
import type { NodeRecord } from '@vantage/store';

/** What the builder needs to know about the dataset's record layout and grid. */
export interface DatasetLayout extends RecordLayout {
  scale: [number, number, number];
  offset: [number, number, number];
  cubeMin: [number, number, number];
  cubeBits: number;
  gridSize: number;
  maxLeafPoints: number;
  compressionLevel: number;
}

/** A node's metadata (without its place in nodes.bin, which the writer assigns) and its compressed payload. */
export type EncodedNode = Omit<NodeRecord, 'byteOffset' | 'byteSize'> & { payload: Uint8Array };

export interface ChunkResult {
  key: string;
  nodes: EncodedNode[];
  /** File with the records still held by the subtree's root, handed to the upper levels. */
  rootPath: string;
  rootCount: number;
  rootChildMask: number;
  ranges: Record<string, [number, number]>;
}

export function keyOrigin(layout: DatasetLayout, key: string): [number, number, number] {
  const o: [number, number, number] = [...layout.cubeMin];
  let bits = layout.cubeBits;
  for (let i = 1; i < key.length; i++) {
    bits--;
    const d = key.charCodeAt(i) - 48;
    if (d & 4) o[0] += 2 ** bits;
    if (d & 2) o[1] += 2 ** bits;
    if (d & 1) o[2] += 2 ** bits;
  }
  return o;
}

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

// Monomorphic per element type: one loop shared by every array type was a hot spot.
function mm8(v: Uint8Array): [number, number] { let lo = 255, hi = 0; for (let i = 0; i < v.length; i++) { const t = v[i]; if (t < lo) lo = t; if (t > hi) hi = t; } return [lo, hi]; }
function mmI8(v: Int8Array): [number, number] { let lo = 127, hi = -128; for (let i = 0; i < v.length; i++) { const t = v[i]; if (t < lo) lo = t; if (t > hi) hi = t; } return [lo, hi]; }
function mm16(v: Uint16Array): [number, number] { let lo = 65535, hi = 0; for (let i = 0; i < v.length; i++) { const t = v[i]; if (t < lo) lo = t; if (t > hi) hi = t; } return [lo, hi]; }
function mmI16(v: Int16Array): [number, number] { let lo = 32767, hi = -32768; for (let i = 0; i < v.length; i++) { const t = v[i]; if (t < lo) lo = t; if (t > hi) hi = t; } return [lo, hi]; }
function mm32(v: Uint32Array): [number, number] { let lo = 2 ** 32, hi = -1; for (let i = 0; i < v.length; i++) { const t = v[i]; if (t < lo) lo = t; if (t > hi) hi = t; } return [lo, hi]; }
function mmI32(v: Int32Array): [number, number] { let lo = 2 ** 31, hi = -(2 ** 31); for (let i = 0; i < v.length; i++) { const t = v[i]; if (t < lo) lo = t; if (t > hi) hi = t; } return [lo, hi]; }
function mmF32(v: Float32Array): [number, number] { let lo = Infinity, hi = -Infinity; for (let i = 0; i < v.length; i++) { const t = v[i]; if (t < lo) lo = t; if (t > hi) hi = t; } return [lo, hi]; }
function mmF64(v: Float64Array): [number, number] { let lo = Infinity, hi = -Infinity; for (let i = 0; i < v.length; i++) { const t = v[i]; if (t < lo) lo = t; if (t > hi) hi = t; } return [lo, hi]; }

const MIN_MAX: Record<string, (v: TypedArray) => [number, number]> = {
  Uint8Array: (v) => mm8(v as Uint8Array), Int8Array: (v) => mmI8(v as Int8Array),
  Uint16Array: (v) => mm16(v as Uint16Array), Int16Array: (v) => mmI16(v as Int16Array),
  Uint32Array: (v) => mm32(v as Uint32Array), Int32Array: (v) => mmI32(v as Int32Array),
  Float32Array: (v) => mmF32(v as Float32Array), Float64Array: (v) => mmF64(v as Float64Array),
};

export function updateRanges(ranges: Record<string, [number, number]>, cols: Record<string, TypedArray>): void {
  for (const [name, a] of Object.entries(cols)) {
    const f = MIN_MAX[a.constructor.name];
    if (!f || a.length === 0) continue;
    const [lo, hi] = f(a);
    const r = ranges[name];
    if (r) { r[0] = Math.min(r[0], lo); r[1] = Math.max(r[1], hi); } else ranges[name] = [lo, hi];
  }
}

/**
 * The records of `points`, in that order, as one buffer. Copying whole records and decoding each node's
 * block is cheaper than decoding the chunk once and gathering every column per node (a random read per
 * value of each of 20-30 columns).
 */
export function pickRecords(records: Uint8Array, rl: number, points: Uint32Array): Uint8Array {
  const n = points.length;
  const out = new Uint8Array(n * rl);
  // Leaves hold long runs of consecutive records (a scan line's points inside one octant): one native
  // copy per run; isolated records (the samples of inner nodes) are copied element by element.
  const wide = rl % 2 === 0 && records.byteOffset % 2 === 0;
  const w = rl >> 1;
  const src16 = wide ? new Uint16Array(records.buffer, records.byteOffset, records.byteLength >> 1) : undefined;
  const dst16 = wide ? new Uint16Array(out.buffer) : undefined;
  let i = 0;
  while (i < n) {
    const first = points[i];
    let j = i + 1;
    while (j < n && points[j] === points[j - 1] + 1) j++;
    if (j - i >= 8) {
      out.set(records.subarray(first * rl, (first + j - i) * rl), i * rl);
    } else if (src16 && dst16) {
      for (let k = i; k < j; k++) {
        const p = points[k] * w, o = k * w;
        for (let b = 0; b < w; b++) dst16[o + b] = src16[p + b];
      }
    } else {
      for (let k = i; k < j; k++) {
        const p = points[k] * rl, o = k * rl;
        for (let b = 0; b < rl; b++) out[o + b] = records[p + b];
      }
    }
    i = j;
  }
  return out;
}

function minMax(v: Int32Array): [number, number] {
  let lo = 2 ** 31, hi = -(2 ** 31);
  for (let i = 0; i < v.length; i++) { const q = v[i]; lo = Math.min(lo, q); hi = Math.max(hi, q); }
  return [lo, hi];
}

/**
 * Encodes and compresses the points of built nodes. The attribute ranges cover the encoded nodes only:
 * every point is encoded by exactly one task, so the tasks' ranges together cover the dataset.
 */
export function encodeNodes(layout: DatasetLayout, records: Uint8Array, built: BuiltNode[], skipKey?: string, wasm?: WasmChunk): { nodes: EncodedNode[]; ranges: Record<string, [number, number]> } {
  const ranges: Record<string, [number, number]> = {};
  const nodes: EncodedNode[] = [];
  const rootSide = 2 ** layout.cubeBits;
  const rl = layout.recordLength;
  const todo = built.filter((b) => b.key !== skipKey && b.points.length > 0);
  // All of the module's memory first: growing it later would detach the views in use.
  wasm?.reserve(todo.reduce((m, b) => Math.max(m, b.points.length), 0));
  for (const b of todo) {
    let X: Int32Array, Y: Int32Array, Z: Int32Array, attributes: Record<string, TypedArray>;
    const bounds: [number, number][] = [];
    if (wasm) {
      let r: Record<string, [number, number]>;
      ({ X, Y, Z, attributes, ranges: r } = wasm.columns(b.points));
      bounds.push(r.X, r.Y, r.Z);
      mergeRanges(ranges, r, attributes);
    } else {
      ({ X, Y, Z, attributes } = decodeRecords(layout, pickRecords(records, rl, b.points), b.points.length));
      updateRanges(ranges, attributes);
      bounds.push(minMax(X), minMax(Y), minMax(Z));
    }
    const { bytes, planes } = encodeNodePlanes({ count: b.points.length, X, Y, Z, attributes }, wasm?.planes);
    const payload = compressPlanes(bytes, planes, layout.compressionLevel);
    const min: [number, number, number] = [0, 0, 0];
    const max: [number, number, number] = [0, 0, 0];
    bounds.forEach(([lo, hi], a) => {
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

/** Merges a node's attribute ranges (not X/Y/Z) into the task's. */
function mergeRanges(ranges: Record<string, [number, number]>, node: Record<string, [number, number]>, attributes: Record<string, TypedArray>): void {
  for (const name of Object.keys(attributes)) {
    const v = node[name];
    if (!v) continue;
    const r = ranges[name];
    if (r) { r[0] = Math.min(r[0], v[0]); r[1] = Math.max(r[1], v[1]); } else ranges[name] = [v[0], v[1]];
  }
}

export interface ChunkTask {
  kind: 'chunk';
  key: string;
  /** The chunk's records, in these files one after the other. */
  files: { path: string; count: number }[];
  count: number;
  /** Where the root's remaining records go. */
  rootPath: string;
  layout: DatasetLayout;
}

/**
 * One step of the upper levels: the points still held by sibling subtree roots, to be subsampled
 * into their parent. Children at `key + digit`; with no children the node is the dataset root.
 */
export interface MergeTask {
  kind: 'merge';
  key: string;
  /** Root record files of the children (or of the final root itself). */
  inputs: { path: string; count: number }[];
  rootPath: string;
  children: { key: string; childMask: number }[];
  /** Child mask of `key` itself when it has no children in this task (the final root). */
  childMask?: number;
  layout: DatasetLayout;
}

export type BuildTask = DistributeTask | ChunkTask | MergeTask;
export type TaskResult<T extends BuildTask> = T extends DistributeTask ? DistributeResult : ChunkResult;

/** Reads record files one after the other into one buffer (in lod.wasm's memory, given a WasmChunk). */
function readRecords(files: { path: string; count: number }[], rl: number, wasm?: WasmChunk): { records: Uint8Array; count: number } {
  const count = files.reduce((s, f) => s + f.count, 0);
  const records = wasm ? wasm.records(count) : new Uint8Array(count * rl);
  let at = 0;
  for (const f of files) {
    const want = f.count * rl;
    const fd = fs.openSync(f.path, 'r');
    try {
      let off = 0;
      while (off < want) {
        const n = fs.readSync(fd, records, at + off, Math.min(want - off, 1 << 26), off);
        if (n <= 0) throw new Error(`${f.path} is shorter than its ${f.count} points`);
        off += n;
      }
    } finally {
      fs.closeSync(fd);
    }
    at += want;
  }
  return { records, count };
}

/** Writes the records a subtree root still holds, for the next level up. */
function writeRootRecords(file: string, records: Uint8Array, points: Uint32Array, rl: number): void {
  fs.writeFileSync(file, pickRecords(records, rl, points));
}

/** Builds the subtree of one chunk, all but its root's points encoded; the root's are handed back. */
export function processChunk(task: ChunkTask, wasm?: WasmChunk): ChunkResult {
  const { layout, key } = task;
  const rl = layout.recordLength;
  const { records, count } = readRecords(task.files, rl, wasm);
  const level = key.length - 1;
  const sideBits = layout.cubeBits - level;
  const origin = keyOrigin(layout, key);
  const built = wasm
    ? wasm.buildTree(count, origin, { rootKey: key, rootLevel: level, sideBits, gridSize: layout.gridSize, maxLeaf: layout.maxLeafPoints, maxDepth: 2 ** 31 })
    : buildTree({
      ...relativeCoords(records, count, rl, origin), count, rootKey: key, rootLevel: level, sideBits, gridSize: layout.gridSize,
      shouldSplit: (_k, n) => n > layout.maxLeafPoints,
    });
  const { nodes, ranges } = encodeNodes(layout, records, built, key, wasm);
  const root = built.find((b) => b.key === key)!;
  writeRootRecords(task.rootPath, wasm ? wasm.recordView(count) : records, root.points, rl);
  return { key, nodes, rootPath: task.rootPath, rootCount: root.points.length, rootChildMask: root.childMask, ranges };
}

/** Subsamples sibling roots into their parent; encodes the siblings and hands the parent's points back. */
export function mergeRoots(task: MergeTask, wasm?: WasmChunk): ChunkResult {
  const { layout, key } = task;
  const rl = layout.recordLength;
  const { records, count } = readRecords(task.inputs, rl, wasm);
  const level = key.length - 1;
  const origin = keyOrigin(layout, key);
  const masks = new Map(task.children.map((c) => [c.key, c.childMask]));
  const sideBits = layout.cubeBits - level;
  const built = wasm
    ? wasm.buildTree(count, origin, { rootKey: key, rootLevel: level, sideBits, gridSize: layout.gridSize, maxLeaf: -1, maxDepth: masks.size > 0 ? 1 : 0 })
    : buildTree({
      ...relativeCoords(records, count, rl, origin), count, rootKey: key, rootLevel: level, sideBits, gridSize: layout.gridSize,
      shouldSplit: (k) => k === key && masks.size > 0,
    });
  for (const b of built) {
    // Siblings keep the structure below them; only the final root is encoded here.
    const m = b.key === key ? (masks.size ? undefined : task.childMask) : masks.get(b.key);
    if (m !== undefined) { b.childMask = m; b.leaf = m === 0; }
  }
  const finalRoot = masks.size === 0;
  const { nodes, ranges } = encodeNodes(layout, records, built, finalRoot ? undefined : key, wasm);
  const root = built.find((b) => b.key === key)!;
  let rootCount = 0;
  if (!finalRoot) {
    writeRootRecords(task.rootPath, wasm ? wasm.recordView(count) : records, root.points, rl);
    rootCount = root.points.length;
  }
  let childMask = 0;
  for (const c of task.children) childMask |= 1 << (c.key.charCodeAt(c.key.length - 1) - 48);
  for (const f of task.inputs) fs.rmSync(f.path, { force: true });
  return { key, nodes, rootPath: task.rootPath, rootCount, rootChildMask: finalRoot ? (task.childMask ?? 0) : childMask, ranges };
}

let warned = false;
/** Without a built lod.wasm the TypeScript path builds the same nodes, only slower. */
function noKernel(e: unknown): undefined {
  if (!(e instanceof KernelNotBuiltError)) throw e;
  if (!warned) console.warn(`vantage: ${e.message.replace(/\.$/, "")}; building nodes in TypeScript meanwhile (slower).`);
  warned = true;
  return undefined;
}

export async function runTask<T extends BuildTask>(task: T): Promise<TaskResult<T>> {
  const t: BuildTask = task;
  if (t.kind === 'distribute') return (await distributePart(t)) as TaskResult<T>;
  // The octree and the node columns are built in lod.wasm (VANTAGE_JS_CHUNK=1: the TypeScript path, for comparisons).
  const kernel = process.env.VANTAGE_JS_CHUNK ? undefined : await lodKernel().catch(noKernel);
  const wasm = kernel ? new WasmChunk(kernel, t.layout) : undefined;
  try {
    return (t.kind === 'chunk' ? processChunk(t, wasm) : mergeRoots(t, wasm)) as TaskResult<T>;
  } finally {
    wasm?.dispose();
  }
}
