import { open, rename, unlink, type FileHandle } from 'node:fs/promises';
import type { CrsInfo, PointChunk, Vlr } from './types.ts';
import { LasError } from './errors.ts';
import { dimensionsFor, extraByteSize, pointFormatSize, serializeExtraBytes, writeCString, type ExtraByteDescriptor } from './formats.ts';
import { encodeRecords, type RecordLayout } from './records.ts';
import type { LasHeader } from './header.ts';
import { readHeader } from './read-header.ts';

export interface WriterOptions {
  pointFormat: number;
  /** Default '1.4'. '1.2' only for PDRF 0-3. */
  version?: '1.2' | '1.4';
  scale: [number, number, number];
  offset: [number, number, number];
  extraBytes?: ExtraByteDescriptor[];
  crs?: CrsInfo;
  /** Extra VLRs to write (extended ones become EVLRs in 1.4). laszip, extra-bytes and copc VLRs are dropped; CRS VLRs too when `crs` is given. */
  vlrs?: Vlr[];
  /** Default: true when the path ends in .laz. */
  compress?: boolean;
  systemIdentifier?: string;
  generatingSoftware?: string;
  /** Bits to OR into the global encoding (e.g. 1 = adjusted standard GPS time). */
  globalEncoding?: number;
  fileSourceId?: number;
  creationDay?: number;
  creationYear?: number;
  /** LAZ chunk size (points), passed to the encoder. Default 50,000. */
  lazChunkSize?: number;
  /**
   * Compress LAZ chunks elsewhere (e.g. on worker threads, with @vantage/laz-encode's LazEncoder built for
   * the same point format, record length and chunk size): gets one chunk's records (owned by the callee)
   * and resolves to the compressed chunk. Up to `lazInflight` chunks are compressed at once; they are
   * written in order.
   */
  compressChunk?: (records: Uint8Array, count: number) => Promise<Uint8Array>;
  /** Chunks compressed concurrently with `compressChunk`. Default 4. */
  lazInflight?: number;
}

export interface PointWriter {
  /** Layout of the records this writer expects (use with encodeRecords / decodeRecords). */
  readonly layout: RecordLayout;
  writeChunk(c: PointChunk): Promise<void>;
  /** Raw records in this writer's layout (`layout.recordLength` bytes each). */
  writeRecords(data: Uint8Array, count: number): Promise<void>;
  /** After the last write: compress and write everything still buffered, so that close() only finishes the file. */
  drain(): Promise<void>;
  /** Finish: header, chunk table, EVLRs, atomic rename. Returns the header of the written file. */
  close(): Promise<LasHeader>;
  /** Drop the temporary file. */
  abort(): Promise<void>;
}

export interface LazEncoderLike {
  laszipVlr(): Vlr;
  compressChunk(records: Uint8Array, count: number): Uint8Array;
  chunkTable(chunks: { bytes: number; points: number }[]): Uint8Array;
}

export async function loadLazEncoder(path: string, pf: number, rl: number, chunkSize: number): Promise<LazEncoderLike> {
  let mod: { LazEncoder?: new (pf: number, rl: number, o?: { chunkSize?: number }) => LazEncoderLike };
  try {
    mod = (await import('@vantage/laz-encode')) as typeof mod;
  } catch (e) {
    throw new LasError(path, 'compress', `LAZ output needs @vantage/laz-encode, which could not be loaded: ${(e as Error).message}`);
  }
  if (typeof mod.LazEncoder !== 'function') throw new LasError(path, 'compress', '@vantage/laz-encode does not export LazEncoder');
  return new mod.LazEncoder(pf, rl, { chunkSize });
}

const enc = new TextEncoder();

