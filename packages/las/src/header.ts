// No import of node:fs, not even of a type: parseHeader reads through any `read(buf, offset, length, position)`
// (a Node FileHandle, or the web app's File adapter), so the browser bundle can import this module and its import
// graph stays free of Node built-ins (apps/web/test/imports.test.ts); readHeader (read-header.ts) opens files in Node.

/** What parseHeader needs of a file: positioned reads (a Node `FileHandle` is one). */
export interface ReadAt {
  read(buffer: Uint8Array, offset: number, length: number, position: number): Promise<{ bytesRead: number }>;
}
import type { CrsInfo, DimensionInfo, Vlr } from './types.ts';
import { LasError, lasWarning } from './errors.ts';
import { dimensionsFor, extraByteSize, parseExtraBytes, pointFormatSize, readCString, type ExtraByteDescriptor } from './formats.ts';
import { crsFromVlrs } from './crs.ts';

export interface LaszipItem { type: number; size: number; version: number }
export interface LaszipInfo {
  compressor: number; coder: number; versionMajor: number; versionMinor: number; revision: number;
  options: number; chunkSize: number; items: LaszipItem[];
}

export interface LasHeader {
  path: string;
  versionMajor: number;
  versionMinor: number;
  /** 0..10, compression bits stripped. */
  pointFormat: number;
  recordLength: number;
  /**
   * The points the reader reads: the header's count, or what the file really holds when the two disagree
   * (a cut-off last record, a header count with no points behind it); see `headerPointCount` and `warnings`.
   */
  pointCount: number;
  /** The point count as the header states it. */
  headerPointCount: number;
  /** 15 entries. */
  pointsByReturn: number[];
  scale: [number, number, number];
  offset: [number, number, number];
  /** Real coordinates, as stored in the header. */
  min: [number, number, number];
  max: [number, number, number];
  compressed: boolean;
  copc: boolean;
  systemIdentifier: string;
  generatingSoftware: string;
  creationDay: number;
  creationYear: number;
  globalEncoding: number;
  fileSourceId: number;
  offsetToPointData: number;
  headerSize: number;
  vlrs: Vlr[];
  evlrs: Vlr[];
  crs: CrsInfo;
  /** All per-point dims of this PDRF incl. extra bytes, in record order (X/Y/Z are separate). */
  dimensions: DimensionInfo[];
  extraBytes: ExtraByteDescriptor[];
  /** File size in bytes when read. */
  fileSize: number;
  /** Start of the first EVLR (0 when none). */
  evlrStart: number;
  /** 1.3+: start of the waveform data packet record (0 when none). */
  waveformStart: number;
  /** The LASzip VLR, for compressed files. */
  laszip?: LaszipInfo;
  /** File GUID as 32 hex digits. */
  guid: string;
  /**
   * What is wrong with the file but does not stop reading it (counts or VLR counts that lie, unusable bounds),
   * each naming the file and the field. The reader adds what it finds while reading (points outside the bounds).
   */
  warnings: string[];
}

export const HEADER_MIN_SIZE: Record<number, number> = { 0: 227, 1: 227, 2: 227, 3: 235, 4: 375 };
const MAX_EVLR_DATA = 64 * 1024 * 1024;

export async function readExact(fh: ReadAt, pos: number, len: number, file: string, field: string, what = 'file is truncated', into?: Uint8Array): Promise<Uint8Array> {
  const buf = into && into.length >= len ? into.subarray(0, len) : new Uint8Array(len);
  let got = 0;
  while (got < len) {
    const { bytesRead } = await fh.read(buf, got, len - got, pos + got);
    if (bytesRead === 0) break;
    got += bytesRead;
  }
  if (got < len) throw new LasError(file, field, `${what} (wanted ${len} bytes at offset ${pos}, got ${got})`);
  return buf;
}

function parseLaszip(file: string, data: Uint8Array): LaszipInfo {
  if (data.length < 34) throw new LasError(file, 'laszip VLR', `too short (${data.length} bytes)`);
  const dv = new DataView(data.buffer, data.byteOffset, data.byteLength);
  const n = dv.getUint16(32, true);
  if (34 + 6 * n > data.length) throw new LasError(file, 'laszip VLR', `declares ${n} items but holds ${data.length} bytes`);
  const items: LaszipItem[] = [];
  for (let k = 0; k < n; k++) items.push({ type: dv.getUint16(34 + 6 * k, true), size: dv.getUint16(36 + 6 * k, true), version: dv.getUint16(38 + 6 * k, true) });
  return {
    compressor: dv.getUint16(0, true), coder: dv.getUint16(2, true), versionMajor: data[4]!, versionMinor: data[5]!,
    revision: dv.getUint16(6, true), options: dv.getUint32(8, true), chunkSize: dv.getUint32(12, true), items,
  };
}

