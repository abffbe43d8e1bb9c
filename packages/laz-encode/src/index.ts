/**
 * @vantage/laz-encode — a LASzip-compatible LAZ encoder in TypeScript.
 *
 * PDRF 0-3 (+ extra bytes): point-wise chunked compressor, items POINT10/GPSTIME11/RGB12/BYTE v2.
 * PDRF 6-8 (+ extra bytes): layered chunked compressor, items POINT14/RGB14/RGBNIR14/BYTE14 v3.
 * Waveform formats (4, 5, 9, 10) are not supported.
 */
import { ArithmeticEncoder, IntegerCompressor } from './arith.js';
import type { Vlr } from './vlr.js';
import { compressChunkV2, v2Layout, type V2Layout } from './v2.js';
import { compressChunkV3, v3Layout, type V3Layout } from './v3.js';

export { ArithmeticEncoder, IntegerCompressor } from './arith.js';
export { SymbolModel, BitModel } from './models.js';

export type { Vlr } from './vlr.js';

/** Item type ids of the LASzip VLR. */
export const LASZIP_ITEM = {
  BYTE: 0, POINT10: 6, GPSTIME11: 7, RGB12: 8, WAVEPACKET13: 9,
  POINT14: 10, RGB14: 11, RGBNIR14: 12, WAVEPACKET14: 13, BYTE14: 14,
} as const;

/** Chunk size value meaning "variable sized chunks" (point counts are stored in the chunk table). */
export const VARIABLE_CHUNK_SIZE = 0xffffffff;

const BASE_SIZE: Record<number, number> = { 0: 20, 1: 28, 2: 26, 3: 34, 6: 30, 7: 36, 8: 38 };

export class LazEncoder {
  readonly pointFormat: number;
  readonly recordLength: number;
  readonly chunkSize: number;
  readonly extraBytes: number;
  private readonly layered: boolean;
  private readonly l2?: V2Layout;
  private readonly l3?: V3Layout;

  constructor(pointFormat: number, recordLength: number, opts?: { chunkSize?: number }) {
    const base = BASE_SIZE[pointFormat];
    if (base === undefined) {
      throw new Error(`LAZ compression of point format ${pointFormat} is not supported`);
    }
    if (!Number.isInteger(recordLength) || recordLength < base || recordLength > 0xffff) {
      throw new Error(`record length ${recordLength} is invalid for point format ${pointFormat} (minimum ${base})`);
    }
    const chunkSize = opts?.chunkSize ?? 50000;
    if (!Number.isInteger(chunkSize) || chunkSize < 1 || chunkSize > 0xffffffff) {
      throw new Error(`invalid chunk size ${chunkSize}`);
    }
    this.pointFormat = pointFormat;
    this.recordLength = recordLength;
    this.chunkSize = chunkSize;
    this.extraBytes = recordLength - base;
    this.layered = pointFormat >= 6;
    if (this.layered) this.l3 = v3Layout(pointFormat, recordLength);
    else this.l2 = v2Layout(pointFormat, recordLength);
  }