function geoKeyVlr(epsg: number, vertical?: number): Vlr {
  const geographic = (epsg >= 4000 && epsg < 5000);
  const keys: [number, number, number, number][] = [[1024, 0, 1, geographic ? 2 : 1], [1025, 0, 1, 1]];
  keys.push(geographic ? [2048, 0, 1, epsg] : [3072, 0, 1, epsg]);
  if (vertical) keys.push([4096, 0, 1, vertical]);
  const a = new Uint16Array(4 + 4 * keys.length);
  a.set([1, 1, 0, keys.length]);
  keys.forEach((k, i) => a.set(k, 4 + 4 * i));
  const data = new Uint8Array(a.length * 2);
  const dv = new DataView(data.buffer);
  a.forEach((v, i) => dv.setUint16(2 * i, v, true));
  return { userId: 'LASF_Projection', recordId: 34735, description: 'GeoTIFF GeoKeyDirectoryTag', data, extended: false };
}

/** Header size of the LAS versions written: 1.2 and 1.4. */
export const HEADER_SIZE = { 2: 227, 4: 375 } as const;

/**
 * The VLRs and EVLRs of the file: the caller's, less those the writer makes itself (laszip, extra bytes,
 * COPC; the CRS ones when `crs` is given), then the CRS (WKT, GeoTIFF keys) and extra-bytes VLRs. The
 * laszip VLR is added by the writer when it compresses.
 */
export function fileVlrs(opts: WriterOptions, minor: 2 | 4, extraBytes: ExtraByteDescriptor[]): { vlrs: Vlr[]; evlrs: Vlr[]; globalEncoding: number } {
  const crs = opts.crs;
  const dropCrs = !!crs;
  const keep = (opts.vlrs ?? []).filter((v) => !(
    (v.userId === 'laszip encoded' && v.recordId === 22204) || (v.userId === 'LASF_Spec' && v.recordId === 4) || v.userId === 'copc' ||
    (dropCrs && ((v.userId === 'LASF_Projection' && [2111, 2112, 34735, 34736, 34737].includes(v.recordId)) || (v.userId === 'liblas' && v.recordId === 2112)))
  ));
  const vlrs: Vlr[] = [];
  const evlrs: Vlr[] = [];
  for (const v of keep) {
    if ((v.extended || v.data.length > 65535) && minor === 4) evlrs.push(v);
    else if (v.data.length <= 65535) vlrs.push(v);
  }
  let globalEncoding = opts.globalEncoding ?? 0;
  if (crs?.wkt) {
    const wkt = enc.encode(crs.wkt + '\0');
    const v: Vlr = { userId: 'LASF_Projection', recordId: 2112, description: 'OGC WKT', data: wkt, extended: false };
    if (wkt.length > 65535) { if (minor === 4) evlrs.push({ ...v, extended: true }); } else vlrs.push(v);
    if (minor === 4) globalEncoding |= 16;
  }
  if (crs?.epsg && (!crs.wkt || minor < 4)) vlrs.push(geoKeyVlr(crs.epsg, crs.verticalEpsg));
  if (extraBytes.length) vlrs.push({ userId: 'LASF_Spec', recordId: 4, description: 'Extra Bytes', data: serializeExtraBytes(extraBytes), extended: false });
  return { vlrs, evlrs, globalEncoding };
}

/**
 * What the header counts over the records written: points, points by return, integer bounds. Filled from
 * encoded records (`add`) or, for a counting pass that does not encode, from the columns (`addColumns`):
 * both count the same, since the return number is masked to the bits the record keeps.
 */
export class RecordStats {
  count = 0;
  readonly byReturn = new Array<number>(15).fill(0);
  minX = Infinity; minY = Infinity; minZ = Infinity;
  maxX = -Infinity; maxY = -Infinity; maxZ = -Infinity;
  private readonly retMask: number;

  constructor(pointFormat: number, private readonly recordLength: number) {
    this.retMask = pointFormat >= 6 ? 15 : 7;
  }

  add(data: Uint8Array, n: number): void {
    const rl = this.recordLength;
    const dv = new DataView(data.buffer, data.byteOffset, n * rl);
    for (let i = 0, p = 0; i < n; i++, p += rl) {
      const x = dv.getInt32(p, true), y = dv.getInt32(p + 4, true), z = dv.getInt32(p + 8, true);
      if (x < this.minX) this.minX = x; if (x > this.maxX) this.maxX = x;
      if (y < this.minY) this.minY = y; if (y > this.maxY) this.maxY = y;
      if (z < this.minZ) this.minZ = z; if (z > this.maxZ) this.maxZ = z;
      const r = data[p + 14]! & this.retMask;
      if (r >= 1 && r <= 15) this.byReturn[r - 1]++;
    }
    this.count += n;
  }