/** Parse and validate a header + VLRs (+ EVLRs for 1.4) from an open file. */
export async function parseHeader(fh: ReadAt, path: string, fileSize: number): Promise<LasHeader> {
  if (fileSize < 4) throw new LasError(path, 'signature', `file is ${fileSize} bytes, not a LAS file`);
  const first = await readExact(fh, 0, Math.min(fileSize, 375), path, 'header');
  const sig = String.fromCharCode(first[0]!, first[1]!, first[2]!, first[3]!);
  if (sig !== 'LASF') throw new LasError(path, 'signature', `expected "LASF", found ${JSON.stringify(sig)}`);
  if (first.length < 227) throw new LasError(path, 'header', `truncated header: file has ${fileSize} bytes, a LAS header needs at least 227`);
  const dv = new DataView(first.buffer);
  const versionMajor = first[24]!, versionMinor = first[25]!;
  if (versionMajor !== 1 || versionMinor > 4) throw new LasError(path, 'version', `unsupported LAS version ${versionMajor}.${versionMinor} (1.0-1.4 supported)`);
  const headerSize = dv.getUint16(94, true);
  const minSize = HEADER_MIN_SIZE[versionMinor]!;
  if (headerSize < minSize) throw new LasError(path, 'headerSize', `header size ${headerSize} is smaller than the ${minSize} bytes LAS 1.${versionMinor} requires`);
  if (headerSize > fileSize) throw new LasError(path, 'headerSize', `truncated header: header size ${headerSize} exceeds file size ${fileSize}`);
  if (first.length < minSize) throw new LasError(path, 'header', `truncated header: ${first.length} bytes, LAS 1.${versionMinor} needs ${minSize}`);
  const offsetToPointData = dv.getUint32(96, true);
  const numberOfVlrs = dv.getUint32(100, true);
  const rawFormat = first[104]!;
  const compressed = (rawFormat & 0x80) !== 0 || (rawFormat & 0x40) !== 0;
  const pointFormat = rawFormat & 0x3f;
  const recordLength = dv.getUint16(105, true);
  if (pointFormat > 10) throw new LasError(path, 'pointFormat', `unknown point data record format ${pointFormat} (raw byte ${rawFormat})`);
  const baseSize = pointFormatSize(pointFormat);
  if (recordLength < baseSize) throw new LasError(path, 'recordLength', `point record length ${recordLength} is smaller than ${baseSize}, the size of PDRF ${pointFormat}`);
  if (offsetToPointData > fileSize) throw new LasError(path, 'offsetToPointData', `offset to point data ${offsetToPointData} is beyond the end of the file (${fileSize} bytes)`);
  if (offsetToPointData < headerSize) throw new LasError(path, 'offsetToPointData', `offset to point data ${offsetToPointData} is inside the header (${headerSize} bytes)`);

  const legacyCount = dv.getUint32(107, true);
  const pointsByReturn: number[] = new Array(15).fill(0);
  for (let k = 0; k < 5; k++) pointsByReturn[k] = dv.getUint32(111 + 4 * k, true);
  const f64 = (o: number) => dv.getFloat64(o, true);
  const scale: [number, number, number] = [f64(131), f64(139), f64(147)];
  const offset: [number, number, number] = [f64(155), f64(163), f64(171)];
  const max: [number, number, number] = [f64(179), f64(195), f64(211)];
  const min: [number, number, number] = [f64(187), f64(203), f64(219)];
  checkGrid(path, scale, offset);
  let pointCount = legacyCount;
  let waveformStart = 0, evlrStart = 0, numberOfEvlrs = 0;
  if (versionMinor >= 3) waveformStart = Number(dv.getBigUint64(227, true));
  if (versionMinor >= 4) {
    evlrStart = Number(dv.getBigUint64(235, true));
    numberOfEvlrs = dv.getUint32(243, true);
    const c64 = Number(dv.getBigUint64(247, true));
    if (c64 !== 0 || legacyCount === 0) pointCount = c64;
    const any64 = (() => { for (let k = 0; k < 15; k++) if (dv.getBigUint64(255 + 8 * k, true) !== 0n) return true; return false; })();
    if (any64 || c64 !== 0) for (let k = 0; k < 15; k++) pointsByReturn[k] = Number(dv.getBigUint64(255 + 8 * k, true));
  }
  const globalEncoding = dv.getUint16(6, true);
  let guid = '';
  for (let k = 8; k < 24; k++) guid += first[k]!.toString(16).padStart(2, '0');

  // VLRs: all of them must lie between the header and the point data.
  const vlrs: Vlr[] = [];
  const vlrBytes = offsetToPointData - headerSize;
  const vlrBlock = vlrBytes > 0 ? await readExact(fh, headerSize, vlrBytes, path, 'vlrs') : new Uint8Array(0);
  const vdv = new DataView(vlrBlock.buffer);
  let p = 0;
  const warnings: string[] = [];
  for (let k = 0; k < numberOfVlrs; k++) {
    // Other readers take the VLRs that fit and go on: so do we, and say what was left out.
    const len = p + 54 <= vlrBlock.length ? vdv.getUint16(p + 20, true) : -1;
    if (len < 0 || p + 54 + len > vlrBlock.length) {
      const what = len < 0 ? 'VLR header' : `VLR of ${len} bytes`;
      warnings.push(lasWarning(path, `vlr[${k}]`, `the header declares ${numberOfVlrs} VLRs, but the ${what} at ${headerSize + p} runs past the offset to point data ${offsetToPointData}: read the ${k} that fit, ignored the rest`));
      break;
    }
    vlrs.push({
      userId: readCString(vlrBlock, p + 2, 16), recordId: vdv.getUint16(p + 18, true), description: readCString(vlrBlock, p + 22, 32),
      data: vlrBlock.slice(p + 54, p + 54 + len), extended: false, dataOffset: headerSize + p + 54, dataLength: len,
    });
    p += 54 + len;
  }

  // EVLRs (1.4)
  const evlrs: Vlr[] = [];
  if (versionMinor >= 4 && numberOfEvlrs > 0) {
    if (evlrStart < offsetToPointData || evlrStart > fileSize) throw new LasError(path, 'evlrStart', `start of first EVLR ${evlrStart} is outside the file (point data at ${offsetToPointData}, size ${fileSize})`);
    let q = evlrStart;
    for (let k = 0; k < numberOfEvlrs; k++) {
      if (q + 60 > fileSize) throw new LasError(path, `evlr[${k}]`, `EVLR header at ${q} runs past the end of the file`);
      const h = await readExact(fh, q, 60, path, `evlr[${k}]`);
      const hdv = new DataView(h.buffer);
      const len = Number(hdv.getBigUint64(20, true));
      if (q + 60 + len > fileSize) throw new LasError(path, `evlr[${k}]`, `EVLR of ${len} bytes at ${q} runs past the end of the file`);
      const data = len <= MAX_EVLR_DATA ? await readExact(fh, q + 60, len, path, `evlr[${k}]`) : new Uint8Array(0);
      evlrs.push({ userId: readCString(h, 2, 16), recordId: hdv.getUint16(18, true), description: readCString(h, 28, 32), data, extended: true, dataOffset: q + 60, dataLength: len });
      q += 60 + len;
    }
  }

  // Extra bytes: concatenate all LASF_Spec/4 descriptors (files may carry several such VLRs).
  let extraBytes: ExtraByteDescriptor[] = [];
  const ebVlrs = [...vlrs, ...evlrs].filter((v) => v.userId === 'LASF_Spec' && v.recordId === 4);
  if (ebVlrs.length) {
    try {
      extraBytes = ebVlrs.flatMap((v) => parseExtraBytes(v.data));
      const total = extraBytes.reduce((s, d) => s + extraByteSize(d), 0);
      if (baseSize + total > recordLength) extraBytes = []; // descriptors do not fit: keep the bytes untyped
    } catch {
      extraBytes = [];
    }
  }
  const dimensions = dimensionsFor(pointFormat, extraBytes, recordLength);

  let laszip: LaszipInfo | undefined;
  const lzVlr = vlrs.find((v) => v.userId === 'laszip encoded' && v.recordId === 22204);
  if (compressed) {
    if (!lzVlr) throw new LasError(path, 'laszip VLR', 'point format has the compression bit set but there is no "laszip encoded" VLR');
    laszip = parseLaszip(path, lzVlr.data);
  }
  const copc = vlrs.length > 0 && vlrs[0]!.userId === 'copc' && vlrs[0]!.recordId === 1;
  const crs = crsFromVlrs([...vlrs, ...evlrs], { min, max });

  const h: LasHeader = {
    path, versionMajor, versionMinor, pointFormat, recordLength, pointCount, headerPointCount: pointCount, pointsByReturn, scale, offset, min, max,
    compressed, copc, systemIdentifier: readCString(first, 26, 32).trim(), generatingSoftware: readCString(first, 58, 32).trim(),
    creationDay: dv.getUint16(90, true), creationYear: dv.getUint16(92, true), globalEncoding, fileSourceId: dv.getUint16(4, true),
    offsetToPointData, headerSize, vlrs, evlrs, crs, dimensions, extraBytes, fileSize, evlrStart: numberOfEvlrs > 0 ? evlrStart : 0,
    waveformStart, laszip, guid, warnings,
  };
  if (!compressed) reconcileRecordCount(h);
  if (h.pointCount > 0 && !boundsUsable(h)) {
    warnings.push(lasWarning(path, 'bounds', `the header bounds are unusable (min ${fmtTriple(min)}, max ${fmtTriple(max)}): the true bounds come from the points`));
  }
  return h;
}

