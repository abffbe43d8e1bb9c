/**
 * LASzip's arithmetic decoder and the IntegerCompressor's decompressor, after LASzip's arithmeticdecoder.cpp
 * and integercompressor.cpp. The adaptive bit and symbol models (arithmeticmodel.cpp) are @vantage/laz-encode's,
 * shared with its encoder; decoding models are made with compress = false, which builds the decoder table.
 * laz-perf decodes the point data of chunked files; this decodes what it does not: chunk tables and
 * LASzip 1.x (item version 1) point data.
 * All arithmetic is on unsigned 32-bit values kept in JS numbers (products stay below 2^53).
 */
// The models' own module, not the package index: reading must not load the encoder (writer.ts loads it lazily).
import { BitModel, BM_LENGTH_SHIFT, DM_LENGTH_SHIFT, SymbolModel } from '@vantage/laz-encode/models';

const AC_MIN_LENGTH = 0x01000000;

export class ArithmeticDecoder {
  private pos: number;
  private value = 0;
  private length = 0xffffffff;
  constructor(private readonly buf: Uint8Array, start = 0) {
    this.pos = start;
    this.value = ((this.byte() << 24) | (this.byte() << 16) | (this.byte() << 8) | this.byte()) >>> 0;
  }
  /** Bytes consumed so far (may exceed the buffer: reads past the end return 0). */
  get position(): number { return this.pos; }
  private byte(): number { return this.pos < this.buf.length ? this.buf[this.pos++]! : (this.pos++, 0); }
  private renorm(): void {
    do {
      this.value = ((this.value * 256) % 0x100000000 + this.byte()) >>> 0;
      this.length = (this.length * 256) % 0x100000000;
    } while (this.length < AC_MIN_LENGTH);
  }
  decodeBit(m: BitModel): number {
    const x = m.bit0Prob * (this.length >>> BM_LENGTH_SHIFT);
    const sym = this.value >= x ? 1 : 0;
    if (sym === 0) { this.length = x; ++m.bit0Count; } else { this.value -= x; this.length -= x; }
    if (this.length < AC_MIN_LENGTH) this.renorm();
    if (--m.bitsUntilUpdate === 0) m.update();
    return sym;
  }
  decodeSymbol(m: SymbolModel): number {
    let n: number, sym: number, x: number, y = this.length;
    if (m.decoderTable) {
      this.length = this.length >>> DM_LENGTH_SHIFT;
      const dv = Math.floor(this.value / this.length);
      const t = dv >>> m.tableShift;
      sym = m.decoderTable[t]!;
      n = m.decoderTable[t + 1]! + 1;
      while (n > sym + 1) { const k = (sym + n) >>> 1; if (m.distribution[k]! > dv) n = k; else sym = k; }
      x = m.distribution[sym]! * this.length;
      if (sym !== m.lastSymbol) y = m.distribution[sym + 1]! * this.length;
    } else {
      x = sym = 0;
      this.length = this.length >>> DM_LENGTH_SHIFT;
      n = m.symbols;
      let k = n >>> 1;
      do {
        const z = this.length * m.distribution[k]!;
        if (z > this.value) { n = k; y = z; } else { sym = k; x = z; }
      } while ((k = (sym + n) >>> 1) !== sym);
    }
    this.value -= x;
    this.length = y - x;
    if (this.length < AC_MIN_LENGTH) this.renorm();
    ++m.symbolCount[sym];
    if (--m.symbolsUntilUpdate === 0) m.update();
    return sym;
  }
  readBits(bits: number): number {
    if (bits > 19) {
      const lo = this.readShort();
      return (this.readBits(bits - 16) * 65536 + lo) >>> 0;
    }
    this.length = this.length >>> bits;
    const sym = Math.floor(this.value / this.length);
    this.value -= this.length * sym;
    if (this.length < AC_MIN_LENGTH) this.renorm();
    return sym;
  }
  readInt(): number {
    const lo = this.readShort();
    return this.readShort() * 65536 + lo;
  }
  /** Two 32-bit halves, low first (LASzip readInt64), as a BigInt. */
  readInt64(): bigint {
    const lo = this.readInt();
    return (BigInt(this.readInt()) << 32n) | BigInt(lo);
  }
  readShort(): number {
    this.length = this.length >>> 16;
    const sym = Math.floor(this.value / this.length);
    this.value -= this.length * sym;
    if (this.length < AC_MIN_LENGTH) this.renorm();
    return sym;
  }
}

/**
 * IntegerCompressor(dec, bits, contexts, bits_high 8, range 0) decompressor: a value is coded as a corrector
 * to a prediction, its magnitude class k by a per-context model, then the position within that class.
 */
export class IntegerDecompressor {
  private readonly mBits: SymbolModel[];
  private readonly corr0 = new BitModel();
  private readonly corr: (SymbolModel | undefined)[] = [];
  private readonly corrBits: number;
  private readonly corrRange: number;
  private readonly bitsHigh = 8;
  /** Magnitude class of the last corrector (LASzip getK(), which predictors use as a context). */
  k = 0;
  constructor(private readonly dec: ArithmeticDecoder, bits = 16, contexts = 1) {
    this.corrBits = bits > 0 && bits < 32 ? bits : 32;
    this.corrRange = this.corrBits < 32 ? 2 ** bits : 0;
    this.mBits = Array.from({ length: contexts }, () => new SymbolModel(this.corrBits + 1, false));
    for (let i = 1; i <= this.corrBits; i++) this.corr[i] = new SymbolModel(i <= this.bitsHigh ? 1 << i : 1 << this.bitsHigh, false);
  }
  decompress(pred: number, context = 0): number {
    const real = (pred + this.readCorrector(this.mBits[context]!)) | 0;
    if (!this.corrRange) return real;
    // fold back into [0, 2^bits) as LASzip does for fewer than 32 bits
    if (real < 0) return real + this.corrRange;
    return real >= this.corrRange ? real - this.corrRange : real;
  }
  private readCorrector(m: SymbolModel): number {
    const k = (this.k = this.dec.decodeSymbol(m));
    if (k === 0) return this.dec.decodeBit(this.corr0);
    // k = 32 (32-bit values only) codes nothing more: the corrector is the minimum, -2^31
    if (k >= 32) return -0x80000000;
    let c: number;
    if (k <= this.bitsHigh) c = this.dec.decodeSymbol(this.corr[k]!);
    else {
      const k1 = k - this.bitsHigh;
      c = this.dec.decodeSymbol(this.corr[k]!) * 2 ** k1 + this.dec.readBits(k1);
    }
    // [0, 2^k) back to [-(2^k - 1), -2^(k-1)] ∪ [2^(k-1) + 1, 2^k]
    return c >= 2 ** (k - 1) ? c + 1 : c - (2 ** k - 1);
  }
}
