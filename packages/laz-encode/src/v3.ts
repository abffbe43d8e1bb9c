/**
 * LASzip "layered chunked" compressor, item versions 3 (LAS 1.4 PDRF 6-8):
 * POINT14 v3, RGB14 v3, RGBNIR14 v3, BYTE14 v3, with all four scanner-channel contexts.
 * Chunk = first record raw, u32 point count, u32 size of every layer, then the layers.
 */
import { ArithmeticEncoder, IntegerCompressor } from './arith.js';
import { SymbolModel } from './models.js';
import { GpsTimeCoder, Median5Set, NUMBER_RETURN_LEVEL_8CTX, NUMBER_RETURN_MAP_6CTX } from './common.js';
import { encodeRgb } from './v2.js';

const i32 = (b: Uint8Array, o: number): number => b[o] | (b[o + 1] << 8) | (b[o + 2] << 16) | (b[o + 3] << 24);
const u16 = (b: Uint8Array, o: number): number => b[o] | (b[o + 1] << 8);
const i16 = (b: Uint8Array, o: number): number => ((b[o] | (b[o + 1] << 8)) << 16) >> 16;

/*
 * Scanner-channel hand-over from POINT14 to the other items follows LASzip (mirrored by
 * laz-perf): the per-point context is 0 unless POINT14 switched channel at this very point.
 * So RGB/NIR/extra-byte contexts flip back to 0 after a switch; and on a switch to an
 * already-used context the "last" values still come from the previous context. Verified
 * against laz-perf with 4-channel data (a "persistent channel" variant does not decode).
 */

class Last14 {
  x = 0; y = 0; z = 0; intensity = 0; r = 0; n = 0; classFlags = 0; sdf = 0; eof = 0;
  cls = 0; user = 0; angle = 0; psid = 0; gpsLo = 0; gpsHi = 0; gpsChange = 0;
  copyFrom(o: Last14): void {
    this.x = o.x; this.y = o.y; this.z = o.z; this.intensity = o.intensity; this.r = o.r; this.n = o.n;
    this.classFlags = o.classFlags; this.sdf = o.sdf; this.eof = o.eof; this.cls = o.cls; this.user = o.user;
    this.angle = o.angle; this.psid = o.psid; this.gpsLo = o.gpsLo; this.gpsHi = o.gpsHi; this.gpsChange = o.gpsChange;
  }
  read(b: Uint8Array, o: number): void {
    this.x = i32(b, o); this.y = i32(b, o + 4); this.z = i32(b, o + 8); this.intensity = u16(b, o + 12);
    const rn = b[o + 14]; this.r = rn & 15; this.n = rn >> 4;
    const f = b[o + 15]; this.classFlags = f & 15; this.sdf = (f >> 6) & 1; this.eof = f >> 7;
    this.cls = b[o + 16]; this.user = b[o + 17]; this.angle = i16(b, o + 18); this.psid = u16(b, o + 20);
    this.gpsLo = i32(b, o + 22) >>> 0; this.gpsHi = i32(b, o + 26);
  }
}

class Ctx14 {
  readonly mChanged = Array.from({ length: 8 }, () => new SymbolModel(128, true));
  readonly mScannerChannel = new SymbolModel(3, true);
  readonly mNumberOfReturns: (SymbolModel | undefined)[] = new Array(16);
  readonly mReturnNumber: (SymbolModel | undefined)[] = new Array(16);
  readonly mReturnNumberGpsSame = new SymbolModel(13, true);
  readonly icDX = new IntegerCompressor(32, 2);
  readonly icDY = new IntegerCompressor(32, 22);
  readonly icZ = new IntegerCompressor(32, 20);
  readonly mClass: (SymbolModel | undefined)[] = new Array(64);
  readonly mFlags: (SymbolModel | undefined)[] = new Array(64);
  readonly mUser: (SymbolModel | undefined)[] = new Array(64);
  readonly icIntensity = new IntegerCompressor(16, 4);
  readonly icScanAngle = new IntegerCompressor(16, 2);
  readonly icPsid = new IntegerCompressor(16);
  readonly gps: GpsTimeCoder;
  readonly medX = new Median5Set(12);
  readonly medY = new Median5Set(12);
  readonly lastZ = new Int32Array(8);
  readonly lastIntensity = new Uint16Array(8);
  readonly last = new Last14();
  constructor(from: Last14) {
    this.lastZ.fill(from.z);
    this.lastIntensity.fill(from.intensity);
    this.gps = new GpsTimeCoder(true, from.gpsLo, from.gpsHi);
    this.last.copyFrom(from);
    this.last.gpsChange = 0;
  }
}