const fmtTriple = (v: number[]): string => v.map((x) => String(x)).join(' ');

/**
 * Scale and offset must give every grid position its own real coordinate. A non-finite offset gives none;
 * one so large that a double cannot hold a grid step beside it (1e308 with scale 0.01) gives them all the same.
 */
function checkGrid(path: string, scale: number[], offset: number[]): void {
  for (let k = 0; k < 3; k++) {
    const s = scale[k]!, o = offset[k]!, axis = 'XYZ'[k];
    if (!Number.isFinite(s) || s === 0) throw new LasError(path, 'scale', `scale factor ${axis} is ${s}`);
    if (!Number.isFinite(o)) throw new LasError(path, 'offset', `offset ${axis} is ${o}: no coordinate can be computed from it`);
    if (Math.abs(o) * Number.EPSILON > Math.abs(s)) {
      throw new LasError(path, 'offset', `offset ${axis} ${o} is too large for scale ${s}: X * scale + offset cannot tell neighbouring grid steps apart (a double holds about 16 digits)`);
    }
    if (!Number.isFinite(Math.abs(o) + 2 ** 31 * Math.abs(s))) throw new LasError(path, 'scale', `scale factor ${axis} ${s} makes coordinates overflow`);
  }
}

/**
 * Finite bounds with min ≤ max on every axis, not all zero: an empty or careless writer leaves NaN,
 * infinities, min > max or nothing at all.
 */
