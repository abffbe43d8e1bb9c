import type { FileHandle } from 'node:fs/promises';
import { createRequire } from 'node:module';
import { LasError } from './errors.ts';
import { readExact, type LasHeader } from './header.ts';
import { decodeChunkTable } from './chunktable.ts';

export interface LazChunk { offset: number; bytes: number; points: number }

type Decoder = { open(pdrf: number, recordLength: number, ptr: number): void; getPoint(ptr: number): void; delete(): void };

interface LazPerfModule {
  HEAPU8: Uint8Array;
  _malloc(n: number): number;
  _free(p: number): void;
  ChunkDecoder: new () => Decoder;
  LASZip: new () => { open(ptr: number, len: number): void; getPoint(ptr: number): void; getCount(): number; delete(): void };
  /**
   * ChunkDecoder.getPoint without embind's generic per-call glue (see getLazPerf), or undefined where the
   * module's bindings could not be found: then `dec.getPoint` is the way.
   */
  rawGetPoint?: (dec: Decoder) => ((ptr: number) => void) | undefined;
}

let lazPerf: Promise<LazPerfModule> | undefined;
/**
 * The laz-perf wasm module, instantiated once per process.
 *
 * laz-perf decodes one point per embind call, and embind's generic invoker (argument arrays, `apply`, a
 * closure per call) took a third of the time: 1.1 µs per point through it, 0.64–0.82 µs with a direct call
 * (measured on the largest sample file). So the module is instantiated here, noting
 * where embind registers ChunkDecoder.getPoint (its invoker in the function table and the member
 * pointer), and decoding calls that invoker directly with the object's pointer: the same C++ function
 * embind would call. If any of it is not found (another laz-perf build), the bound method is used.
 */
export function getLazPerf(): Promise<LazPerfModule> {
  if (!lazPerf) {
    const require = createRequire(import.meta.url);
    const mod = require('laz-perf') as { createLazPerf: (opts?: object) => Promise<LazPerfModule> };
    lazPerf = instantiateWithRawGetPoint(mod.createLazPerf, require).catch(() => mod.createLazPerf());
  }
  return lazPerf;
}

type EmbindImport = (...args: number[]) => unknown;

async function instantiateWithRawGetPoint(create: (opts?: object) => Promise<LazPerfModule>, require: NodeJS.Require): Promise<LazPerfModule> {
  const { readFileSync } = require('node:fs') as typeof import('node:fs');
  const { dirname, join } = require('node:path') as typeof import('node:path');
  const bytes = readFileSync(join(dirname(require.resolve('laz-perf')), 'laz-perf.wasm')); // not found: plain create()
  let instance: WebAssembly.Instance | undefined;
  const classNames = new Map<number, number>();
  const getPoints: { cls: number; invoker: number; context: number }[] = [];
  const m = await create({
    instantiateWasm(info: { env: Record<string, EmbindImport> }, receive: (i: WebAssembly.Instance, m: WebAssembly.Module) => void) {
      const env = info.env;
      const regClass = env._embind_register_class, regMethod = env._embind_register_class_function;
      // Without these imports there is nothing to note: the module is instantiated as it would be anyway.
      if (typeof regClass === 'function' && typeof regMethod === 'function') {
        // (rawType, …, name, …) and (rawClassType, methodName, argCount, argTypes, signature, invoker, context, …)
        env._embind_register_class = (...a: number[]) => { classNames.set(a[0], a[10]); return regClass(...a); };
        env._embind_register_class_function = (...a: number[]) => {
          if (instance && cString(instance, a[1]) === 'getPoint' && cString(instance, a[4]) === 'viii') getPoints.push({ cls: a[0], invoker: a[5], context: a[6] });
          return regMethod(...a);
        };
      }
      // Synchronously, so that a failure reaches laz-perf's own error path (and the fallback below).
      const module = new WebAssembly.Module(bytes);
      instance = new WebAssembly.Instance(module, info as unknown as WebAssembly.Imports);
      receive(instance, module);
      return instance.exports;
    },
  });
  const table = instance?.exports.__indirect_function_table;
  const found = getPoints.find((g) => cString(instance!, classNames.get(g.cls) ?? 0) === 'ChunkDecoder');
  if (table instanceof WebAssembly.Table && found) {
    const invoke = table.get(found.invoker) as (context: number, self: number, ptr: number) => void;
    m.rawGetPoint = (dec) => {
      const self = (dec as unknown as { $$?: { ptr?: number } }).$$?.ptr;
      if (typeof self !== 'number' || typeof invoke !== 'function') return undefined;
      const ctx = found.context;
      return (ptr) => invoke(ctx, self, ptr);
    };
  }
  return m;
}

