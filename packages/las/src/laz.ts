import type { FileHandle } from 'node:fs/promises';
import { createRequire } from 'node:module';
import { LasError, lasWarning } from './errors.ts';
import { readExact, type LasHeader, type LaszipItem } from './header.ts';
import { pointFormatSize } from './formats.ts';
import { decodeChunkTable } from './chunktable.ts';
import { V1StreamDecoder, V1_ITEMS } from './lazv1.ts';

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
    lazPerf = withoutGlueHandlers(() => instantiateWithRawGetPoint(mod.createLazPerf, require))
      .catch(() => withoutGlueHandlers(() => mod.createLazPerf()));
  }
  return lazPerf;
}

const GLUE_EVENTS = ['uncaughtException', 'unhandledRejection'] as const;

/**
 * laz-perf's emscripten glue, when it starts in Node, installs process handlers for uncaught exceptions
 * and unhandled rejections that rethrow: from then on any error anywhere in the process makes Node print
 * the whole minified glue and exit with 7. It installs them synchronously as the factory starts, so the
 * listeners that appeared during that call are the glue's: they are removed at once (in every thread that
 * loads laz-perf: the main thread, ingest and kernel workers).
 */
function withoutGlueHandlers<T>(create: () => Promise<T>): Promise<T> {
  type Listener = (...args: unknown[]) => void;
  const listeners = (e: string): Listener[] => process.listeners(e as 'uncaughtException') as Listener[];
  const before = GLUE_EVENTS.map((e) => new Set(listeners(e)));
  try {
    return create();
  } finally {
    GLUE_EVENTS.forEach((e, i) => {
      for (const l of listeners(e)) if (!before[i]!.has(l)) process.removeListener(e, l);
    });
  }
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

/** Item versions laz-perf's ChunkDecoder decodes; LASzip 1.x's version 1 items are decoded by lazv1.ts. */
const LAZPERF_ITEMS: Record<number, number> = { 0: 2, 6: 2, 7: 2, 8: 2, 10: 3, 11: 3, 12: 3, 14: 3 };
const ITEM_NAMES: Record<number, string> = { 0: 'BYTE', 6: 'POINT10', 7: 'GPSTIME11', 8: 'RGB12', 9: 'WAVEPACKET13', 10: 'POINT14', 11: 'RGB14', 12: 'RGBNIR14', 13: 'WAVEPACKET14', 14: 'BYTE14' };
const POINTWISE = 1, LAYERED = 3;
const VARIABLE_CHUNKS = 0xffffffff;

/**
 * No LAZ coder packs more points than this into a byte (1 M identical points take 330–570 points per byte):
 * a chunk table or header that claims more is corrupt, and decoding it would take hours.
 */
const MAX_POINTS_PER_BYTE = 4096;

/**
 * The items LASzip writes for a point format, in order (laz-perf's ChunkDecoder derives them from the point
 * format alone, so a LASzip VLR that says otherwise cannot be decoded by it: it would read garbage, or
 * allocate gigabytes for layers that are not there).
 */
function itemsFor(pdrf: number, extra: number): number[] {
  const it: number[] = pdrf <= 5 ? [6] : [10];
  if (pdrf <= 5) {
    if (pdrf === 1 || pdrf >= 3) it.push(7);
    if (pdrf === 2 || pdrf === 3 || pdrf === 5) it.push(8);
    if (pdrf >= 4) it.push(9);
  } else {
    if (pdrf === 7) it.push(11);
    if (pdrf === 8 || pdrf === 10) it.push(12);
    if (pdrf === 9 || pdrf === 10) it.push(13);
  }
  if (extra > 0) it.push(pdrf <= 5 ? 0 : 14);
  return it;
}

/** Layers of a layered (v3) chunk per item: POINT14's nine streams, RGB, RGB + NIR, one per extra byte. */
function layerCount(items: LaszipItem[]): number {
  return items.reduce((n, it) => n + (it.type === 10 ? 9 : it.type === 12 ? 2 : it.type === 14 ? it.size : 1), 0);
}

/** Item version 1 (LASzip 1.x) or the versions laz-perf decodes. */
function usesV1(h: LasHeader): boolean {
  return h.laszip!.items.every((it) => it.version === 1);
}

/** Checks the LASzip VLR against what can be decoded. */
export function checkLaszip(h: LasHeader): void {
  const lz = h.laszip!;
  const f = h.path;
  if (lz.compressor < POINTWISE || lz.compressor > LAYERED) {
    throw new LasError(f, 'laszip VLR', `compressor ${lz.compressor} is not supported (1 pointwise, 2 pointwise-chunked, 3 layered-chunked)`);
  }
  if (lz.coder !== 0) throw new LasError(f, 'laszip VLR', `coder ${lz.coder} is not supported`);
  const v1 = usesV1(h) && lz.compressor !== LAYERED;
  const names = (types: number[]): string => types.map((t) => ITEM_NAMES[t] ?? t).join(' + ');
  const extra = h.recordLength - pointFormatSize(h.pointFormat);
  const want = itemsFor(h.pointFormat, extra);
  if (lz.items.map((it) => it.type).join() !== want.join()) {
    throw new LasError(f, 'laszip VLR', `items ${names(lz.items.map((it) => it.type))} do not match point format ${h.pointFormat} with ${h.recordLength}-byte records (${names(want)})`);
  }
  // PDRF 6-10 exist only layered (compressor 3), PDRF 0-5 only pointwise (1) or pointwise-chunked (2)
  if ((h.pointFormat >= 6) !== (lz.compressor === LAYERED)) {
    throw new LasError(f, 'laszip VLR', `compressor ${lz.compressor} cannot hold point format ${h.pointFormat} (${h.pointFormat >= 6 ? 'layered, 3' : 'pointwise, 1 or 2'})`);
  }
  let size = 0;
  for (const it of lz.items) {
    const ok = v1 ? V1_ITEMS.has(it.type) : LAZPERF_ITEMS[it.type] === it.version;
    if (!ok) throw new LasError(f, 'laszip VLR', `item ${ITEM_NAMES[it.type] ?? it.type} version ${it.version} is not supported${v1 ? ' (LASzip 1.x item versions: POINT10, GPSTIME11, RGB12 and BYTE)' : ''}`);
    if (it.size === 0) throw new LasError(f, 'laszip VLR', `item ${ITEM_NAMES[it.type] ?? it.type} has size 0`);
    size += it.size;
  }
  if (size !== h.recordLength) throw new LasError(f, 'laszip VLR', `items total ${size} bytes but the record length is ${h.recordLength}`);
  if (lz.chunkSize === 0 && lz.compressor !== POINTWISE) throw new LasError(f, 'laszip VLR', 'chunk size is 0');
}

/** Where the point data ends: at the first EVLR or the end of the file. */
function lazDataEnd(h: LasHeader): number {
  return h.evlrStart > h.offsetToPointData ? Math.min(h.evlrStart, h.fileSize) : h.fileSize;
}

function noPointData(h: LasHeader): LazChunk[] {
  h.warnings.push(lasWarning(h.path, 'pointCount', `header says ${h.headerPointCount} points but the file holds no point data after offset ${h.offsetToPointData}: reading 0 points`));
  h.pointCount = 0;
  return [];
}

function checkDensity(h: LasHeader, points: number, bytes: number, what: string): void {
  if (points > bytes * MAX_POINTS_PER_BYTE) {
    throw new LasError(h.path, what === 'pointwise data' ? 'pointCount' : 'chunk table', `${what} claims ${points} points in ${bytes} bytes, more than LAZ can pack`);
  }
}

/**
 * The chunks of the point data, from the chunk table. Reads only the table, never the point data.
 * Pointwise files (LASzip 1.x) have no table: their point data is one stream, read as one chunk; so is a
 * chunked file whose table is missing or unreadable when it holds a single chunk (the chunk size is fixed
 * and not below the point count), with a warning.
 */
export async function readChunkTable(fh: FileHandle, h: LasHeader): Promise<LazChunk[]> {
  const lz = h.laszip!;
  if (h.pointCount === 0) return [];
  const end = lazDataEnd(h);
  if (end <= h.offsetToPointData) return noPointData(h);
  if (lz.compressor === POINTWISE) {
    const bytes = end - h.offsetToPointData;
    checkDensity(h, h.pointCount, bytes, 'pointwise data');
    return [{ offset: h.offsetToPointData, bytes, points: h.pointCount }];
  }
  try {
    return await chunkTable(fh, h, end);
  } catch (e) {
    const single = lz.chunkSize !== VARIABLE_CHUNKS && h.pointCount <= lz.chunkSize;
    if (!(e instanceof LasError) || e.field !== 'chunk table' || !single || end < h.offsetToPointData + 8 + h.recordLength) throw e;
    h.warnings.push(lasWarning(h.path, 'chunk table', `${e.problem}; the ${h.pointCount} points fit one chunk: decoding it sequentially`));
    const offset = h.offsetToPointData + 8;
    return [{ offset, bytes: end - offset, points: h.pointCount }];
  }
}

async function chunkTable(fh: FileHandle, h: LasHeader, end: number): Promise<LazChunk[]> {
  const f = h.path;
  const lz = h.laszip!;
  const variable = lz.chunkSize === VARIABLE_CHUNKS;
  const dataStart = h.offsetToPointData + 8;
  if (dataStart > end) throw new LasError(f, 'chunk table', 'bad chunk table: the point data ends before the chunk table offset');
  const ptr = new DataView((await readExact(fh, h.offsetToPointData, 8, f, 'chunk table offset')).buffer);
  let tableOffset = Number(ptr.getBigInt64(0, true));
  if (tableOffset === -1 || tableOffset === 0) {
    // the writer could not seek back: the offset is the last 8 bytes of the file
    const tail = new DataView((await readExact(fh, h.fileSize - 8, 8, f, 'chunk table offset')).buffer);
    tableOffset = Number(tail.getBigInt64(0, true));
  }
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
    checkDensity(h, points, bytes, `chunk ${i}`);
    chunks.push({ offset: off, bytes, points });
    off += bytes;
    total += points;
  }
  if (total !== h.pointCount) throw new LasError(f, 'pointCount', `header says ${h.pointCount} points but the chunk table holds ${total}`);
  return chunks;
}