export function boundsUsable(h: Pick<LasHeader, 'min' | 'max'>): boolean {
  if ([...h.min, ...h.max].every((v) => v === 0)) return false;
  return [0, 1, 2].every((k) => Number.isFinite(h.min[k]) && Number.isFinite(h.max[k]) && h.min[k]! <= h.max[k]!);
}

/**
 * An uncompressed file holds (end of point data − offset) / record length records, whatever its header says.
 * Other readers read those: so does this one (`pointCount`), with a warning naming the discrepancy.
 */
function reconcileRecordCount(h: LasHeader): void {
  const bytes = Math.max(0, pointDataEnd(h) - h.offsetToPointData);
  const avail = Math.floor(bytes / h.recordLength);
  const n = h.headerPointCount;
  const where = `${h.recordLength}-byte records after offset ${h.offsetToPointData}`;
  if (avail < n) {
    const cut = bytes - avail * h.recordLength;
    const why = avail === 0 ? 'it holds none' : `it holds only ${avail} ${where}${cut ? ` and ${cut} bytes of a cut-off record` : ''}`;
    h.warnings.push(lasWarning(h.path, 'pointCount', `header says ${n} points but ${why} (truncated file?): reading the ${avail} that are there`));
    h.pointCount = avail;
  } else if (avail > n) {
    h.warnings.push(lasWarning(h.path, 'pointCount', `header says ${n} points but the file holds ${avail} ${where}: the ${avail - n} extra records are ignored`));
  }
}

/** End of the point data region of an uncompressed file (first of EVLRs / internal waveform data / EOF after the points). */
export function pointDataEnd(h: LasHeader): number {
  let end = h.fileSize;
  if (h.evlrStart > h.offsetToPointData && h.evlrStart < end) end = h.evlrStart;
  if (h.waveformStart > h.offsetToPointData && h.waveformStart < end && (h.globalEncoding & 2)) end = h.waveformStart;
  return end;
}