class RgbCtx {
  readonly mUsed = new SymbolModel(128, true);
  readonly m = Array.from({ length: 6 }, () => new SymbolModel(256, true));
  readonly mNirUsed = new SymbolModel(4, true);
  readonly mNir = [new SymbolModel(256, true), new SymbolModel(256, true)];
  r = 0; g = 0; b = 0; nir = 0;
}

class BytesCtx {
  readonly m: SymbolModel[];
  readonly last: Uint8Array;
  constructor(n: number, from: Uint8Array) {
    this.m = Array.from({ length: n }, () => new SymbolModel(256, true));
    this.last = Uint8Array.from(from);
  }
}

export interface V3Layout {
  rgb: boolean;
  nir: boolean;
  extraOffset: number;
  extraCount: number;
}

export function v3Layout(pdrf: number, recordLength: number): V3Layout {
  const base = pdrf === 6 ? 30 : pdrf === 7 ? 36 : 38;
  return { rgb: pdrf >= 7, nir: pdrf === 8, extraOffset: base, extraCount: recordLength - base };
}

export function compressChunkV3(layout: V3Layout, recordLength: number, rec: Uint8Array, count: number): Uint8Array {
  const cap = Math.max(1024, count * 2);
  const encXY = new ArithmeticEncoder(cap * 3);
  const encZ = new ArithmeticEncoder(cap);
  const encClass = new ArithmeticEncoder(1024);
  const encFlags = new ArithmeticEncoder(1024);
  const encIntensity = new ArithmeticEncoder(cap);
  const encAngle = new ArithmeticEncoder(1024);
  const encUser = new ArithmeticEncoder(1024);
  const encPsid = new ArithmeticEncoder(1024);
  const encGps = new ArithmeticEncoder(cap);
  let chClass = false, chFlags = false, chIntensity = false, chAngle = false, chUser = false, chPsid = false, chGps = false;

  const { rgb, nir, extraOffset, extraCount } = layout;
  const encRgb = rgb ? new ArithmeticEncoder(cap) : null;
  const encNir = nir ? new ArithmeticEncoder(cap) : null;
  let chRgb = false, chNir = false;
  const encBytes: ArithmeticEncoder[] = [];
  const chBytes = new Uint8Array(extraCount);
  for (let i = 0; i < extraCount; i++) encBytes.push(new ArithmeticEncoder(4096));

  const pt = new Last14();
  pt.read(rec, 0);
  const ctxs: (Ctx14 | undefined)[] = [undefined, undefined, undefined, undefined];
  let current = (rec[15] >> 4) & 3;
  ctxs[current] = new Ctx14(pt);

  // secondary items: context handed over by POINT14
  const rgbCtxs: (RgbCtx | undefined)[] = [undefined, undefined, undefined, undefined];
  const byteCtxs: (BytesCtx | undefined)[] = [undefined, undefined, undefined, undefined];
  let rgbCurrent = current;
  let bytesCurrent = current;
  const rgbOff = 30;
  if (rgb) {
    const c = new RgbCtx();
    c.r = u16(rec, rgbOff); c.g = u16(rec, rgbOff + 2); c.b = u16(rec, rgbOff + 4);
    if (nir) c.nir = u16(rec, rgbOff + 6);
    rgbCtxs[rgbCurrent] = c;
  }
  if (extraCount) byteCtxs[bytesCurrent] = new BytesCtx(extraCount, rec.subarray(extraOffset, extraOffset + extraCount));

  for (let p = 1; p < count; p++) {
    const o = p * recordLength;
    pt.read(rec, o);
    let cur = ctxs[current]!;
    let last = cur.last;
    const lpr = (last.r === 1 ? 1 : 0) + (last.r >= last.n ? 2 : 0) + (last.gpsChange ? 4 : 0);
    const sc = (rec[o + 15] >> 4) & 3;
    if (sc !== current && ctxs[sc]) last = ctxs[sc]!.last;
    const psChange = pt.psid !== last.psid ? 1 : 0;
    const gpsChange = pt.gpsLo !== last.gpsLo || pt.gpsHi !== last.gpsHi ? 1 : 0;
    const saChange = pt.angle !== last.angle ? 1 : 0;
    const lastN = last.n;
    const lastR = last.r;
    const n = pt.n;
    const r = pt.r;
    let changed = ((sc !== current ? 1 : 0) << 6) | (psChange << 5) | (gpsChange << 4) | (saChange << 3) | ((n !== lastN ? 1 : 0) << 2);
    if (r !== lastR) {
      if (r === ((lastR + 1) & 15)) changed |= 1;
      else if (r === ((lastR + 15) & 15)) changed |= 2;
      else changed |= 3;
    }
    encXY.encodeSymbol(cur.mChanged[lpr], changed);
    let context = 0;
    if (changed & 64) {
      const diff = sc - current;
      encXY.encodeSymbol(cur.mScannerChannel, diff > 0 ? diff - 1 : diff + 3);
      if (!ctxs[sc]) {
        ctxs[sc] = new Ctx14(cur.last);
        last = ctxs[sc]!.last;
      }
      current = sc;
      context = sc;
      cur = ctxs[sc]!;
    }
    const c = cur;
    if (changed & 4) {
      let m = c.mNumberOfReturns[lastN];
      if (!m) m = c.mNumberOfReturns[lastN] = new SymbolModel(16, true);
      encXY.encodeSymbol(m, n);
    }
    if ((changed & 3) === 3) {
      if (gpsChange) {
        let m = c.mReturnNumber[lastR];
        if (!m) m = c.mReturnNumber[lastR] = new SymbolModel(16, true);
        encXY.encodeSymbol(m, r);
      } else {
        const diff = r - lastR;
        encXY.encodeSymbol(c.mReturnNumberGpsSame, diff > 1 ? diff - 2 : diff + 14);
      }
    }
    const m = NUMBER_RETURN_MAP_6CTX[n * 16 + r];
    const l = NUMBER_RETURN_LEVEL_8CTX[n * 16 + r];
    const cpr = (r === 1 ? 1 : 0) + (r >= n ? 2 : 0);
    const n1 = n === 1 ? 1 : 0;
    const mi = (m << 1) | gpsChange;
    let diff = (pt.x - last.x) | 0;
    c.icDX.compress(encXY, c.medX.get(mi), diff, n1);
    c.medX.add(mi, diff);
    let k = c.icDX.k;
    diff = (pt.y - last.y) | 0;
    c.icDY.compress(encXY, c.medY.get(mi), diff, n1 + (k < 20 ? k & ~1 : 20));
    c.medY.add(mi, diff);
    // Z layer
    k = (c.icDX.k + c.icDY.k) >>> 1;
    c.icZ.compress(encZ, c.lastZ[l], pt.z, n1 + (k < 18 ? k & ~1 : 18));
    c.lastZ[l] = pt.z;
    // classification layer
    if (pt.cls !== last.cls) chClass = true;
    const ccc = ((last.cls & 0x1f) << 1) + (cpr === 3 ? 1 : 0);
    let mc = c.mClass[ccc];
    if (!mc) mc = c.mClass[ccc] = new SymbolModel(256, true);
    encClass.encodeSymbol(mc, pt.cls);
    // flags layer
    const lastFlags = (last.eof << 5) | (last.sdf << 4) | last.classFlags;
    const flags = (pt.eof << 5) | (pt.sdf << 4) | pt.classFlags;
    if (flags !== lastFlags) chFlags = true;
    let mf = c.mFlags[lastFlags];
    if (!mf) mf = c.mFlags[lastFlags] = new SymbolModel(64, true);
    encFlags.encodeSymbol(mf, flags);
    // intensity layer
    if (pt.intensity !== last.intensity) chIntensity = true;
    const ii = (cpr << 1) | gpsChange;
    c.icIntensity.compress(encIntensity, c.lastIntensity[ii], pt.intensity, cpr);
    c.lastIntensity[ii] = pt.intensity;
    // scan angle layer
    if (saChange) {
      chAngle = true;
      c.icScanAngle.compress(encAngle, last.angle, pt.angle, gpsChange);
    }
    // user data layer
    if (pt.user !== last.user) chUser = true;
    const ui = last.user >> 2;
    let mu = c.mUser[ui];
    if (!mu) mu = c.mUser[ui] = new SymbolModel(256, true);
    encUser.encodeSymbol(mu, pt.user);
    // point source layer
    if (psChange) {
      chPsid = true;
      c.icPsid.compress(encPsid, last.psid, pt.psid, 0);
    }
    // gps time layer
    if (gpsChange) {
      chGps = true;
      c.gps.write(encGps, pt.gpsLo, pt.gpsHi);
    }
    last.copyFrom(pt);
    last.gpsChange = gpsChange;

    // ---------------- RGB14 / RGBNIR14
    if (rgb) {
      let lc = rgbCtxs[rgbCurrent]!;
      if (rgbCurrent !== context) {
        rgbCurrent = context;
        if (!rgbCtxs[rgbCurrent]) {
          const nc = new RgbCtx();
          nc.r = lc.r; nc.g = lc.g; nc.b = lc.b; nc.nir = lc.nir;
          rgbCtxs[rgbCurrent] = nc;
          lc = nc;
        }
      }
      // models come from the current context, the "last" colour from lc (LASzip behaviour)
      const mc2 = rgbCtxs[rgbCurrent]!;
      const q = o + rgbOff;
      const cr = u16(rec, q), cg = u16(rec, q + 2), cb = u16(rec, q + 4);
      const sym = encodeRgb(encRgb!, mc2.mUsed, mc2.m, lc.r, lc.g, lc.b, cr, cg, cb);
      if (sym) chRgb = true;
      if (nir) {
        const cn = u16(rec, q + 6);
        const nsym = ((lc.nir & 0xff) !== (cn & 0xff) ? 1 : 0) | ((lc.nir & 0xff00) !== (cn & 0xff00) ? 2 : 0);
        encNir!.encodeSymbol(mc2.mNirUsed, nsym);
        if (nsym & 1) encNir!.encodeSymbol(mc2.mNir[0], ((cn & 0xff) - (lc.nir & 0xff)) & 0xff);
        if (nsym & 2) encNir!.encodeSymbol(mc2.mNir[1], ((cn >> 8) - (lc.nir >> 8)) & 0xff);
        if (nsym) chNir = true;
        lc.nir = cn;
      }
      lc.r = cr; lc.g = cg; lc.b = cb;
    }

    // ---------------- BYTE14
    if (extraCount) {
      let lb = byteCtxs[bytesCurrent]!;
      if (bytesCurrent !== context) {
        bytesCurrent = context;
        if (!byteCtxs[bytesCurrent]) {
          const nb = new BytesCtx(extraCount, lb.last);
          byteCtxs[bytesCurrent] = nb;
          lb = nb;
        }
      }
      const bm = byteCtxs[bytesCurrent]!.m;
      const lastB = lb.last;
      const q = o + extraOffset;
      for (let i = 0; i < extraCount; i++) {
        const v = rec[q + i];
        const d = v - lastB[i];
        encBytes[i].encodeSymbol(bm[i], d & 0xff);
        if (d) {
          chBytes[i] = 1;
          lastB[i] = v;
        }
      }
    }
  }

  // ---- assemble chunk
  const layers: (Uint8Array | null)[] = [];
  const fin = (e: ArithmeticEncoder, used: boolean): void => {
    e.done();
    layers.push(used ? e.bytes() : null);
  };
  fin(encXY, true);
  fin(encZ, true);
  fin(encClass, chClass);
  fin(encFlags, chFlags);
  fin(encIntensity, chIntensity);
  fin(encAngle, chAngle);
  fin(encUser, chUser);
  fin(encPsid, chPsid);
  fin(encGps, chGps);
  if (rgb) fin(encRgb!, chRgb);
  if (nir) fin(encNir!, chNir);
  for (let i = 0; i < extraCount; i++) fin(encBytes[i], chBytes[i] === 1);

  let total = recordLength + 4 + 4 * layers.length;
  for (const L of layers) if (L) total += L.length;
  const out = new Uint8Array(total);
  const dv = new DataView(out.buffer);
  out.set(rec.subarray(0, recordLength), 0);
  let pos = recordLength;
  dv.setUint32(pos, count, true);
  pos += 4;
  for (const L of layers) {
    dv.setUint32(pos, L ? L.length : 0, true);
    pos += 4;
  }
  for (const L of layers) {
    if (L) {
      out.set(L, pos);
      pos += L.length;
    }
  }
  return out;
}
