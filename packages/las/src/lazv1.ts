/**
 * Decoders for LASzip item version 1, what LASzip 1.x wrote (usually with the pointwise compressor, no
 * chunks): POINT10, GPSTIME11, RGB12 and BYTE. laz-perf decodes only versions 2 and 3. Written after the
 * algorithm of LASzip's lasreaditemcompressed_v1.cpp; the arithmetic coder is arithdec.ts, its models
 * @vantage/laz-encode's.
 *
 * A stream is the first record raw, then every further record arithmetic coded, each item predicted from
 * the same item of the record before.
 */
import { SymbolModel } from '@vantage/laz-encode/models';
import { ArithmeticDecoder, IntegerDecompressor } from './arithdec.ts';
import type { LaszipItem } from './header.ts';

interface ItemDecoder {
  /** Starts from the raw first record's bytes of this item. */
  init(first: Uint8Array): void;
  /** Decodes the next record's item into out[at, at + size). */
  read(out: Uint8Array, at: number): void;
}

const median3 = (a: number, b: number, c: number): number => Math.max(Math.min(a, b), Math.min(Math.max(a, b), c));

class Point10V1 implements ItemDecoder {
  private readonly last = new Uint8Array(20);
  private readonly lv = new DataView(this.last.buffer);
  private readonly xDiff = [0, 0, 0];
  private readonly yDiff = [0, 0, 0];
  private incr = 0;
  private readonly icDx: IntegerDecompressor;
  private readonly icDy: IntegerDecompressor;
  private readonly icZ: IntegerDecompressor;
  private readonly icIntensity: IntegerDecompressor;
  private readonly icScanAngle: IntegerDecompressor;
  private readonly icSource: IntegerDecompressor;
  private readonly mChanged = new SymbolModel(64, false);
  // One model per previous value of the byte, made when first needed.
  private readonly mBits: (SymbolModel | undefined)[] = new Array(256);
  private readonly mClass: (SymbolModel | undefined)[] = new Array(256);
  private readonly mUser: (SymbolModel | undefined)[] = new Array(256);
  constructor(private readonly dec: ArithmeticDecoder) {
    this.icDx = new IntegerDecompressor(dec, 32, 1);
    this.icDy = new IntegerDecompressor(dec, 32, 20);
    this.icZ = new IntegerDecompressor(dec, 32, 20);
    this.icIntensity = new IntegerDecompressor(dec, 16, 1);
    this.icScanAngle = new IntegerDecompressor(dec, 8, 2);
    this.icSource = new IntegerDecompressor(dec, 16, 1);
  }
  init(first: Uint8Array): void { this.last.set(first.subarray(0, 20)); }
  private byteModel(models: (SymbolModel | undefined)[], prev: number): SymbolModel {
    return (models[prev] ??= new SymbolModel(256, false));
  }
  read(out: Uint8Array, at: number): void {
    const { dec, last, lv } = this;
    const mx = median3(this.xDiff[0]!, this.xDiff[1]!, this.xDiff[2]!);
    const my = median3(this.yDiff[0]!, this.yDiff[1]!, this.yDiff[2]!);
    const dx = this.icDx.decompress(mx);
    lv.setInt32(0, (lv.getInt32(0, true) + dx) | 0, true);
    // the corrector's magnitude class of x (then of x and y) selects the context of the next coordinate
    let k = this.icDx.k;
    const dy = this.icDy.decompress(my, Math.min(k, 19));
    lv.setInt32(4, (lv.getInt32(4, true) + dy) | 0, true);
    k = (k + this.icDy.k) >>> 1;
    lv.setInt32(8, this.icZ.decompress(lv.getInt32(8, true), Math.min(k, 19)), true);
    const changed = dec.decodeSymbol(this.mChanged);
    if (changed & 32) lv.setUint16(12, this.icIntensity.decompress(lv.getUint16(12, true)) & 0xffff, true);
    if (changed & 16) last[14] = dec.decodeSymbol(this.byteModel(this.mBits, last[14]!));
    if (changed & 8) last[15] = dec.decodeSymbol(this.byteModel(this.mClass, last[15]!));
    if (changed & 4) last[16] = this.icScanAngle.decompress(last[16]!, k < 3 ? 1 : 0) & 0xff;
    if (changed & 2) last[17] = dec.decodeSymbol(this.byteModel(this.mUser, last[17]!));
    if (changed & 1) lv.setUint16(18, this.icSource.decompress(lv.getUint16(18, true)) & 0xffff, true);
    this.xDiff[this.incr] = dx;
    this.yDiff[this.incr] = dy;
    this.incr = this.incr === 2 ? 0 : this.incr + 1;
    out.set(last, at);
  }
}

const GPS_MULTIMAX = 512;

