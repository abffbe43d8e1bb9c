/**
 * LASzip "point-wise chunked" compressor, item versions 2:
 * POINT10 v2, GPSTIME11 v2, RGB12 v2, BYTE v2 (PDRF 0-3 + extra bytes).
 * One chunk = first record raw, then all following records through one arithmetic coder.
 */
import { ArithmeticEncoder, IntegerCompressor, u8Clamp } from './arith.js';
import { SymbolModel } from './models.js';
import { GpsTimeCoder, Median5Set, NUMBER_RETURN_LEVEL, NUMBER_RETURN_MAP } from './common.js';

const i32 = (b: Uint8Array, o: number): number => b[o] | (b[o + 1] << 8) | (b[o + 2] << 16) | (b[o + 3] << 24);
const u16 = (b: Uint8Array, o: number): number => b[o] | (b[o + 1] << 8);

export interface V2Layout {
  hasGps: boolean;
  rgbOffset: number; // -1 when none
  extraOffset: number;
  extraCount: number;
}

export function v2Layout(pdrf: number, recordLength: number): V2Layout {
  const base = [20, 28, 26, 34][pdrf];
  const hasGps = pdrf === 1 || pdrf === 3;
  const rgbOffset = pdrf === 2 ? 20 : pdrf === 3 ? 28 : -1;
  return { hasGps, rgbOffset, extraOffset: base, extraCount: recordLength - base };
}

export function compressChunkV2(layout: V2Layout, recordLength: number, rec: Uint8Array, count: number): Uint8Array {
  const enc = new ArithmeticEncoder(Math.max(1024, count * 12));
  const { hasGps, rgbOffset, extraOffset, extraCount } = layout;

  // ---- POINT10 state
  const mChanged = new SymbolModel(64, true);
  const icIntensity = new IntegerCompressor(16, 4);
  const mScanAngle = [new SymbolModel(256, true), new SymbolModel(256, true)];
  const icPsid = new IntegerCompressor(16);
  const mBitByte: (SymbolModel | undefined)[] = new Array(256);
  const mClass: (SymbolModel | undefined)[] = new Array(256);
  const mUser: (SymbolModel | undefined)[] = new Array(256);
  const icDx = new IntegerCompressor(32, 2);
  const icDy = new IntegerCompressor(32, 22);
  const icZ = new IntegerCompressor(32, 20);
  const medX = new Median5Set(16);
  const medY = new Median5Set(16);
  const lastIntensity = new Uint16Array(16);
  const lastHeight = new Int32Array(8);

  let lx = i32(rec, 0);
  let ly = i32(rec, 4);
  let lz = i32(rec, 8);
  let lIntensity = u16(rec, 12);
  void lIntensity;
  let lBit = rec[14];
  let lClass = rec[15];
  let lAngle = rec[16];
  let lUser = rec[17];
  let lPsid = u16(rec, 18);

  // ---- GPSTIME11 state
  const gps = hasGps ? new GpsTimeCoder(false, i32(rec, 20) >>> 0, i32(rec, 24)) : null;

  // ---- RGB12 state
  let mRgbUsed: SymbolModel | null = null;
  let mRgb: SymbolModel[] = [];
  let lr = 0, lg = 0, lb = 0;
  if (rgbOffset >= 0) {
    mRgbUsed = new SymbolModel(128, true);
    mRgb = [0, 1, 2, 3, 4, 5].map(() => new SymbolModel(256, true));
    lr = u16(rec, rgbOffset);
    lg = u16(rec, rgbOffset + 2);
    lb = u16(rec, rgbOffset + 4);
  }

  // ---- BYTE state
  const mByte: SymbolModel[] = [];
  const lastBytes = new Uint8Array(extraCount);
  for (let i = 0; i < extraCount; i++) {
    mByte.push(new SymbolModel(256, true));
    lastBytes[i] = rec[extraOffset + i];
  }

  for (let p = 1; p < count; p++) {
    const o = p * recordLength;
    // ================= POINT10 v2
    const bit = rec[o + 14];
    const r = bit & 7;
    const n = (bit >> 3) & 7;
    const m = NUMBER_RETURN_MAP[n * 8 + r];
    const l = NUMBER_RETURN_LEVEL[n * 8 + r];
    const intensity = u16(rec, o + 12);
    const cls = rec[o + 15];
    const angle = rec[o + 16];
    const user = rec[o + 17];
    const psid = u16(rec, o + 18);
    const changed =
      ((lBit !== bit ? 1 : 0) << 5) |
      ((lastIntensity[m] !== intensity ? 1 : 0) << 4) |
      ((lClass !== cls ? 1 : 0) << 3) |
      ((lAngle !== angle ? 1 : 0) << 2) |
      ((lUser !== user ? 1 : 0) << 1) |
      (lPsid !== psid ? 1 : 0);
    enc.encodeSymbol(mChanged, changed);
    if (changed & 32) {
      let mm = mBitByte[lBit];
      if (!mm) mm = mBitByte[lBit] = new SymbolModel(256, true);
      enc.encodeSymbol(mm, bit);
    }
    if (changed & 16) {
      icIntensity.compress(enc, lastIntensity[m], intensity, m < 3 ? m : 3);
      lastIntensity[m] = intensity;
    }
    if (changed & 8) {
      let mm = mClass[lClass];
      if (!mm) mm = mClass[lClass] = new SymbolModel(256, true);
      enc.encodeSymbol(mm, cls);
    }
    if (changed & 4) {
      enc.encodeSymbol(mScanAngle[(bit >> 6) & 1], (angle - lAngle) & 0xff);
    }
    if (changed & 2) {
      let mm = mUser[lUser];
      if (!mm) mm = mUser[lUser] = new SymbolModel(256, true);
      enc.encodeSymbol(mm, user);
    }
    if (changed & 1) {
      icPsid.compress(enc, lPsid, psid, 0);
    }
    const x = i32(rec, o);
    const y = i32(rec, o + 4);
    const z = i32(rec, o + 8);
    const n1 = n === 1 ? 1 : 0;
    let diff = (x - lx) | 0;
    icDx.compress(enc, medX.get(m), diff, n1);
    medX.add(m, diff);
    let kBits = icDx.k;
    diff = (y - ly) | 0;
    icDy.compress(enc, medY.get(m), diff, n1 + (kBits < 20 ? kBits & ~1 : 20));
    medY.add(m, diff);
    kBits = (icDx.k + icDy.k) >>> 1;
    icZ.compress(enc, lastHeight[l], z, n1 + (kBits < 18 ? kBits & ~1 : 18));
    lastHeight[l] = z;
    lx = x;
    ly = y;
    lz = z;
    lBit = bit;
    lClass = cls;
    lAngle = angle;
    lUser = user;
    lPsid = psid;

    // ================= GPSTIME11 v2
    if (gps) gps.write(enc, i32(rec, o + 20) >>> 0, i32(rec, o + 24));

    // ================= RGB12 v2
    if (mRgbUsed) {
      const q = o + rgbOffset;
      const cr = u16(rec, q);
      const cg = u16(rec, q + 2);
      const cb = u16(rec, q + 4);
      encodeRgb(enc, mRgbUsed, mRgb, lr, lg, lb, cr, cg, cb);
      lr = cr;
      lg = cg;
      lb = cb;
    }

    // ================= BYTE v2
    for (let i = 0; i < extraCount; i++) {
      const v = rec[o + extraOffset + i];
      enc.encodeSymbol(mByte[i], (v - lastBytes[i]) & 0xff);
      lastBytes[i] = v;
    }
  }
  void lz;
  enc.done();

  const first = recordLength;
  const out = new Uint8Array(first + enc.size);
  out.set(rec.subarray(0, first), 0);
  out.set(enc.bytes(), first);
  return out;
}