  /** The points `idx` of the columns (all `n` when `idx` is null), as `add` would count their records. */
  addColumns(X: Int32Array, Y: Int32Array, Z: Int32Array, returnNumber: ArrayLike<number> | undefined, idx: Uint32Array | null, n: number): void {
    const m = this.retMask;
    for (let j = 0; j < n; j++) {
      const i = idx ? idx[j]! : j;
      const x = X[i]!, y = Y[i]!, z = Z[i]!;
      if (x < this.minX) this.minX = x; if (x > this.maxX) this.maxX = x;
      if (y < this.minY) this.minY = y; if (y > this.maxY) this.maxY = y;
      if (z < this.minZ) this.minZ = z; if (z > this.maxZ) this.maxZ = z;
      const r = returnNumber ? returnNumber[i]! & m : 0;
      if (r >= 1 && r <= 15) this.byReturn[r - 1]++;
    }
    this.count += n;
  }

  /** Whether two counts agree on everything the header holds. */
  sameAs(o: RecordStats): boolean {
    if (this.count !== o.count || this.byReturn.some((v, k) => v !== o.byReturn[k])) return false;
    return this.count === 0 || (this.minX === o.minX && this.minY === o.minY && this.minZ === o.minZ && this.maxX === o.maxX && this.maxY === o.maxY && this.maxZ === o.maxZ);
  }
}

/** The placeholder-then-patched file: sequential writes at `pos`, positioned patches, atomic rename on finish. */
class TempFile {
  pos = 0;

  private constructor(readonly path: string, readonly tmp: string, private readonly fh: FileHandle) {}

  static async create(path: string): Promise<TempFile> {
    const tmp = `${path}.tmp-${process.pid}`;
    return new TempFile(path, tmp, await open(tmp, 'w'));
  }

  async write(b: Uint8Array): Promise<void> {
    let done = 0;
    while (done < b.length) {
      const { bytesWritten } = await this.fh.write(b, done, b.length - done, this.pos + done);
      done += bytesWritten;
    }
    this.pos += b.length;
  }

  async patch(b: Uint8Array, at: number): Promise<void> {
    await this.fh.write(b, 0, b.length, at);
  }

  /** Close and move into place. */
  async publish(): Promise<void> {
    await this.fh.close();
    await rename(this.tmp, this.path);
  }

  /** Close and remove. */
  async discard(): Promise<void> {
    try { await this.fh.close(); } catch { /* already closed */ }
    try { await unlink(this.tmp); } catch { /* gone */ }
  }
}

/**
 * LAZ chunks of `chunkSize` records: records are gathered until a chunk is full, then compressed here or by
 * `compressChunk` (up to `maxInflight` at once) and written in order; `sizes` is what the chunk table lists.
 */
class LazChunks {
  readonly sizes: { bytes: number; points: number }[] = [];
  private readonly pending: Uint8Array;
  private pendingCount = 0;
  private readonly inflight: { chunk: Promise<Uint8Array>; points: number }[] = [];

  constructor(
    private readonly encoder: LazEncoderLike, private readonly file: TempFile, private readonly recordLength: number,
    private readonly chunkSize: number, private readonly compressChunk: WriterOptions['compressChunk'], private readonly maxInflight: number,
  ) {
    this.pending = new Uint8Array(chunkSize * recordLength);
  }

  async add(bytes: Uint8Array): Promise<void> {
    const rl = this.recordLength;
    let off = 0;
    while (off < bytes.length) {
      const take = Math.min(bytes.length - off, (this.chunkSize - this.pendingCount) * rl);
      this.pending.set(bytes.subarray(off, off + take), this.pendingCount * rl);
      this.pendingCount += take / rl;
      off += take;
      if (this.pendingCount === this.chunkSize) await this.flush();
    }
  }