  /** The LASzip VLR ("laszip encoded", 22204) describing the compressor and items. */
  laszipVlr(): Vlr {
    const items: [number, number, number][] = [];
    const f = this.pointFormat;
    if (!this.layered) {
      items.push([LASZIP_ITEM.POINT10, 20, 2]);
      if (f === 1 || f === 3) items.push([LASZIP_ITEM.GPSTIME11, 8, 2]);
      if (f === 2 || f === 3) items.push([LASZIP_ITEM.RGB12, 6, 2]);
      if (this.extraBytes) items.push([LASZIP_ITEM.BYTE, this.extraBytes, 2]);
    } else {
      items.push([LASZIP_ITEM.POINT14, 30, 3]);
      if (f === 7) items.push([LASZIP_ITEM.RGB14, 6, 3]);
      if (f === 8) items.push([LASZIP_ITEM.RGBNIR14, 8, 3]);
      if (this.extraBytes) items.push([LASZIP_ITEM.BYTE14, this.extraBytes, 3]);
    }
    const data = new Uint8Array(34 + 6 * items.length);
    const dv = new DataView(data.buffer);
    dv.setUint16(0, this.layered ? 3 : 2, true); // compressor: 2 point-wise chunked, 3 layered chunked
    dv.setUint16(2, 0, true); // coder: arithmetic
    data[4] = 3; // LASzip version 3.4 r3 (as laz-perf and LASzip 3.4 write)
    data[5] = 4;
    dv.setUint16(6, 3, true);
    dv.setUint32(8, 0, true); // options
    dv.setUint32(12, this.chunkSize >>> 0, true);
    dv.setBigInt64(16, -1n, true); // number of special EVLRs
    dv.setBigInt64(24, -1n, true); // offset of special EVLRs
    dv.setUint16(32, items.length, true);
    items.forEach(([type, size, version], i) => {
      dv.setUint16(34 + i * 6, type, true);
      dv.setUint16(36 + i * 6, size, true);
      dv.setUint16(38 + i * 6, version, true);
    });
    return { userId: 'laszip encoded', recordId: 22204, description: 'vantage laz-encode', data, extended: false };
  }

  /**
   * Compress `count` standard (uncompressed) LAS point records into one independent chunk.
   * `records` holds at least count * recordLength bytes.
   */
  compressChunk(records: Uint8Array, count: number): Uint8Array {
    if (!Number.isInteger(count) || count < 0) throw new Error(`invalid point count ${count}`);
    if (records.length < count * this.recordLength) {
      throw new Error(`records hold ${records.length} bytes, need ${count * this.recordLength}`);
    }
    if (this.chunkSize !== VARIABLE_CHUNK_SIZE && count > this.chunkSize) {
      throw new Error(`chunk of ${count} points exceeds chunk size ${this.chunkSize}`);
    }
    if (count === 0) return new Uint8Array(0);
    if (this.layered) return compressChunkV3(this.l3!, this.recordLength, records, count);
    return compressChunkV2(this.l2!, this.recordLength, records, count);
  }

  /**
   * The chunk table as LASzip writes it: u32 version 0, u32 chunk count, then (arithmetic coded
   * with IntegerCompressor(32 bits, 2 contexts)) per chunk the point count (only for variable
   * chunk size) and the byte size, each predicted from the previous chunk.
   * The 8-byte offset to this table at the start of the point data is the caller's job.
   */
  chunkTable(chunks: { bytes: number; points: number }[]): Uint8Array {
    const variable = this.chunkSize === VARIABLE_CHUNK_SIZE;
    if (!variable) {
      chunks.forEach((c, i) => {
        const ok = i < chunks.length - 1 ? c.points === this.chunkSize : c.points >= 1 && c.points <= this.chunkSize;
        if (!ok) {
          throw new Error(
            `chunk ${i} has ${c.points} points; with fixed chunk size ${this.chunkSize} every chunk but the last must be full (use chunkSize ${VARIABLE_CHUNK_SIZE} for variable chunks)`,
          );
        }
      });
    }
    const head = new Uint8Array(8);
    const dv = new DataView(head.buffer);
    dv.setUint32(0, 0, true);
    dv.setUint32(4, chunks.length, true);
    if (chunks.length === 0) return head;
    const enc = new ArithmeticEncoder(64 + chunks.length * 8);
    const ic = new IntegerCompressor(32, 2);
    for (let i = 0; i < chunks.length; i++) {
      if (variable) ic.compress(enc, i ? chunks[i - 1].points | 0 : 0, chunks[i].points | 0, 0);
      ic.compress(enc, i ? chunks[i - 1].bytes | 0 : 0, chunks[i].bytes | 0, 1);
    }
    enc.done();
    const out = new Uint8Array(8 + enc.size);
    out.set(head, 0);
    out.set(enc.bytes(), 8);
    return out;
  }
}
