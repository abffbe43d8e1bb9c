/**
 * Loading a node into shared memory, run in the raster worker threads (worker.ts): the positioned read, the
 * brotli decompression and the unshuffling of the columns are the cold render's cost (on the 2 M-point scene,
 * single thread: brotli 0.30 µs/pt, decodeNode of the style columns 0.20 µs/pt), so the two threads do them side
 * by side and the main thread only keeps the index. The results are SharedArrayBuffer views: posted back
 * to the main thread they are shared, not copied, and posted to a raster task they are read in place.
 *
 * A task names the file by path: a dataset version's files never change once published, and a version removed
 * since (re-ingested, its old folder cleaned) gives an error that says so.
 */
import fs from 'node:fs/promises';
import type { FileHandle } from 'node:fs/promises';
import zlib from 'node:zlib';
import { allocLayerColumn, decodeLayerNode, decodeNode } from '@vantage/codec';
import type { TypedArray } from '@vantage/las/types';
import type { LayerType } from '@vantage/codec';
import { readRange } from '@vantage/export/source';
import { coder, type CellBoxes } from './levels.ts';

/** A column as kept: small integers in their own type; 64-bit ones as Float64 (GPS time keeps its digits). */
export type Column = Exclude<TypedArray, BigInt64Array | BigUint64Array>;

/** Load one node's positions (relative to `centre`) and the named dimensions ('rgb': red/green/blue packed). */
export interface NodeLoadTask {
  kind: 'node';
  file: string; byteOffset: number; byteSize: number; numPoints: number;
  scale: [number, number, number]; offset: [number, number, number]; centre: [number, number, number];
  dimensions: string[]; rgbShift: number;
  /** Whether to make the positions (false: only add columns to a node already loaded). */
  positions: boolean;
  /** With the positions: the boxes the points' spacing codes are made against (levels.ts); none for a leaf. */
  cells?: CellBoxes;
  /** Names the node in errors. */
  what: string;
}
export interface NodeLoadResult { count: number; positions: Float32Array | null; columns: Record<string, Column>; codes: Uint8Array | null }

/** Load one layer's attribute of one node (a missing record: every point without value). */
export interface LayerLoadTask {
  kind: 'layer';
  file: string; byteOffset: number; byteSize: number; numPoints: number;
  attribute: string; type: LayerType; noData: number | 'NaN';
  what: string;
}
export interface LayerLoadResult { column: Column }

export function sharedOf<T extends Column>(Ctor: { new (b: SharedArrayBuffer): T; BYTES_PER_ELEMENT: number }, n: number): T {
  return new Ctor(new SharedArrayBuffer(n * Ctor.BYTES_PER_ELEMENT));
}

/** A typed array of the same type and values in shared memory; 64-bit integers as Float64. */
export function toShared(v: TypedArray): Column {
  if (v instanceof BigInt64Array || v instanceof BigUint64Array) {
    const out = sharedOf(Float64Array, v.length);
    for (let i = 0; i < v.length; i++) out[i] = Number(v[i]);
    return out;
  }
  const Ctor = v.constructor as { new (b: SharedArrayBuffer): Column };
  const out = new Ctor(new SharedArrayBuffer(v.byteLength));
  out.set(v as ArrayLike<number>);
  return out;
}

/** Open files of this thread, by path (bounded: the oldest is closed past MAX_OPEN). */
const MAX_OPEN = 64;
const open = new Map<string, Promise<FileHandle>>();

function handleOf(file: string, what: string): Promise<FileHandle> {
  let h = open.get(file);
  if (h) { open.delete(file); open.set(file, h); return h; }
  h = fs.open(file, 'r').catch((e: NodeJS.ErrnoException) => {
    open.delete(file);
    throw e.code === 'ENOENT' ? new Error(`${what}: its files are gone (the dataset was re-ingested or the layer replaced); try again`) : e;
  });
  open.set(file, h);
  if (open.size > MAX_OPEN) {
    const [k, old] = open.entries().next().value!;
    open.delete(k);
    void old.then((f) => f.close(), () => {});
  }
  return h;
}

async function readPayload(file: string, offset: number, size: number, what: string): Promise<Uint8Array> {
  const buf = await readRange(await handleOf(file, what), offset, size, what);
  // In a worker thread a synchronous decompression blocks only this thread (and skips a hop to libuv's pool).
  return new Uint8Array(zlib.brotliDecompressSync(buf));
}

export async function loadNode(t: NodeLoadTask): Promise<NodeLoadResult> {
  const p = decodeNode(await readPayload(t.file, t.byteOffset, t.byteSize, t.what), new Set(t.dimensions.flatMap((d) => (d === 'rgb' ? ['red', 'green', 'blue'] : [d]))));
  if (p.count !== t.numPoints) throw new Error(`${t.what} holds ${p.count} points, the catalog says ${t.numPoints}`);
  const n = p.count;
  const columns: Record<string, Column> = {};
  const a = p.attributes;
  for (const d of t.dimensions) {
    if (d === 'rgb') {
      const r = a.red, g = a.green, b = a.blue, s = t.rgbShift;
      if (!r || !g || !b) continue;
      const rgb = sharedOf(Uint8Array, n * 3);
      for (let i = 0, j = 0; i < n; i++, j += 3) { rgb[j] = Number(r[i]) >> s; rgb[j + 1] = Number(g[i]) >> s; rgb[j + 2] = Number(b[i]) >> s; }
      columns.rgb = rgb;
    } else if (a[d]) columns[d] = toShared(a[d]);
  }
  if (!t.positions) return { count: n, positions: null, columns, codes: null };
  const positions = sharedOf(Float32Array, n * 3);
  const [sx, sy, sz] = t.scale;
  const ox = t.offset[0] - t.centre[0], oy = t.offset[1] - t.centre[1], oz = t.offset[2] - t.centre[2];
  const X = p.X, Y = p.Y, Z = p.Z;
  for (let i = 0, j = 0; i < n; i++, j += 3) {
    positions[j] = X[i] * sx + ox; // float64 first, then rounded once to float32
    positions[j + 1] = Y[i] * sy + oy;
    positions[j + 2] = Z[i] * sz + oz;
  }
  let codes: Uint8Array | null = null;
  if (t.cells) {
    const code = coder(t.cells), [px, py, pz] = t.offset;
    codes = sharedOf(Uint8Array, n);
    for (let i = 0; i < n; i++) codes[i] = code(X[i] * sx + px, Y[i] * sy + py, Z[i] * sz + pz);
  }
  return { count: n, positions, columns, codes };
}

export async function loadLayer(t: LayerLoadTask): Promise<LayerLoadResult> {
  if (t.byteSize > 0) {
    const d = decodeLayerNode(await readPayload(t.file, t.byteOffset, t.byteSize, t.what));
    if (d.count !== t.numPoints) throw new Error(`${t.what} holds ${d.count} values for ${t.numPoints} points`);
    const c = d.attributes[t.attribute];
    if (!c) throw new Error(`${t.what} has no attribute ${t.attribute}`);
    return { column: toShared(c) };
  }
  const c = allocLayerColumn(t.type, t.numPoints).fill(t.noData === 'NaN' ? NaN : t.noData);
  return { column: toShared(c) };
}
