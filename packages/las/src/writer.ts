import { open, rename, unlink, type FileHandle } from 'node:fs/promises';
import type { CrsInfo, PointChunk, Vlr } from './types.ts';
import { LasError } from './errors.ts';
import { dimensionsFor, extraByteSize, pointFormatSize, serializeExtraBytes, writeCString, type ExtraByteDescriptor } from './formats.ts';
import { encodeRecords, type RecordLayout } from './codec.ts';
import { readHeader, type LasHeader } from './header.ts';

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

interface LazEncoderLike {
  laszipVlr(): Vlr;
  compressChunk(records: Uint8Array, count: number): Uint8Array;
  chunkTable(chunks: { bytes: number; points: number }[]): Uint8Array;
}

async function loadLazEncoder(path: string, pf: number, rl: number, chunkSize: number): Promise<LazEncoderLike> {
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

export async function createPointWriter(path: string, opts: WriterOptions): Promise<PointWriter> {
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
  const headerSize = minor === 4 ? 375 : 227;

  // --- VLRs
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
  let lazEnc: LazEncoderLike | undefined;
  let chunkSize = opts.lazChunkSize ?? 50000;
  if (compress) {
    lazEnc = await loadLazEncoder(path, pf, recordLength, chunkSize);
    const lv = lazEnc.laszipVlr();
    vlrs.push({ ...lv, extended: false });
    if (lv.data.length >= 16) {
      const cs = new DataView(lv.data.buffer, lv.data.byteOffset, lv.data.byteLength).getUint32(12, true);
      if (cs !== 0xffffffff && cs > 0) chunkSize = cs;
    }
  }
  const vlrBytes = vlrs.reduce((s, v) => s + 54 + v.data.length, 0);
  const offsetToPointData = headerSize + vlrBytes;

  const tmp = `${path}.tmp-${process.pid}`;
  const fh: FileHandle = await open(tmp, 'w');
  let pos = 0;
  const write = async (b: Uint8Array) => {
    let done = 0;
    while (done < b.length) {
      const { bytesWritten } = await fh.write(b, done, b.length - done, pos + done);
      done += bytesWritten;
    }
    pos += b.length;
  };
  // header placeholder + VLRs
  await write(new Uint8Array(headerSize));
  for (const v of vlrs) {
    const h = new Uint8Array(54);
    const dv = new DataView(h.buffer);
    writeCString(h, 2, 16, v.userId);
    dv.setUint16(18, v.recordId, true);
    dv.setUint16(20, v.data.length, true);
    writeCString(h, 22, 32, v.description);
    await write(h);
    await write(v.data);
  }
  if (lazEnc) await write(new Uint8Array(8)); // chunk table offset, patched on close

  // --- stats
  let count = 0;
  const byReturn = new Array<number>(15).fill(0);
  let minX = Infinity, minY = Infinity, minZ = Infinity, maxX = -Infinity, maxY = -Infinity, maxZ = -Infinity;
  const retMask = pf >= 6 ? 15 : 7;
  const lazChunks: { bytes: number; points: number }[] = [];
  const pending = lazEnc ? new Uint8Array(chunkSize * recordLength) : undefined;
  let pendingCount = 0;
  let state: 'open' | 'closed' | 'aborted' = 'open';

  const inflight: { chunk: Promise<Uint8Array>; points: number }[] = [];
  const maxInflight = Math.max(1, opts.lazInflight ?? 4);
  const writeOldest = async () => {
    const { chunk, points } = inflight.shift()!;
    const c = await chunk;
    await write(c);
    lazChunks.push({ bytes: c.length, points });
  };
  const flushChunk = async () => {
    if (!lazEnc || pendingCount === 0) return;
    const n = pendingCount;
    pendingCount = 0;
    if (opts.compressChunk) {
      const records = pending!.slice(0, n * recordLength);
      const chunk = opts.compressChunk(records, n);
      chunk.catch(() => undefined); // awaited in order by writeOldest; do not report it unhandled meanwhile
      inflight.push({ chunk, points: n });
      if (inflight.length >= maxInflight) await writeOldest();
      return;
    }
    const c = lazEnc.compressChunk(pending!.subarray(0, n * recordLength), n);
    await write(c);
    lazChunks.push({ bytes: c.length, points: n });
  };

  let drained = false;
  const writeRecords = async (data: Uint8Array, n: number) => {
    if (state !== 'open') throw new LasError(path, 'writer', `writer is ${state}`);
    if (drained && n > 0) throw new LasError(path, 'writer', 'writer was drained: no more points can be written');
    if (data.length < n * recordLength) throw new LasError(path, 'writeRecords', `${data.length} bytes < ${n} records of ${recordLength}`);
    const dv = new DataView(data.buffer, data.byteOffset, n * recordLength);
    for (let i = 0, p = 0; i < n; i++, p += recordLength) {
      const x = dv.getInt32(p, true), y = dv.getInt32(p + 4, true), z = dv.getInt32(p + 8, true);
      if (x < minX) minX = x; if (x > maxX) maxX = x;
      if (y < minY) minY = y; if (y > maxY) maxY = y;
      if (z < minZ) minZ = z; if (z > maxZ) maxZ = z;
      const r = data[p + 14]! & retMask;
      if (r >= 1 && r <= 15) byReturn[r - 1]++;
    }
    count += n;
    const bytes = data.subarray(0, n * recordLength);
    if (!lazEnc) { await write(bytes); return; }
    let off = 0;
    while (off < bytes.length) {
      const take = Math.min(bytes.length - off, (chunkSize - pendingCount) * recordLength);
      pending!.set(bytes.subarray(off, off + take), pendingCount * recordLength);
      pendingCount += take / recordLength;
      off += take;
      if (pendingCount === chunkSize) await flushChunk();
    }
  };

  const buildHeader = (evlrStart: number): Uint8Array => {
    const h = new Uint8Array(headerSize);
    const dv = new DataView(h.buffer);
    h.set([0x4c, 0x41, 0x53, 0x46]);
    dv.setUint16(4, opts.fileSourceId ?? 0, true);
    dv.setUint16(6, globalEncoding, true);
    h[24] = 1; h[25] = minor;
    writeCString(h, 26, 32, opts.systemIdentifier ?? 'OTHER');
    writeCString(h, 58, 32, opts.generatingSoftware ?? 'Vantage');
    const now = new Date();
    const doy = Math.floor((Date.UTC(now.getUTCFullYear(), now.getUTCMonth(), now.getUTCDate()) - Date.UTC(now.getUTCFullYear(), 0, 1)) / 86400000) + 1;
    dv.setUint16(90, opts.creationDay ?? doy, true);
    dv.setUint16(92, opts.creationYear ?? now.getUTCFullYear(), true);
    dv.setUint16(94, headerSize, true);
    dv.setUint32(96, offsetToPointData, true);
    dv.setUint32(100, vlrs.length, true);
    h[104] = pf | (lazEnc ? 0x80 : 0);
    dv.setUint16(105, recordLength, true);
    const legacyOk = pf < 6 && count <= 0xffffffff;
    dv.setUint32(107, legacyOk ? count : 0, true);
    for (let k = 0; k < 5; k++) dv.setUint32(111 + 4 * k, legacyOk ? Math.min(byReturn[k]!, 0xffffffff) : 0, true);
    for (let k = 0; k < 3; k++) { dv.setFloat64(131 + 8 * k, opts.scale[k]!, true); dv.setFloat64(155 + 8 * k, opts.offset[k]!, true); }
    const ints: [number, number][] = count ? [[minX, maxX], [minY, maxY], [minZ, maxZ]] : [[0, 0], [0, 0], [0, 0]];
    for (let k = 0; k < 3; k++) {
      const a = ints[k]![0] * opts.scale[k]! + opts.offset[k]!, b = ints[k]![1] * opts.scale[k]! + opts.offset[k]!;
      const lo = count ? Math.min(a, b) : 0, hi = count ? Math.max(a, b) : 0;
      dv.setFloat64(179 + 16 * k, hi, true);
      dv.setFloat64(187 + 16 * k, lo, true);
    }
    if (minor === 4) {
      dv.setBigUint64(227, 0n, true);
      dv.setBigUint64(235, BigInt(evlrs.length ? evlrStart : 0), true);
      dv.setUint32(243, evlrs.length, true);
      dv.setBigUint64(247, BigInt(count), true);
      for (let k = 0; k < 15; k++) dv.setBigUint64(255 + 8 * k, BigInt(byReturn[k]!), true);
    }
    return h;
  };

  const cleanup = async () => {
    try { await fh.close(); } catch { /* already closed */ }
    try { await unlink(tmp); } catch { /* gone */ }
  };

  return {
    layout,
    writeChunk: async (c) => writeRecords(encodeRecords(layout, c), c.count),
    writeRecords,
    async drain() {
      if (state !== 'open') throw new LasError(path, 'writer', `writer is ${state}`);
      drained = true; // a LAZ chunk other than the last may not be short
      await flushChunk();
      while (inflight.length) await writeOldest();
    },
    async close() {
      if (state !== 'open') throw new LasError(path, 'writer', `writer is ${state}`);
      state = 'closed';
      try {
        if (lazEnc) {
          await flushChunk();
          while (inflight.length) await writeOldest();
          const tableAt = pos;
          await write(lazEnc.chunkTable(lazChunks));
          const ptr = new Uint8Array(8);
          new DataView(ptr.buffer).setBigInt64(0, BigInt(tableAt), true);
          await fh.write(ptr, 0, 8, offsetToPointData);
        }
        const evlrStart = pos;
        for (const v of evlrs) {
          const h = new Uint8Array(60);
          const dv = new DataView(h.buffer);
          writeCString(h, 2, 16, v.userId);
          dv.setUint16(18, v.recordId, true);
          dv.setBigUint64(20, BigInt(v.data.length), true);
          writeCString(h, 28, 32, v.description);
          await write(h);
          await write(v.data);
        }
        await fh.write(buildHeader(evlrStart), 0, headerSize, 0);
        await fh.close();
        await rename(tmp, path);
      } catch (e) {
        await cleanup();
        throw e;
      }
      return readHeader(path);
    },
    async abort() {
      if (state === 'aborted') return;
      state = 'aborted';
      await Promise.allSettled(inflight.splice(0).map((c) => c.chunk));
      await cleanup();
    },
  };
}
