/** Shared LASzip helpers: streaming median, return-number context tables, GPS time coder. */
import { ArithmeticEncoder, IntegerCompressor } from './arith.js';
import { SymbolModel } from './models.js';

/** LASzip StreamingMedian5, packed: 5 values + "high" flag per slot, many slots in one array. */
export class Median5Set {
  readonly v: Int32Array;
  readonly high: Uint8Array;
  constructor(n: number) {
    this.v = new Int32Array(n * 5);
    this.high = new Uint8Array(n).fill(1);
  }
  get(i: number): number {
    return this.v[i * 5 + 2];
  }
  add(i: number, x: number): void {
    const v = this.v;
    const o = i * 5;
    if (this.high[i]) {
      if (x < v[o + 2]) {
        v[o + 4] = v[o + 3];
        v[o + 3] = v[o + 2];
        if (x < v[o]) {
          v[o + 2] = v[o + 1];
          v[o + 1] = v[o];
          v[o] = x;
        } else if (x < v[o + 1]) {
          v[o + 2] = v[o + 1];
          v[o + 1] = x;
        } else {
          v[o + 2] = x;
        }
      } else {
        if (x < v[o + 3]) {
          v[o + 4] = v[o + 3];
          v[o + 3] = x;
        } else {
          v[o + 4] = x;
        }
        this.high[i] = 0;
      }
    } else {
      if (v[o + 2] < x) {
        v[o] = v[o + 1];
        v[o + 1] = v[o + 2];
        if (v[o + 4] < x) {
          v[o + 2] = v[o + 3];
          v[o + 3] = v[o + 4];
          v[o + 4] = x;
        } else if (v[o + 3] < x) {
          v[o + 2] = v[o + 3];
          v[o + 3] = x;
        } else {
          v[o + 2] = x;
        }
      } else {
        if (v[o + 1] < x) {
          v[o] = v[o + 1];
          v[o + 1] = x;
        } else {
          v[o] = x;
        }
        this.high[i] = 1;
      }
    }
  }
}

function table(rows: number[][]): Uint8Array {
  return Uint8Array.from(rows.flat());
}

/** number_return_map[n][r] (8x8) of LASzip v2. */
export const NUMBER_RETURN_MAP = table([
  [15, 14, 13, 12, 11, 10, 9, 8],
  [14, 0, 1, 3, 6, 10, 10, 9],
  [13, 1, 2, 4, 7, 11, 11, 10],
  [12, 3, 4, 5, 8, 12, 12, 11],
  [11, 6, 7, 8, 9, 13, 13, 12],
  [10, 10, 11, 12, 13, 14, 14, 13],
  [9, 10, 11, 12, 13, 14, 15, 14],
  [8, 9, 10, 11, 12, 13, 14, 15],
]);

/** number_return_level[n][r] (8x8) of LASzip v2. */
export const NUMBER_RETURN_LEVEL = table([
  [0, 1, 2, 3, 4, 5, 6, 7],
  [1, 0, 1, 2, 3, 4, 5, 6],
  [2, 1, 0, 1, 2, 3, 4, 5],
  [3, 2, 1, 0, 1, 2, 3, 4],
  [4, 3, 2, 1, 0, 1, 2, 3],
  [5, 4, 3, 2, 1, 0, 1, 2],
  [6, 5, 4, 3, 2, 1, 0, 1],
  [7, 6, 5, 4, 3, 2, 1, 0],
]);