/**
 * A layered chunk is its first record raw, the U32 number of points, a U32 size per layer, then the layers:
 * counts and sizes that disagree with the chunk are corruption (and would make laz-perf allocate whatever
 * the garbage says).
 */
function checkLayers(h: LasHeader, comp: Uint8Array, c: LazChunk, ci: number): void {
  const rl = h.recordLength;
  const layers = layerCount(h.laszip!.items);
  const head = rl + 4 + 4 * layers;
  if (c.points > 1 && comp.length < head) throw new LasError(h.path, `laz chunk ${ci}`, `corrupt LAZ chunk: ${comp.length} bytes cannot hold the first record and ${layers} layer sizes`);
  if (comp.length < rl + 4) return;
  const dv = new DataView(comp.buffer, comp.byteOffset, comp.length);
  const cnt = dv.getUint32(rl, true);
  if (cnt !== c.points) throw new LasError(h.path, `laz chunk ${ci}`, `corrupt LAZ chunk: it holds ${cnt} points, the chunk table says ${c.points}`);
  if (comp.length < head) return;
  let sum = 0;
  for (let k = 0; k < layers; k++) sum += dv.getUint32(rl + 4 + 4 * k, true);
  if (head + sum > comp.length) throw new LasError(h.path, `laz chunk ${ci}`, `corrupt LAZ chunk: its layers claim ${sum} bytes, the chunk holds ${comp.length - head}`);
}