function cString(instance: WebAssembly.Instance, ptr: number): string {
  const mem = instance.exports.memory;
  if (!(mem instanceof WebAssembly.Memory) || !ptr) return '';
  const u8 = new Uint8Array(mem.buffer);
  let s = '';
  for (let p = ptr; u8[p] && s.length < 64; p++) s += String.fromCharCode(u8[p]);
  return s;
}

const SUPPORTED_ITEMS: Record<number, number> = { 0: 2, 6: 2, 7: 2, 8: 2, 10: 3, 11: 3, 12: 3, 14: 3 };
const ITEM_NAMES: Record<number, string> = { 0: 'BYTE', 6: 'POINT10', 7: 'GPSTIME11', 8: 'RGB12', 9: 'WAVEPACKET13', 10: 'POINT14', 11: 'RGB14', 12: 'RGBNIR14', 13: 'WAVEPACKET14', 14: 'BYTE14' };

/** Checks the LASzip VLR against what laz-perf can decode. */
export function checkLaszip(h: LasHeader): void {
  const lz = h.laszip!;
  const f = h.path;
  if (lz.compressor !== 2 && lz.compressor !== 3) throw new LasError(f, 'laszip VLR', `compressor ${lz.compressor} is not supported (only chunked LAZ: 2 pointwise-chunked, 3 layered-chunked)`);
  if (lz.coder !== 0) throw new LasError(f, 'laszip VLR', `coder ${lz.coder} is not supported`);
  let size = 0;
  for (const it of lz.items) {
    if (SUPPORTED_ITEMS[it.type] !== it.version) throw new LasError(f, 'laszip VLR', `item ${ITEM_NAMES[it.type] ?? it.type} version ${it.version} is not supported by laz-perf`);
    size += it.size;
  }
  if (size !== h.recordLength) throw new LasError(f, 'laszip VLR', `items total ${size} bytes but the record length is ${h.recordLength}`);
  if (lz.chunkSize === 0) throw new LasError(f, 'laszip VLR', 'chunk size is 0');
}