/** number_return_map_6ctx[n][r] (16x16) of LASzip v3. */
export const NUMBER_RETURN_MAP_6CTX = table([
  [0, 1, 2, 3, 4, 5, 3, 4, 4, 5, 5, 5, 5, 5, 5, 5],
  [1, 0, 1, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3],
  [2, 1, 2, 4, 4, 4, 4, 4, 4, 4, 4, 3, 3, 3, 3, 3],
  [3, 3, 4, 5, 4, 4, 4, 4, 4, 4, 4, 4, 4, 4, 4, 4],
  [4, 3, 4, 4, 5, 4, 4, 4, 4, 4, 4, 4, 4, 4, 4, 4],
  [5, 3, 4, 4, 4, 5, 4, 4, 4, 4, 4, 4, 4, 4, 4, 4],
  [3, 3, 4, 4, 4, 4, 5, 4, 4, 4, 4, 4, 4, 4, 4, 4],
  [4, 3, 4, 4, 4, 4, 4, 5, 4, 4, 4, 4, 4, 4, 4, 4],
  [4, 3, 4, 4, 4, 4, 4, 4, 5, 4, 4, 4, 4, 4, 4, 4],
  [5, 3, 4, 4, 4, 4, 4, 4, 4, 5, 4, 4, 4, 4, 4, 4],
  [5, 3, 4, 4, 4, 4, 4, 4, 4, 4, 5, 4, 4, 4, 4, 4],
  [5, 3, 3, 4, 4, 4, 4, 4, 4, 4, 4, 5, 5, 4, 4, 4],
  [5, 3, 3, 4, 4, 4, 4, 4, 4, 4, 4, 5, 5, 5, 4, 4],
  [5, 3, 3, 4, 4, 4, 4, 4, 4, 4, 4, 4, 5, 5, 5, 4],
  [5, 3, 3, 4, 4, 4, 4, 4, 4, 4, 4, 4, 4, 5, 5, 5],
  [5, 3, 3, 4, 4, 4, 4, 4, 4, 4, 4, 4, 4, 4, 5, 5],
]);

/** number_return_level_8ctx[n][r] (16x16) of LASzip v3. */
export const NUMBER_RETURN_LEVEL_8CTX = (() => {
  const t = new Uint8Array(256);
  for (let n = 0; n < 16; n++) for (let r = 0; r < 16; r++) t[n * 16 + r] = Math.min(7, Math.abs(n - r));
  return t;
})();

export const GPS_MULTI = 500;
export const GPS_MULTI_MINUS = -10;

/**
 * GPS time coder state for one stream (LASzip GPSTIME11 v2 / POINT14 v3 gps part).
 * Times are handled as raw 64-bit patterns split in (lo uint32, hi int32).
 * `v3` switches between the v2 symbol layout (6 / 516 symbols, with "unchanged") and
 * the v3 layout (5 / 515 symbols, called only when the time changed).
 */
export class GpsTimeCoder {
  readonly mMulti: SymbolModel;
  readonly m0diff: SymbolModel;
  readonly ic = new IntegerCompressor(32, 9);
  readonly lastLo = new Uint32Array(4);
  readonly lastHi = new Int32Array(4);
  readonly lastDiff = new Int32Array(4);
  readonly extreme = new Int32Array(4);
  last = 0;
  next = 0;
  private readonly v3: boolean;
  private readonly codeFull: number;

  constructor(v3: boolean, lo: number, hi: number) {
    this.v3 = v3;
    this.codeFull = v3 ? GPS_MULTI - GPS_MULTI_MINUS + 1 : GPS_MULTI - GPS_MULTI_MINUS + 2;
    this.mMulti = new SymbolModel(v3 ? GPS_MULTI - GPS_MULTI_MINUS + 5 : GPS_MULTI - GPS_MULTI_MINUS + 6, true);
    this.m0diff = new SymbolModel(v3 ? 5 : 6, true);
    this.lastLo[0] = lo;
    this.lastHi[0] = hi;
  }

  /** 64-bit difference (this - last[seq]) if it fits int32, else NaN. */
  private diff32(lo: number, hi: number, seq: number): number {
    const dh = hi - this.lastHi[seq];
    if (dh < -1 || dh > 1) return NaN;
    const d = dh * 4294967296 + (lo - this.lastLo[seq]);
    return d >= -0x80000000 && d <= 0x7fffffff ? d : NaN;
  }