/** What a laz-perf failure says: a C++ exception arrives as a number, an abort as a RuntimeError. */
function decoderMessage(e: unknown): string {
  if (e instanceof LasError) return e.problem;
  const m = e instanceof Error ? e.message : String(e);
  return /Exception catching is disabled|^\d+$/.test(m) ? 'laz-perf could not decode it' : m.split('\n')[0]!.slice(0, 200);
}

/**
 * Streams one LAZ file: one chunk's compressed bytes in memory at a time, decoded into a reusable output
 * buffer of at most `maxPoints` records — by laz-perf's ChunkDecoder (item versions 2 and 3, in wasm
 * memory), or by lazv1.ts for LASzip 1.x files.
 *
 * Corruption shows as what really signals it: chunk tables that disagree with the counts (readChunkTable),
 * layered chunks whose own count disagrees, the decoder failing, a version-1 stream that ends before its
 * points. Points outside the header bounds are no sign of it: real files carry stale bounds.
 */
export class LazChunkReader {
  private inPtr = 0; private inCap = 0;
  private outPtr = 0; private outCap = 0;
  constructor(private readonly m: LazPerfModule, private readonly fh: FileHandle, private readonly h: LasHeader) {}

  async *records(chunks: LazChunk[], maxPoints: number, reuse = false): AsyncGenerator<{ count: number; data: Uint8Array }> {
    const { h } = this;
    const rl = h.recordLength;
    const batch = Math.max(1, Math.min(maxPoints, Math.floor((256 * 1024 * 1024) / rl)));
    const v1 = usesV1(h);
    // With `reuse`, one buffer for the compressed chunks and one for the decoded batches.
    let compBuf: Uint8Array | undefined;
    const out = { buf: undefined as Uint8Array | undefined };
    try {
      for (const [ci, c] of chunks.entries()) {
        if (reuse && (!compBuf || compBuf.length < c.bytes)) compBuf = new Uint8Array(Math.max(c.bytes, 2 * (compBuf?.length ?? 0)));
        const comp = await readExact(this.fh, c.offset, c.bytes, h.path, `laz chunk ${ci}`, 'file is truncated inside a LAZ chunk', compBuf);
        if (c.bytes < rl) throw new LasError(h.path, `laz chunk ${ci}`, `corrupt LAZ chunk: ${c.bytes} bytes cannot hold its first ${rl}-byte record`);
        yield* v1 ? this.decodeV1(comp, c, ci, batch, reuse, out) : this.decodeLazPerf(comp, c, ci, batch, reuse, out);
      }
    } finally {
      this.free();
    }
  }