/** Read and validate the chunk table. Reads only the table, never the point data. */
export async function readChunkTable(fh: FileHandle, h: LasHeader): Promise<LazChunk[]> {
  const f = h.path;
  const lz = h.laszip!;
  const variable = lz.chunkSize === 0xffffffff;
  const dataStart = h.offsetToPointData + 8;
  if (h.pointCount === 0) return [];
  if (dataStart > h.fileSize) throw new LasError(f, 'chunk table', 'file ends before the chunk table offset');
  const ptr = new DataView((await readExact(fh, h.offsetToPointData, 8, f, 'chunk table offset')).buffer);
  let tableOffset = Number(ptr.getBigInt64(0, true));
  if (tableOffset === -1) {
    // the writer could not seek back: the offset is the last 8 bytes of the file
    const tail = new DataView((await readExact(fh, h.fileSize - 8, 8, f, 'chunk table offset')).buffer);
    tableOffset = Number(tail.getBigInt64(0, true));
  }
  const end = h.evlrStart > dataStart ? Math.min(h.evlrStart, h.fileSize) : h.fileSize;
  if (!(tableOffset >= dataStart && tableOffset + 8 <= end)) {
    throw new LasError(f, 'chunk table', `bad chunk table: offset ${tableOffset} is outside the point data (${dataStart}..${end}); the file may be truncated or was written without a chunk table`);
  }
  const pre = new DataView((await readExact(fh, tableOffset, 8, f, 'chunk table')).buffer);
  const version = pre.getUint32(0, true);
  const n = pre.getUint32(4, true);
  if (version !== 0) throw new LasError(f, 'chunk table', `bad chunk table: version ${version}`);
  const dataBytes = tableOffset - dataStart;
  if (n === 0 || n > dataBytes || n > h.pointCount) throw new LasError(f, 'chunk table', `bad chunk table: ${n} chunks for ${h.pointCount} points in ${dataBytes} bytes`);
  if (!variable && n !== Math.ceil(h.pointCount / lz.chunkSize)) {
    throw new LasError(f, 'pointCount', `header says ${h.pointCount} points but the chunk table has ${n} chunks of ${lz.chunkSize}`);
  }
  const avail = end - (tableOffset + 8);
  const want = Math.min(avail, n * 2 * 10 + 16);
  const comp = await readExact(fh, tableOffset + 8, want, f, 'chunk table');
  const t = decodeChunkTable(comp, n, variable);
  if (t.consumed > want + 4) throw new LasError(f, 'chunk table', 'bad chunk table: compressed table is truncated');
  const chunks: LazChunk[] = [];
  let off = dataStart, total = 0;
  for (let i = 0; i < n; i++) {
    const bytes = t.bytes[i]!;
    const points = variable ? t.points[i]! : Math.min(lz.chunkSize, h.pointCount - i * lz.chunkSize);
    if (bytes <= 0 || off + bytes > tableOffset) throw new LasError(f, 'chunk table', `bad chunk table: chunk ${i} (${bytes} bytes at ${off}) runs past the chunk table at ${tableOffset}`);
    if (points <= 0) throw new LasError(f, 'chunk table', `bad chunk table: chunk ${i} has ${points} points`);
    chunks.push({ offset: off, bytes, points });
    off += bytes;
    total += points;
  }
  if (total !== h.pointCount) throw new LasError(f, 'pointCount', `header says ${h.pointCount} points but the chunk table holds ${total}`);
  return chunks;
}

/**
 * Streams one LAZ file: one chunk's compressed bytes in memory at a time, decoded by laz-perf's ChunkDecoder
 * into a reusable wasm output buffer of at most `maxPoints` records.
 */
export class LazChunkReader {
  private inPtr = 0; private inCap = 0;
  private outPtr = 0; private outCap = 0;
  private readonly lo: number[] = [];
  private readonly hi: number[] = [];
  private readonly checkBounds: boolean;
  constructor(private readonly m: LazPerfModule, private readonly fh: FileHandle, private readonly h: LasHeader, checkBounds = true) {
    // Integer-grid bounds from the header, widened by the extent on each side: decoded garbage lands far outside.
    let ok = checkBounds;
    for (let k = 0; k < 3; k++) {
      const a = (h.min[k]! - h.offset[k]!) / h.scale[k]!, b = (h.max[k]! - h.offset[k]!) / h.scale[k]!;
      const lo = Math.min(a, b), hi = Math.max(a, b);
      if (!Number.isFinite(lo) || !Number.isFinite(hi) || h.min[k]! > h.max[k]!) ok = false;
      const m = (hi - lo) + 1000;
      this.lo[k] = lo - m; this.hi[k] = hi + m;
    }
    if (h.min.every((v, k) => v === 0 && h.max[k] === 0)) ok = false;
    this.checkBounds = ok;
  }

  private validate(data: Uint8Array, n: number, ci: number): void {
    const dv = new DataView(data.buffer, data.byteOffset, data.byteLength);
    const rl = this.h.recordLength;
    let bad = 0;
    for (let i = 0, p = 0; i < n; i++, p += rl) {
      const x = dv.getInt32(p, true), y = dv.getInt32(p + 4, true), z = dv.getInt32(p + 8, true);
      if (x < this.lo[0]! || x > this.hi[0]! || y < this.lo[1]! || y > this.hi[1]! || z < this.lo[2]! || z > this.hi[2]!) bad++;
    }
    if (bad > 0) {
      throw new LasError(this.h.path, `laz chunk ${ci}`, `corrupt LAZ chunk: ${bad} of ${n} decoded points lie far outside the header bounds (open with { checkBounds: false } if the header bounds are wrong)`);
    }
  }

