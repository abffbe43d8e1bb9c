/**
 * LASzip-compatible arithmetic coder (after Amir Said's FastAC as adapted by LASzip) and the
 * IntegerCompressor. Encoder side only; the decoder is laz-perf / LASzip (and @vantage/las's
 * arithdec.ts, which shares the models of models.ts). All arithmetic is unsigned 32-bit, done in
 * doubles (every product stays below 2^32, so it is exact) and folded with `>>> 0`.
 */
import { BitModel, BM_LENGTH_SHIFT, DM_LENGTH_SHIFT, SymbolModel } from './models.js';

const AC_MIN_LENGTH = 0x01000000;
const AC_MAX_LENGTH = 0xffffffff;

/** Arithmetic encoder writing into a growable byte buffer. */
export class ArithmeticEncoder {
  private buf: Uint8Array;
  private pos = 0;
  private base = 0;
  private length = AC_MAX_LENGTH;

  constructor(initialCapacity = 1 << 16) {
    this.buf = new Uint8Array(initialCapacity);
  }

  /** Number of bytes produced so far (final only after done()). */
  get size(): number {
    return this.pos;
  }

  /** The produced bytes (a view; valid until the encoder is used again). */
  bytes(): Uint8Array {
    return this.buf.subarray(0, this.pos);
  }

  private grow(): void {
    const nb = new Uint8Array(this.buf.length * 2);
    nb.set(this.buf);
    this.buf = nb;
  }

  private propagateCarry(): void {
    const b = this.buf;
    let p = this.pos - 1;
    while (b[p] === 0xff) {
      b[p] = 0;
      p--;
    }
    b[p]++;
  }

  private renorm(): void {
    do {
      if (this.pos === this.buf.length) this.grow();
      this.buf[this.pos++] = this.base >>> 24;
      this.base = (this.base << 8) >>> 0;
      this.length = (this.length << 8) >>> 0;
    } while (this.length < AC_MIN_LENGTH);
  }

  /** Flush the coder (LASzip ArithmeticEncoder::done, including the 3 trailing zero bytes). */
  done(): void {
    const initBase = this.base;
    if (this.length > 2 * AC_MIN_LENGTH) {
      this.base = (this.base + AC_MIN_LENGTH) >>> 0;
      this.length = AC_MIN_LENGTH >>> 1;
    } else {
      this.base = (this.base + (AC_MIN_LENGTH >>> 1)) >>> 0;
      this.length = AC_MIN_LENGTH >>> 9;
    }
    if (initBase > this.base) this.propagateCarry();
    this.renorm();
    while (this.pos + 3 > this.buf.length) this.grow();
    this.buf[this.pos++] = 0;
    this.buf[this.pos++] = 0;
    this.buf[this.pos++] = 0;
  }

  encodeBit(m: BitModel, sym: number): void {
    const x = m.bit0Prob * (this.length >>> BM_LENGTH_SHIFT);
    if (sym === 0) {
      this.length = x;
      ++m.bit0Count;
    } else {
      const initBase = this.base;
      this.base = (this.base + x) >>> 0;
      this.length = (this.length - x) >>> 0;
      if (initBase > this.base) this.propagateCarry();
    }
    if (this.length < AC_MIN_LENGTH) this.renorm();
    if (--m.bitsUntilUpdate === 0) m.update();
  }

  encodeSymbol(m: SymbolModel, sym: number): void {
    const initBase = this.base;
    const dist = m.distribution;
    if (sym === m.lastSymbol) {
      const x = dist[sym] * (this.length >>> DM_LENGTH_SHIFT);
      this.base = (this.base + x) >>> 0;
      this.length = (this.length - x) >>> 0;
    } else {
      const l = this.length >>> DM_LENGTH_SHIFT;
      const x = dist[sym] * l;
      this.base = (this.base + x) >>> 0;
      this.length = (dist[sym + 1] * l - x) >>> 0;
    }
    if (initBase > this.base) this.propagateCarry();
    if (this.length < AC_MIN_LENGTH) this.renorm();
    ++m.symbolCount[sym];
    if (--m.symbolsUntilUpdate === 0) m.update();
  }

  writeBit(sym: number): void {
    const initBase = this.base;
    this.length = this.length >>> 1;
    this.base = (this.base + sym * this.length) >>> 0;
    if (initBase > this.base) this.propagateCarry();
    if (this.length < AC_MIN_LENGTH) this.renorm();
  }

  writeBits(bits: number, sym: number): void {
    if (bits > 19) {
      this.writeShort(sym & 0xffff);
      sym = sym >>> 16;
      bits -= 16;
    }
    const initBase = this.base;
    this.length = this.length >>> bits;
    this.base = (this.base + sym * this.length) >>> 0;
    if (initBase > this.base) this.propagateCarry();
    if (this.length < AC_MIN_LENGTH) this.renorm();
  }