  /** Compress what is gathered as a chunk (a short one unless it is full). */
  async flush(): Promise<void> {
    if (this.pendingCount === 0) return;
    const n = this.pendingCount;
    this.pendingCount = 0;
    if (this.compressChunk) {
      const records = this.pending.slice(0, n * this.recordLength);
      const chunk = this.compressChunk(records, n);
      chunk.catch(() => undefined); // awaited in order by writeOldest; do not report it unhandled meanwhile
      this.inflight.push({ chunk, points: n });
      if (this.inflight.length >= this.maxInflight) await this.writeOldest();
      return;
    }
    const c = this.encoder.compressChunk(this.pending.subarray(0, n * this.recordLength), n);
    await this.file.write(c);
    this.sizes.push({ bytes: c.length, points: n });
  }

  /** Wait for the chunks being compressed and write them. */
  async settle(): Promise<void> {
    while (this.inflight.length) await this.writeOldest();
  }

  /** Drop the chunks being compressed (the file is abandoned). */
  async abandon(): Promise<void> {
    await Promise.allSettled(this.inflight.splice(0).map((c) => c.chunk));
  }

  private async writeOldest(): Promise<void> {
    const { chunk, points } = this.inflight.shift()!;
    const c = await chunk;
    await this.file.write(c);
    this.sizes.push({ bytes: c.length, points });
  }
}

/** How the file is laid out, fixed when it is created. */
export interface FileLayout {
  minor: 2 | 4;
  headerSize: number;
  offsetToPointData: number;
  vlrs: Vlr[];
  evlrs: Vlr[];
  globalEncoding: number;
  compressed: boolean;
}

/** The public header block of the finished file. */
export function buildHeader(opts: WriterOptions, f: FileLayout, layout: RecordLayout, st: RecordStats, evlrStart: number): Uint8Array {
  const { minor, headerSize } = f;
  const count = st.count;
  const h = new Uint8Array(headerSize);
  const dv = new DataView(h.buffer);
  h.set([0x4c, 0x41, 0x53, 0x46]);
  dv.setUint16(4, opts.fileSourceId ?? 0, true);
  dv.setUint16(6, f.globalEncoding, true);
  h[24] = 1; h[25] = minor;
  writeCString(h, 26, 32, opts.systemIdentifier ?? 'OTHER');
  writeCString(h, 58, 32, opts.generatingSoftware ?? 'Vantage');
  const now = new Date();
  const doy = Math.floor((Date.UTC(now.getUTCFullYear(), now.getUTCMonth(), now.getUTCDate()) - Date.UTC(now.getUTCFullYear(), 0, 1)) / 86400000) + 1;
  dv.setUint16(90, opts.creationDay ?? doy, true);
  dv.setUint16(92, opts.creationYear ?? now.getUTCFullYear(), true);
  dv.setUint16(94, headerSize, true);
  dv.setUint32(96, f.offsetToPointData, true);
  dv.setUint32(100, f.vlrs.length, true);
  h[104] = layout.pointFormat | (f.compressed ? 0x80 : 0);
  dv.setUint16(105, layout.recordLength, true);
  const legacyOk = layout.pointFormat < 6 && count <= 0xffffffff;
  dv.setUint32(107, legacyOk ? count : 0, true);
  for (let k = 0; k < 5; k++) dv.setUint32(111 + 4 * k, legacyOk ? Math.min(st.byReturn[k]!, 0xffffffff) : 0, true);
  for (let k = 0; k < 3; k++) { dv.setFloat64(131 + 8 * k, opts.scale[k]!, true); dv.setFloat64(155 + 8 * k, opts.offset[k]!, true); }
  const ints: [number, number][] = count ? [[st.minX, st.maxX], [st.minY, st.maxY], [st.minZ, st.maxZ]] : [[0, 0], [0, 0], [0, 0]];
  for (let k = 0; k < 3; k++) {
    const a = ints[k]![0] * opts.scale[k]! + opts.offset[k]!, b = ints[k]![1] * opts.scale[k]! + opts.offset[k]!;
    const lo = count ? Math.min(a, b) : 0, hi = count ? Math.max(a, b) : 0;
    dv.setFloat64(179 + 16 * k, hi, true);
    dv.setFloat64(187 + 16 * k, lo, true);
  }
  if (minor === 4) {
    dv.setBigUint64(227, 0n, true);
    dv.setBigUint64(235, BigInt(f.evlrs.length ? evlrStart : 0), true);
    dv.setUint32(243, f.evlrs.length, true);
    dv.setBigUint64(247, BigInt(count), true);
    for (let k = 0; k < 15; k++) dv.setBigUint64(255 + 8 * k, BigInt(st.byReturn[k]!), true);
  }
  return h;
}