  /** Encode one time value (lo, hi = raw bit halves). */
  write(enc: ArithmeticEncoder, lo: number, hi: number): void {
    const v3 = this.v3;
    for (;;) {
      const last = this.last;
      if (this.lastDiff[last] === 0) {
        if (!v3 && lo === this.lastLo[last] && hi === this.lastHi[last]) {
          enc.encodeSymbol(this.m0diff, 0);
          return;
        }
        const d = this.diff32(lo, hi, last);
        if (d === d) {
          enc.encodeSymbol(this.m0diff, v3 ? 0 : 1);
          this.ic.compress(enc, 0, d, 0);
          this.lastDiff[last] = d;
          this.extreme[last] = 0;
        } else {
          let found = 0;
          for (let i = 1; i < 4; i++) {
            const od = this.diff32(lo, hi, (last + i) & 3);
            if (od === od) {
              found = i;
              break;
            }
          }
          if (found) {
            enc.encodeSymbol(this.m0diff, v3 ? found + 1 : found + 2);
            this.last = (last + found) & 3;
            continue;
          }
          enc.encodeSymbol(this.m0diff, v3 ? 1 : 2);
          this.ic.compress(enc, this.lastHi[last], hi, 8);
          enc.writeInt(lo);
          this.next = (this.next + 1) & 3;
          this.last = this.next;
          this.lastDiff[this.last] = 0;
          this.extreme[this.last] = 0;
        }
        this.lastLo[this.last] = lo;
        this.lastHi[this.last] = hi;
        return;
      } else {
        if (!v3 && lo === this.lastLo[last] && hi === this.lastHi[last]) {
          enc.encodeSymbol(this.mMulti, GPS_MULTI - GPS_MULTI_MINUS + 1);
          return;
        }
        const d = this.diff32(lo, hi, last);
        if (d === d) {
          const ld = this.lastDiff[last];
          const mf = Math.fround(Math.fround(d) / Math.fround(ld));
          let multi: number;
          if (mf >= 0) multi = Math.trunc(Math.fround(mf + 0.5));
          else multi = Math.trunc(Math.fround(mf - 0.5));
          if (!(multi === multi)) multi = 0; // NaN cannot happen (ld != 0), keep it safe
          if (multi === 1) {
            enc.encodeSymbol(this.mMulti, 1);
            this.ic.compress(enc, ld, d, 1);
            this.extreme[last] = 0;
          } else if (multi > 0) {
            if (multi < GPS_MULTI) {
              enc.encodeSymbol(this.mMulti, multi);
              this.ic.compress(enc, Math.imul(multi, ld), d, multi < 10 ? 2 : 3);
            } else {
              enc.encodeSymbol(this.mMulti, GPS_MULTI);
              this.ic.compress(enc, Math.imul(GPS_MULTI, ld), d, 4);
              if (++this.extreme[last] > 3) {
                this.lastDiff[last] = d;
                this.extreme[last] = 0;
              }
            }
          } else if (multi < 0) {
            if (multi > GPS_MULTI_MINUS) {
              enc.encodeSymbol(this.mMulti, GPS_MULTI - multi);
              this.ic.compress(enc, Math.imul(multi, ld), d, 5);
            } else {
              enc.encodeSymbol(this.mMulti, GPS_MULTI - GPS_MULTI_MINUS);
              this.ic.compress(enc, Math.imul(GPS_MULTI_MINUS, ld), d, 6);
              if (++this.extreme[last] > 3) {
                this.lastDiff[last] = d;
                this.extreme[last] = 0;
              }
            }
          } else {
            enc.encodeSymbol(this.mMulti, 0);
            this.ic.compress(enc, 0, d, 7);
            if (++this.extreme[last] > 3) {
              this.lastDiff[last] = d;
              this.extreme[last] = 0;
            }
          }
        } else {
          let found = 0;
          for (let i = 1; i < 4; i++) {
            const od = this.diff32(lo, hi, (last + i) & 3);
            if (od === od) {
              found = i;
              break;
            }
          }
          if (found) {
            enc.encodeSymbol(this.mMulti, this.codeFull + found);
            this.last = (last + found) & 3;
            continue;
          }
          enc.encodeSymbol(this.mMulti, this.codeFull);
          this.ic.compress(enc, this.lastHi[last], hi, 8);
          enc.writeInt(lo);
          this.next = (this.next + 1) & 3;
          this.last = this.next;
          this.lastDiff[this.last] = 0;
          this.extreme[this.last] = 0;
        }
        this.lastLo[this.last] = lo;
        this.lastHi[this.last] = hi;
        return;
      }
    }
  }
}
