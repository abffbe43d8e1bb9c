import { SCALAR_SIZE, allocArray, recordFields, type RecordLayout, type ScalarType, type TypedArray } from '@vantage/las';
import { loadKernel, type LodKernel, type WasmHeap } from '@vantage/wasm-kernels';
import { jsPlaneStore, type PlaneStore } from '@vantage/codec';
import type { BuiltNode } from './build.ts';
import type { ChunkBuilder, NodeColumns, TreeOptions } from './chunk.ts';

/**
 * The chunk builder in lod.wasm (the TypeScript one, ts-chunk.ts, is the reference it reproduces): a
 * chunk's records in the module's memory, and the hot steps of building its nodes there: the octree
 * (`build_tree`, the same nodes as build.ts) and each node's columns straight from the records
 * (`gather_fields`: one pass per field over the node's records, min/max on the way), and the codec's
 * byte planes of those columns (`encode_planes`). In JS these took about 2.2 s of a worker's 4.5 s of CPU
 * on the bench copies (octree 0.8, copying and decoding records with their ranges 0.9, planes 0.5).
 *
 * `columns` returns views into the module's memory, valid until the next call on this object.
 */

const RANGE: Record<ScalarType, number> = { u8: 1, i8: 2, u16: 3, i16: 4, u32: 5, i32: 6, f32: 7, f64: 8, u64: 0, i64: 0 };
const KIND_BITS = 16, KIND_I8_AS_I16 = 17;

interface Column { name: string; type: ScalarType; out: number; zero: boolean }

let kernel: Promise<LodKernel> | undefined;

/** The thread's lod.wasm instance (loaded once). */
export function lodKernel(): Promise<LodKernel> {
  kernel ??= loadKernel('lod');
  return kernel;
}

const align8 = (v: number): number => (v + 7) & ~7;

export class WasmChunk implements ChunkBuilder {
  private readonly heap: WasmHeap;
  private readonly cols: Column[] = [];
  private readonly nfields: number; // X, Y, Z, then the non-zero attributes
  private recPtr = 0; private recBytes = 0;
  private ptsPtr = 0; private colPtr = 0; private planesPtr = 0; private tmpPtr = 0; private cap = 0;
  private planesAt = 0; // next free byte of the node's stored planes
  private readonly specPtr: number;
  private readonly rangesPtr: number;
  private readonly spec: Uint32Array;

  constructor(private readonly k: LodKernel, private readonly layout: RecordLayout) {
    this.heap = k.heap;
    const spec: number[] = [];
    // Columns in decodeRecords' order (the codec stores them in this order); zero fields take no spec slot.
    const add = (name: string, type: ScalarType, kind: number, off: number, bits = 0): void => {
      this.cols.push({ name, type, out: spec.length / 4, zero: false });
      spec.push(kind | (RANGE[type] << 8), off, bits, 0);
    };
    add('X', 'i32', 4, 0); add('Y', 'i32', 4, 4); add('Z', 'i32', 4, 8);
    for (const f of recordFields(layout)) {
      if (f.kind === 'scalar') add(f.name, f.type, SCALAR_SIZE[f.type], f.off); // kind: bytes copied
      else if (f.kind === 'bits') add(f.name, 'u8', KIND_BITS, f.off, f.shift | (f.mask << 8));
      else if (f.kind === 'i8as16') add(f.name, 'i16', KIND_I8_AS_I16, f.off);
      else this.cols.push({ name: f.name, type: f.type, out: -1, zero: true });
    }
    this.nfields = spec.length / 4;
    this.spec = Uint32Array.from(spec);
    this.specPtr = this.heap.malloc(this.spec.byteLength);
    this.rangesPtr = this.heap.malloc(16 * Math.max(1, this.nfields));
  }

  /** Room for the chunk's records; the returned view is where to read them to. */
  records(count: number): Uint8Array {
    const bytes = count * this.layout.recordLength;
    if (bytes > this.recBytes) {
      if (this.recPtr) this.heap.free(this.recPtr);
      this.recPtr = 0; this.recBytes = 0;
      this.recPtr = this.heap.malloc(bytes);
      this.recBytes = bytes;
    }
    return new Uint8Array(this.heap.buffer, this.recPtr, bytes);
  }

  /** The records view again (memory may have grown since `records`). */
  recordView(count: number): Uint8Array {
    return new Uint8Array(this.heap.buffer, this.recPtr, count * this.layout.recordLength);
  }

  /**
   * The octree of the loaded records (see buildTree in build.ts, whose nodes and order it reproduces):
   * coordinates relative to `origin`, split while depth < maxDepth and a node holds more than maxLeaf
   * points (maxLeaf < 0: always).
   */
  buildTree(count: number, origin: number[], o: TreeOptions): BuiltNode[] {
    const res = this.heap.malloc(4);
    try {
      const st = this.k.raw.build_tree(this.recPtr, this.layout.recordLength, count, origin[0], origin[1], origin[2], o.sideBits, o.gridSize, o.maxLeaf, o.maxDepth, res);
      if (st !== 0) throw new RangeError(st === 2 ? `build_tree: out of wasm memory (${count} points)` : `build_tree: bad arguments (grid ${o.gridSize})`);
      const block = new Uint32Array(this.heap.buffer, res, 1)[0];
      try {
        const head = new Uint32Array(this.heap.buffer, block, 3);
        const m = head[0];
        const table = new Uint32Array(this.heap.buffer, head[1], 8 * m);
        const pts = new Uint32Array(this.heap.buffer, head[2], count);
        const keys: string[] = new Array(m);
        const out: BuiltNode[] = new Array(m);
        for (let q = m - 1; q >= 0; q--) { // parents come after their children
          const r = 8 * q;
          const parent = table[r];
          const key = parent === 0xffffffff ? o.rootKey : keys[parent] + table[r + 1];
          keys[q] = key;
          out[q] = {
            key, level: o.rootLevel + table[r + 2], sideBits: table[r + 3], childMask: table[r + 4], leaf: table[r + 5] === 1,
            points: pts.slice(table[r + 6], table[r + 6] + table[r + 7]),
          };
        }
        return out;
      } finally {
        this.k.raw.build_tree_free(block);
      }
    } finally {
      this.heap.free(res);
    }
  }