class GpsTime11V1 implements ItemDecoder {
  private last = 0n;
  private lastDiff = 0;
  private extreme = 0;
  private readonly mMulti = new SymbolModel(GPS_MULTIMAX, false);
  private readonly m0diff = new SymbolModel(3, false);
  private readonly ic: IntegerDecompressor;
  private readonly buf = new DataView(new ArrayBuffer(8));
  constructor(private readonly dec: ArithmeticDecoder) { this.ic = new IntegerDecompressor(dec, 32, 6); }
  init(first: Uint8Array): void { this.last = new DataView(first.buffer, first.byteOffset, 8).getBigInt64(0, true); }
  private add(d: number): void { this.last = BigInt.asIntN(64, this.last + BigInt(d)); }
  read(out: Uint8Array, at: number): void {
    const { dec, ic } = this;
    if (this.lastDiff === 0) {
      const s = dec.decodeSymbol(this.m0diff);
      if (s === 1) { this.lastDiff = ic.decompress(0, 0); this.add(this.lastDiff); }
      else if (s === 2) this.last = BigInt.asIntN(64, dec.readInt64());
    } else {
      const multi = dec.decodeSymbol(this.mMulti);
      if (multi < GPS_MULTIMAX - 2) {
        let d: number;
        if (multi === 1) {
          d = this.lastDiff = ic.decompress(this.lastDiff, 1);
          this.extreme = 0;
        } else if (multi === 0) {
          d = ic.decompress(Math.trunc(this.lastDiff / 4), 2);
          if (++this.extreme > 3) { this.lastDiff = d; this.extreme = 0; }
        } else {
          // the prediction is a multiple of the last difference, as a C int32 product
          d = ic.decompress(Math.imul(multi, this.lastDiff), multi < 10 ? 3 : multi < 50 ? 4 : 5);
          if (multi === GPS_MULTIMAX - 3 && ++this.extreme > 3) { this.lastDiff = d; this.extreme = 0; }
        }
        this.add(d);
      } else if (multi < GPS_MULTIMAX - 1) {
        this.last = BigInt.asIntN(64, dec.readInt64());
      }
    }
    this.buf.setBigInt64(0, this.last, true);
    out.set(new Uint8Array(this.buf.buffer), at);
  }
}

class Rgb12V1 implements ItemDecoder {
  private readonly last = new Uint16Array(3);
  private readonly mUsed = new SymbolModel(64, false);
  private readonly ic: IntegerDecompressor;
  constructor(private readonly dec: ArithmeticDecoder) { this.ic = new IntegerDecompressor(dec, 8, 6); }
  init(first: Uint8Array): void {
    const v = new DataView(first.buffer, first.byteOffset, 6);
    for (let c = 0; c < 3; c++) this.last[c] = v.getUint16(2 * c, true);
  }
  read(out: Uint8Array, at: number): void {
    // bit 2c: the low byte of colour c changed, bit 2c+1: its high byte
    const used = this.dec.decodeSymbol(this.mUsed);
    for (let c = 0; c < 3; c++) {
      const prev = this.last[c]!;
      const lo = used & (1 << (2 * c)) ? this.ic.decompress(prev & 0xff, 2 * c) & 0xff : prev & 0xff;
      const hi = used & (1 << (2 * c + 1)) ? this.ic.decompress(prev >> 8, 2 * c + 1) & 0xff : prev >> 8;
      const v = (hi << 8) | lo;
      this.last[c] = v;
      out[at + 2 * c] = v & 0xff;
      out[at + 2 * c + 1] = v >> 8;
    }
  }
}

class ByteV1 implements ItemDecoder {
  private readonly last: Uint8Array;
  private readonly ic: IntegerDecompressor;
  constructor(dec: ArithmeticDecoder, size: number) {
    this.last = new Uint8Array(size);
    this.ic = new IntegerDecompressor(dec, 8, size);
  }
  init(first: Uint8Array): void { this.last.set(first.subarray(0, this.last.length)); }
  read(out: Uint8Array, at: number): void {
    for (let i = 0; i < this.last.length; i++) this.last[i] = this.ic.decompress(this.last[i]!, i) & 0xff;
    out.set(this.last, at);
  }
}

/** LASzip item types version 1 decodes here; the name of any other is the caller's to report. */
export const V1_ITEMS = new Set([0, 6, 7, 8]);

/** Sequential decoder of one version-1 stream (a pointwise file's whole point data, or one chunk). */
export class V1StreamDecoder {
  private readonly dec: ArithmeticDecoder;
  private readonly items: { d: ItemDecoder; at: number }[] = [];
  private first = true;
  constructor(private readonly comp: Uint8Array, items: LaszipItem[], private readonly recordLength: number) {
    // the coder starts after the raw first record
    this.dec = new ArithmeticDecoder(comp, recordLength);
    let at = 0;
    for (const it of items) {
      const d = it.type === 6 ? new Point10V1(this.dec) : it.type === 7 ? new GpsTime11V1(this.dec)
        : it.type === 8 ? new Rgb12V1(this.dec) : new ByteV1(this.dec, it.size);
      d.init(comp.subarray(at, at + it.size));
      this.items.push({ d, at });
      at += it.size;
    }
  }
  /** Compressed bytes read so far; past the stream's length the data ended early. */
  get position(): number { return this.dec.position; }
  next(out: Uint8Array, at: number): void {
    if (this.first) {
      this.first = false;
      out.set(this.comp.subarray(0, this.recordLength), at);
      return;
    }
    for (const { d, at: o } of this.items) d.read(out, at + o);
  }
}