  private batchBuffer(n: number, reuse: boolean, out: { buf?: Uint8Array }): Uint8Array {
    const len = n * this.h.recordLength;
    if (!reuse) return new Uint8Array(len);
    if (!out.buf || out.buf.length < len) out.buf = new Uint8Array(len);
    return out.buf.subarray(0, len);
  }

  private *decodeV1(comp: Uint8Array, c: LazChunk, ci: number, batch: number, reuse: boolean, out: { buf?: Uint8Array }): Generator<{ count: number; data: Uint8Array }> {
    const { h } = this;
    const rl = h.recordLength;
    const dec = new V1StreamDecoder(comp, h.laszip!.items, rl);
    let done = 0;
    while (done < c.points) {
      const n = Math.min(c.points - done, batch);
      const data = this.batchBuffer(n, reuse, out);
      for (let i = 0, p = 0; i < n; i++, p += rl) dec.next(data, p);
      // the coder reads zeros past the end: a stream that needed them ended before its points
      if (dec.position > comp.length) {
        throw new LasError(h.path, `laz chunk ${ci}`, `corrupt LAZ data: the compressed stream of ${comp.length} bytes ends before its ${c.points} points (truncated file?)`);
      }
      done += n;
      yield { count: n, data };
    }
  }

  private *decodeLazPerf(comp: Uint8Array, c: LazChunk, ci: number, batch: number, reuse: boolean, out: { buf?: Uint8Array }): Generator<{ count: number; data: Uint8Array }> {
    const { m, h } = this;
    const rl = h.recordLength;
    const pad = 64; // the arithmetic decoder may read a few bytes ahead
    if (this.inCap < c.bytes + pad) {
      if (this.inPtr) m._free(this.inPtr);
      this.inCap = Math.max(c.bytes + pad, this.inCap * 2);
      this.inPtr = m._malloc(this.inCap);
      if (!this.inPtr) throw new LasError(h.path, `laz chunk ${ci}`, 'out of wasm memory');
    }
    if (h.laszip!.compressor === LAYERED) checkLayers(h, comp, c, ci);
    m.HEAPU8.set(comp, this.inPtr);
    m.HEAPU8.fill(0, this.inPtr + c.bytes, this.inPtr + c.bytes + pad);
    const dec = new m.ChunkDecoder();
    try {
      try {
        dec.open(h.pointFormat, rl, this.inPtr);
      } catch (e) {
        throw new LasError(h.path, `laz chunk ${ci}`, `corrupt LAZ chunk: ${decoderMessage(e)}`);
      }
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
          throw new LasError(h.path, `laz chunk ${ci}`, `corrupt LAZ chunk: ${decoderMessage(e)}`);
        }
        // HEAPU8 may have been replaced by a memory growth: read it after decoding
        const data = this.batchBuffer(n, reuse, out);
        data.set(m.HEAPU8.subarray(this.outPtr, this.outPtr + n * rl));
        left -= n;
        yield { count: n, data };
      }
    } finally {
      dec.delete();
    }
  }

  free(): void {
    if (this.inPtr) this.m._free(this.inPtr);
    if (this.outPtr) this.m._free(this.outPtr);
    this.inPtr = this.outPtr = this.inCap = this.outCap = 0;
  }
}