/** A VLR (54-byte header) or an EVLR (60-byte header) with its data. */
export function vlrBytes(v: Vlr, extended: boolean): Uint8Array[] {
  const h = new Uint8Array(extended ? 60 : 54);
  const dv = new DataView(h.buffer);
  writeCString(h, 2, 16, v.userId);
  dv.setUint16(18, v.recordId, true);
  if (extended) dv.setBigUint64(20, BigInt(v.data.length), true);
  else dv.setUint16(20, v.data.length, true);
  writeCString(h, extended ? 28 : 22, 32, v.description);
  return [h, v.data];
}

/**
 * A LAS/LAZ file being written: header placeholder and VLRs first, then the records (LAZ: in chunks), and on
 * close the chunk table, the EVLRs and the real header, then an atomic rename from `<path>.tmp-<pid>`.
 */
class LasFileWriter implements PointWriter {
  private state: 'open' | 'closed' | 'aborted' = 'open';
  private drained = false;
  private readonly stats: RecordStats;

  constructor(
    readonly layout: RecordLayout, private readonly opts: WriterOptions, private readonly f: FileLayout,
    private readonly file: TempFile, private readonly laz: { encoder: LazEncoderLike; chunks: LazChunks } | null,
  ) {
    this.stats = new RecordStats(layout.pointFormat, layout.recordLength);
  }

  private get path(): string {
    return this.file.path;
  }

  writeChunk(c: PointChunk): Promise<void> {
    return this.writeRecords(encodeRecords(this.layout, c), c.count);
  }

  async writeRecords(data: Uint8Array, n: number): Promise<void> {
    const rl = this.layout.recordLength;
    if (this.state !== 'open') throw new LasError(this.path, 'writer', `writer is ${this.state}`);
    if (this.drained && n > 0) throw new LasError(this.path, 'writer', 'writer was drained: no more points can be written');
    if (data.length < n * rl) throw new LasError(this.path, 'writeRecords', `${data.length} bytes < ${n} records of ${rl}`);
    this.stats.add(data, n);
    const bytes = data.subarray(0, n * rl);
    if (!this.laz) await this.file.write(bytes);
    else await this.laz.chunks.add(bytes);
  }

  async drain(): Promise<void> {
    if (this.state !== 'open') throw new LasError(this.path, 'writer', `writer is ${this.state}`);
    this.drained = true; // a LAZ chunk other than the last may not be short
    if (!this.laz) return;
    await this.laz.chunks.flush();
    await this.laz.chunks.settle();
  }

  async close(): Promise<LasHeader> {
    if (this.state !== 'open') throw new LasError(this.path, 'writer', `writer is ${this.state}`);
    this.state = 'closed';
    const file = this.file;
    try {
      if (this.laz) {
        await this.laz.chunks.flush();
        await this.laz.chunks.settle();
        const tableAt = file.pos;
        await file.write(this.laz.encoder.chunkTable(this.laz.chunks.sizes));
        const ptr = new Uint8Array(8);
        new DataView(ptr.buffer).setBigInt64(0, BigInt(tableAt), true);
        await file.patch(ptr, this.f.offsetToPointData);
      }
      const evlrStart = file.pos;
      for (const v of this.f.evlrs) for (const b of vlrBytes(v, true)) await file.write(b);
      await file.patch(buildHeader(this.opts, this.f, this.layout, this.stats, evlrStart), 0);
      await file.publish();
    } catch (e) {
      await file.discard();
      throw e;
    }
    return readHeader(this.path);
  }

