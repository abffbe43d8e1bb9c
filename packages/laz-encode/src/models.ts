/**
 * LASzip's adaptive models (arithmeticmodel.cpp: ArithmeticModel and ArithmeticBitModel), the one home
 * shared by this package's encoder and @vantage/las's decoder, so both sides adapt identically.
 * All values are unsigned 32-bit held in doubles: every product below stays under 2^32 (a count is at
 * most the total it is scaled by, and scale * total <= 2^31), so it is exact and `>>>` may fold it.
 */

export const BM_LENGTH_SHIFT = 13;
const BM_MAX_COUNT = 1 << BM_LENGTH_SHIFT;
export const DM_LENGTH_SHIFT = 15;
const DM_MAX_COUNT = 1 << DM_LENGTH_SHIFT;

/**
 * Adaptive multi-symbol model (LASzip ArithmeticModel). `compress` says which side uses it, as in LASzip:
 * only a decoder of more than 16 symbols needs the decoder table, which speeds up finding the symbol
 * of a value; the encoder never reads it, so it is not built there.
 */
export class SymbolModel {
  readonly symbols: number;
  readonly lastSymbol: number;
  readonly distribution: Uint32Array;
  readonly symbolCount: Uint32Array;
  /** For decoding only: decoderTable[v >>> tableShift] is the first symbol a scaled value v may be. */
  readonly decoderTable: Uint32Array | undefined;
  readonly tableSize: number;
  readonly tableShift: number;
  totalCount = 0;
  updateCycle = 0;
  symbolsUntilUpdate = 0;

  constructor(symbols: number, compress: boolean) {
    if (!Number.isInteger(symbols) || symbols < 2 || symbols > 1 << 11) throw new Error(`invalid number of symbols ${symbols}`);
    this.symbols = symbols;
    this.lastSymbol = symbols - 1;
    if (!compress && symbols > 16) {
      let tableBits = 3;
      while (symbols > 1 << (tableBits + 2)) ++tableBits;
      this.tableSize = 1 << tableBits;
      this.tableShift = DM_LENGTH_SHIFT - tableBits;
      this.decoderTable = new Uint32Array(this.tableSize + 2);
    } else {
      this.tableSize = 0;
      this.tableShift = 0;
      this.decoderTable = undefined;
    }
    this.distribution = new Uint32Array(symbols);
    this.symbolCount = new Uint32Array(symbols);
    this.init();
  }

  init(): void {
    this.totalCount = 0;
    this.updateCycle = this.symbols;
    this.symbolCount.fill(1);
    this.update();
    this.symbolsUntilUpdate = this.updateCycle = (this.symbols + 6) >>> 1;
  }

  update(): void {
    const n = this.symbols;
    const count = this.symbolCount;
    if ((this.totalCount += this.updateCycle) > DM_MAX_COUNT) {
      let total = 0;
      for (let i = 0; i < n; i++) {
        const c = (count[i]! + 1) >>> 1;
        count[i] = c;
        total += c;
      }
      this.totalCount = total;
    }
    const scale = Math.floor(0x80000000 / this.totalCount);
    const dist = this.distribution;
    const table = this.decoderTable;
    let sum = 0;
    if (!table) {
      for (let k = 0; k < n; k++) {
        dist[k] = (scale * sum) >>> (31 - DM_LENGTH_SHIFT);
        sum += count[k]!;
      }
    } else {
      const shift = this.tableShift;
      let s = 0;
      for (let k = 0; k < n; k++) {
        const d = (scale * sum) >>> (31 - DM_LENGTH_SHIFT);
        dist[k] = d;
        sum += count[k]!;
        const w = d >>> shift;
        while (s < w) table[++s] = k - 1;
      }
      table[0] = 0;
      while (s <= this.tableSize) table[++s] = n - 1;
    }
    let cycle = (5 * this.updateCycle) >>> 2;
    const maxCycle = (n + 6) << 3;
    if (cycle > maxCycle) cycle = maxCycle;
    this.updateCycle = cycle;
    this.symbolsUntilUpdate = cycle;
  }
}

/** Adaptive binary model (LASzip ArithmeticBitModel); the same for encoding and decoding. */
export class BitModel {
  bit0Count = 1;
  bitCount = 2;
  bit0Prob = 1 << (BM_LENGTH_SHIFT - 1);
  updateCycle = 4;
  bitsUntilUpdate = 4;

  init(): void {
    this.bit0Count = 1;
    this.bitCount = 2;
    this.bit0Prob = 1 << (BM_LENGTH_SHIFT - 1);
    this.updateCycle = this.bitsUntilUpdate = 4;
  }

  update(): void {
    if ((this.bitCount += this.updateCycle) > BM_MAX_COUNT) {
      this.bitCount = (this.bitCount + 1) >>> 1;
      this.bit0Count = (this.bit0Count + 1) >>> 1;
      if (this.bit0Count === this.bitCount) ++this.bitCount;
    }
    const scale = Math.floor(0x80000000 / this.bitCount);
    this.bit0Prob = (this.bit0Count * scale) >>> (31 - BM_LENGTH_SHIFT);
    let cycle = (5 * this.updateCycle) >>> 2;
    if (cycle > 64) cycle = 64;
    this.updateCycle = cycle;
    this.bitsUntilUpdate = cycle;
  }
}