  writeByte(sym: number): void {
    this.writeBits(8, sym & 0xff);
  }

  writeShort(sym: number): void {
    const initBase = this.base;
    this.length = this.length >>> 16;
    this.base = (this.base + (sym & 0xffff) * this.length) >>> 0;
    if (initBase > this.base) this.propagateCarry();
    if (this.length < AC_MIN_LENGTH) this.renorm();
  }

  writeInt(sym: number): void {
    sym = sym >>> 0;
    this.writeShort(sym & 0xffff);
    this.writeShort(sym >>> 16);
  }
}

/**
 * LASzip IntegerCompressor: codes `real` relative to a prediction `pred` as a
 * corrector with k-bit magnitude class (context-modelled) plus refinement.
 */
export class IntegerCompressor {
  readonly bits: number;
  readonly contexts: number;
  readonly bitsHigh: number;
  readonly corrBits: number;
  readonly corrRange: number;
  readonly corrMin: number;
  readonly corrMax: number;
  /** k of the last compressed corrector (LASzip getK()). */
  k = 0;
  private readonly mBits: SymbolModel[];
  private readonly mCorrector0: BitModel;
  private readonly mCorrector: SymbolModel[];

  constructor(bits = 16, contexts = 1, bitsHigh = 8, range = 0) {
    this.bits = bits;
    this.contexts = contexts;
    this.bitsHigh = bitsHigh;
    let corrBits: number, corrRange: number, corrMin: number, corrMax: number;
    if (range) {
      corrBits = 0;
      corrRange = range;
      let r = range;
      while (r) {
        r = r >>> 1;
        corrBits++;
      }
      if (corrRange === 2 ** (corrBits - 1)) corrBits--;
      corrMin = -Math.floor(corrRange / 2);
      corrMax = corrMin + corrRange - 1;
    } else if (bits && bits < 32) {
      corrBits = bits;
      corrRange = 2 ** bits;
      corrMin = -Math.floor(corrRange / 2);
      corrMax = corrMin + corrRange - 1;
    } else {
      corrBits = 32;
      corrRange = 0;
      corrMin = -0x80000000;
      corrMax = 0x7fffffff;
    }
    this.corrBits = corrBits;
    this.corrRange = corrRange;
    this.corrMin = corrMin;
    this.corrMax = corrMax;
    this.mBits = [];
    for (let i = 0; i < contexts; i++) this.mBits.push(new SymbolModel(corrBits + 1, true));
    this.mCorrector0 = new BitModel();
    this.mCorrector = [this.mBits[0]]; // index 0 unused (placeholder)
    for (let i = 1; i <= corrBits; i++) {
      this.mCorrector.push(new SymbolModel(i <= bitsHigh ? 1 << i : 1 << bitsHigh, true));
    }
  }

  /** Compress `real` given prediction `pred` (both int32, or uint16 etc. for fewer bits). */
  compress(enc: ArithmeticEncoder, pred: number, real: number, context = 0): void {
    let corr: number;
    if (this.corrRange === 0) {
      corr = (real - pred) | 0;
    } else {
      corr = (real - pred) | 0;
      if (corr < this.corrMin) corr = (corr + this.corrRange) | 0;
      else if (corr > this.corrMax) corr = (corr - this.corrRange) | 0;
    }
    this.writeCorrector(enc, corr, this.mBits[context]);
  }

  private writeCorrector(enc: ArithmeticEncoder, c: number, mBits: SymbolModel): void {
    // tightest interval [-(2^k - 1), 2^k] containing c (c is an int32 here)
    const c1 = c <= 0 ? -c >>> 0 : (c - 1) >>> 0;
    const k = 32 - Math.clz32(c1);
    this.k = k;
    enc.encodeSymbol(mBits, k);
    if (k !== 0) {
      if (k < 32) {
        // translate c into [0, 2^k - 1]; always fits a non-negative int32
        if (c < 0) c = (c + (k === 31 ? 0x7fffffff : (1 << k) - 1)) | 0;
        else c = (c - 1) | 0;
        if (k <= this.bitsHigh) {
          enc.encodeSymbol(this.mCorrector[k], c);
        } else {
          const k1 = k - this.bitsHigh;
          enc.encodeSymbol(this.mCorrector[k], c >>> k1);
          enc.writeBits(k1, c & ((1 << k1) - 1));
        }
      }
    } else {
      enc.encodeBit(this.mCorrector0, c);
    }
  }
}

/** C-style U8_FOLD: wrap a difference into 0..255. */
export function u8Fold(n: number): number {
  return n & 0xff;
}

/** C-style U8_CLAMP. */
export function u8Clamp(n: number): number {
  return n <= 0 ? 0 : n >= 255 ? 255 : n;
}