  async abort(): Promise<void> {
    if (this.state === 'aborted') return;
    this.state = 'aborted';
    await this.laz?.chunks.abandon();
    await this.file.discard();
  }
}

/** What a LAS/LAZ output looks like before its first byte: record layout, VLRs, LAZ encoder; `path` names it in errors. */
export interface PreparedFile {
  layout: RecordLayout;
  file: FileLayout;
  encoder?: LazEncoderLike;
  /** Points per LAZ chunk (the encoder's; unused for LAS). */
  chunkSize: number;
}

/** Checks the options and lays the output out (shared by the file writer and the streaming writer, stream.ts). */
export async function prepareFile(path: string, opts: WriterOptions): Promise<PreparedFile> {
  const pf = opts.pointFormat;
  if (!Number.isInteger(pf) || pf < 0 || pf > 10) throw new LasError(path, 'pointFormat', `unknown point data record format ${pf}`);
  const version = opts.version ?? '1.4';
  if (version !== '1.2' && version !== '1.4') throw new LasError(path, 'version', `unsupported output version ${version}`);
  if (version === '1.2' && pf > 3) throw new LasError(path, 'version', `PDRF ${pf} needs LAS 1.3/1.4, not 1.2`);
  for (const s of opts.scale) if (!Number.isFinite(s) || s === 0) throw new LasError(path, 'scale', `invalid scale ${s}`);
  const minor = version === '1.4' ? 4 : 2;
  const extraBytes = opts.extraBytes ?? [];
  const recordLength = pointFormatSize(pf) + extraBytes.reduce((s, d) => s + extraByteSize(d), 0);
  if (recordLength > 65535) throw new LasError(path, 'recordLength', `record length ${recordLength} exceeds 65535`);
  const layout: RecordLayout = { pointFormat: pf, recordLength, dimensions: dimensionsFor(pf, extraBytes) };
  const compress = opts.compress ?? /\.laz$/i.test(path);
  const headerSize = HEADER_SIZE[minor];
  const { vlrs, evlrs, globalEncoding } = fileVlrs(opts, minor, extraBytes);

  let encoder: LazEncoderLike | undefined;
  let chunkSize = opts.lazChunkSize ?? 50000;
  if (compress) {
    encoder = await loadLazEncoder(path, pf, recordLength, chunkSize);
    const lv = encoder.laszipVlr();
    vlrs.push({ ...lv, extended: false });
    if (lv.data.length >= 16) {
      const cs = new DataView(lv.data.buffer, lv.data.byteOffset, lv.data.byteLength).getUint32(12, true);
      if (cs !== 0xffffffff && cs > 0) chunkSize = cs;
    }
  }
  const offsetToPointData = headerSize + vlrs.reduce((s, v) => s + 54 + v.data.length, 0);
  const file: FileLayout = { minor, headerSize, offsetToPointData, vlrs, evlrs, globalEncoding, compressed: !!encoder };
  return { layout, file, encoder, chunkSize };
}

export async function createPointWriter(path: string, opts: WriterOptions): Promise<PointWriter> {
  const { layout, file: f, encoder, chunkSize } = await prepareFile(path, opts);
  const { recordLength } = layout;
  const file = await TempFile.create(path);
  await file.write(new Uint8Array(f.headerSize)); // placeholder, written on close
  for (const v of f.vlrs) for (const b of vlrBytes(v, false)) await file.write(b);
  if (encoder) await file.write(new Uint8Array(8)); // chunk table offset, patched on close
  const laz = encoder
    ? { encoder, chunks: new LazChunks(encoder, file, recordLength, chunkSize, opts.compressChunk, Math.max(1, opts.lazInflight ?? 4)) }
    : null;
  return new LasFileWriter(layout, opts, f, file, laz);
}