  /** Room for nodes of up to n points. */
  reserve(n: number): void {
    if (n <= this.cap) return;
    for (const p of [this.ptsPtr, this.colPtr, this.planesPtr, this.tmpPtr]) if (p) this.heap.free(p);
    this.ptsPtr = this.colPtr = this.planesPtr = this.tmpPtr = this.cap = 0;
    this.ptsPtr = this.heap.malloc(4 * n);
    const cols = this.colOffset(this.nfields, n);
    this.colPtr = this.heap.malloc(cols + 8);
    this.planesPtr = this.heap.malloc(cols + 8 * this.nfields); // a node's stored columns, side by side
    this.tmpPtr = this.heap.malloc(8 * n);
    this.cap = n;
  }

  private colOffset(fields: number, n: number): number {
    let o = 0;
    for (const c of this.cols) if (!c.zero && c.out < fields) o += align8(SCALAR_SIZE[c.type] * n);
    return o;
  }

  /**
   * Columns of the records at `points` (indices into the chunk's records, as loaded by `records`) and
   * each column's [min, max] (u64/i64 columns have none).
   */
  columns(points: Uint32Array): NodeColumns {
    const n = points.length;
    this.reserve(n);
    const buf = this.heap.buffer;
    new Uint32Array(buf, this.ptsPtr, n).set(points);
    const spec = this.spec;
    let o = 0;
    for (const c of this.cols) if (!c.zero) { spec[4 * c.out + 3] = o; o += align8(SCALAR_SIZE[c.type] * n); }
    new Uint32Array(buf, this.specPtr, spec.length).set(spec);
    this.k.raw.gather_fields(this.recPtr, this.layout.recordLength, this.ptsPtr, n, this.specPtr, this.nfields, this.colPtr, this.rangesPtr);
    this.planesAt = 0;
    const r = new Float64Array(this.heap.buffer, this.rangesPtr, 2 * this.nfields);
    const attributes: Record<string, TypedArray> = {};
    const ranges: Record<string, [number, number]> = {};
    const views: TypedArray[] = [];
    for (const c of this.cols) {
      if (c.zero) { attributes[c.name] = allocArray(c.type, n); ranges[c.name] = [0, 0]; continue; }
      const f = c.out;
      const v = view(this.heap.buffer, c.type, this.colPtr + spec[4 * f + 3], n);
      views.push(v);
      if (f >= 3) {
        attributes[c.name] = v;
        if (RANGE[c.type] && n) ranges[c.name] = [r[2 * f], r[2 * f + 1]];
      }
    }
    // Node bounds ride along as the X/Y/Z ranges.
    for (let a = 0; a < 3; a++) ranges[this.cols[a].name] = [r[2 * a], r[2 * a + 1]];
    return { X: views[0] as Int32Array, Y: views[1] as Int32Array, Z: views[2] as Int32Array, attributes, ranges };
  }

  /**
   * The codec's plane store in WASM (`encode_planes`, the same bytes as the TypeScript one) for the
   * columns last returned by `columns`; columns outside the module's memory go the TypeScript way.
   */
  readonly planes: PlaneStore = {
    store: (a, ref, size, transform) => {
      const buf = this.heap.buffer;
      if (a.buffer !== buf || (ref && ref.buffer !== buf)) return jsPlaneStore.store(a, ref, size, transform);
      const n = a.length;
      const dst = this.planesPtr + this.planesAt;
      const r = this.k.raw.encode_planes(a.byteOffset, ref ? ref.byteOffset : 0, n, size, transform, dst, this.tmpPtr);
      const raw = (r & 256) !== 0;
      const mask = r & 255;
      const sz = raw ? a.BYTES_PER_ELEMENT : size;
      let k = 0;
      for (let m = mask; m; m &= m - 1) k++;
      const len = k + (sz - k) * n;
      this.planesAt += align8(len);
      return { mask, bytes: new Uint8Array(buf, dst, len), raw };
    },
  };

  /** Gives the module's memory back for the next chunk (the instance lives on in the worker). */
  dispose(): void {
    for (const p of [this.recPtr, this.ptsPtr, this.colPtr, this.planesPtr, this.tmpPtr, this.specPtr, this.rangesPtr]) if (p) this.heap.free(p);
    this.recPtr = this.ptsPtr = this.colPtr = this.planesPtr = this.tmpPtr = 0;
  }
}

function view(buf: ArrayBufferLike, type: ScalarType, ptr: number, n: number): TypedArray {
  switch (type) {
    case 'u8': return new Uint8Array(buf, ptr, n);
    case 'i8': return new Int8Array(buf, ptr, n);
    case 'u16': return new Uint16Array(buf, ptr, n);
    case 'i16': return new Int16Array(buf, ptr, n);
    case 'u32': return new Uint32Array(buf, ptr, n);
    case 'i32': return new Int32Array(buf, ptr, n);
    case 'u64': return new BigUint64Array(buf, ptr, n);
    case 'i64': return new BigInt64Array(buf, ptr, n);
    case 'f32': return new Float32Array(buf, ptr, n);
    default: return new Float64Array(buf, ptr, n);
  }
}