/** RGB12 v2 / RGB14 v3 colour coding (identical algorithms). Returns the 'byte used' symbol. */
export function encodeRgb(
  enc: ArithmeticEncoder,
  mUsed: SymbolModel,
  m: SymbolModel[],
  lr: number,
  lg: number,
  lb: number,
  r: number,
  g: number,
  b: number,
): number {
  let sym =
    ((lr & 0xff) !== (r & 0xff) ? 1 : 0) |
    ((lr & 0xff00) !== (r & 0xff00) ? 2 : 0) |
    ((lg & 0xff) !== (g & 0xff) ? 4 : 0) |
    ((lg & 0xff00) !== (g & 0xff00) ? 8 : 0) |
    ((lb & 0xff) !== (b & 0xff) ? 16 : 0) |
    ((lb & 0xff00) !== (b & 0xff00) ? 32 : 0);
  if ((r & 0xff) !== (g & 0xff) || (r & 0xff) !== (b & 0xff) || (r & 0xff00) !== (g & 0xff00) || (r & 0xff00) !== (b & 0xff00)) {
    sym |= 64;
  }
  enc.encodeSymbol(mUsed, sym);
  let diffL = 0;
  let diffH = 0;
  if (sym & 1) {
    diffL = (r & 0xff) - (lr & 0xff);
    enc.encodeSymbol(m[0], diffL & 0xff);
  }
  if (sym & 2) {
    diffH = (r >> 8) - (lr >> 8);
    enc.encodeSymbol(m[1], diffH & 0xff);
  }
  if (sym & 64) {
    if (sym & 4) {
      const corr = (g & 0xff) - u8Clamp(diffL + (lg & 0xff));
      enc.encodeSymbol(m[2], corr & 0xff);
    }
    if (sym & 16) {
      diffL = Math.trunc((diffL + (g & 0xff) - (lg & 0xff)) / 2);
      const corr = (b & 0xff) - u8Clamp(diffL + (lb & 0xff));
      enc.encodeSymbol(m[4], corr & 0xff);
    }
    if (sym & 8) {
      const corr = (g >> 8) - u8Clamp(diffH + (lg >> 8));
      enc.encodeSymbol(m[3], corr & 0xff);
    }
    if (sym & 32) {
      diffH = Math.trunc((diffH + (g >> 8) - (lg >> 8)) / 2);
      const corr = (b >> 8) - u8Clamp(diffH + (lb >> 8));
      enc.encodeSymbol(m[5], corr & 0xff);
    }
  }
  return sym;
}