  async *records(chunks: LazChunk[], maxPoints: number, reuse = false): AsyncGenerator<{ count: number; data: Uint8Array }> {
    const { m, h } = this;
    const rl = h.recordLength;
    const batch = Math.max(1, Math.min(maxPoints, Math.floor((256 * 1024 * 1024) / rl)));
    // With `reuse`, one buffer for the compressed chunks and one for the decoded batches.
    let compBuf: Uint8Array | undefined, outBuf: Uint8Array | undefined;
    try {
      for (const [ci, c] of chunks.entries()) {
        if (reuse && (!compBuf || compBuf.length < c.bytes)) compBuf = new Uint8Array(Math.max(c.bytes, 2 * (compBuf?.length ?? 0)));
        const comp = await readExact(this.fh, c.offset, c.bytes, h.path, `laz chunk ${ci}`, 'file is truncated inside a LAZ chunk', compBuf);
        const pad = 64; // the arithmetic decoder may read a few bytes ahead
        if (this.inCap < c.bytes + pad) {
          if (this.inPtr) m._free(this.inPtr);
          this.inCap = Math.max(c.bytes + pad, this.inCap * 2);
          this.inPtr = m._malloc(this.inCap);
          if (!this.inPtr) throw new LasError(h.path, `laz chunk ${ci}`, 'out of wasm memory');
        }
        if (h.laszip!.compressor === 3 && c.bytes >= rl + 4) {
          // layered chunks: raw first point, then the U32 number of points in the chunk
          const cnt = new DataView(comp.buffer, comp.byteOffset + rl, 4).getUint32(0, true);
          if (cnt !== c.points) throw new LasError(h.path, `laz chunk ${ci}`, `corrupt LAZ chunk: it holds ${cnt} points, the chunk table says ${c.points}`);
        }
        m.HEAPU8.set(comp, this.inPtr);
        m.HEAPU8.fill(0, this.inPtr + c.bytes, this.inPtr + c.bytes + pad);
        const dec = new m.ChunkDecoder();
        try {
          dec.open(h.pointFormat, rl, this.inPtr);
          const getPoint = m.rawGetPoint?.(dec);
          let left = c.points;
          while (left > 0) {
            const n = Math.min(left, batch);
            if (this.outCap < n * rl) {
              if (this.outPtr) m._free(this.outPtr);
              this.outCap = n * rl;
              this.outPtr = m._malloc(this.outCap);
              if (!this.outPtr) throw new LasError(h.path, `laz chunk ${ci}`, 'out of wasm memory');
            }
            try {
              if (getPoint) for (let i = 0, p = this.outPtr; i < n; i++, p += rl) getPoint(p);
              else for (let i = 0, p = this.outPtr; i < n; i++, p += rl) dec.getPoint(p);
            } catch (e) {
              throw new LasError(h.path, `laz chunk ${ci}`, `corrupt LAZ chunk: ${(e as Error).message ?? e}`);
            }
            // HEAPU8 may have been replaced by a memory growth: read it after decoding
            let data: Uint8Array;
            if (reuse) {
              if (!outBuf || outBuf.length < n * rl) outBuf = new Uint8Array(n * rl);
              data = outBuf.subarray(0, n * rl);
              data.set(m.HEAPU8.subarray(this.outPtr, this.outPtr + n * rl));
            } else data = m.HEAPU8.slice(this.outPtr, this.outPtr + n * rl);
            if (this.checkBounds) this.validate(data, n, ci);
            left -= n;
            yield { count: n, data };
          }
        } finally {
          dec.delete();
        }
      }
    } finally {
      this.free();
    }
  }

  free(): void {
    if (this.inPtr) this.m._free(this.inPtr);
    if (this.outPtr) this.m._free(this.outPtr);
    this.inPtr = this.outPtr = this.inCap = this.outCap = 0;
  }
}
