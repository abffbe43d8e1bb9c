/**
 * Airborne-scanner simulation over the world model: flight strips, scan lines, pulses on a
 * jittered grid, up to 4 returns per pulse. Produces struct-of-arrays PointChunks block by
 * block (a block = a few scan lines of one strip), so memory is bounded for any size.
 */
import { valueNoise } from './noise.ts';
import type { PointChunk } from '@vantage/las';
import {
  CELL, MAX_OBJECT_HEIGHT, ROAD_HALF, SceneModel, insideBuilding, roofHeight,
  type Building, type Cell, type Strip,
} from './model.ts';
import { Rng, hash4 } from './rng.ts';

/** Fraction of pulses that produce a noise point instead of a real return. */
export const NOISE_FRACTION = 0.0005;
/** Nominal fraction of candidate pulses that are kept (leaves headroom for exact counts). */
const KEEP_NOMINAL = 0.8;
/** Target candidate pulses per block. */
const BLOCK_PULSES = 32768;
/** Aircraft ground speed, m/s. */
const SPEED = 60;
/** Probability that a pulse over water gives a return at all. */
const WATER_RETURN_P = 0.4;

// ASPRS classes
export const CLASS = {
  unclassified: 1, ground: 2, lowVegetation: 3, mediumVegetation: 4, highVegetation: 5,
  building: 6, lowNoise: 7, water: 9, road: 11, highNoise: 18,
} as const;

// Material colours (8-bit, packed 0xRRGGBB) and base intensities.
const RGB_GRASS = 0x4e7034, RGB_SOIL = 0x806c54, RGB_ROAD = 0x46464a, RGB_SAND = 0xaa9b78, RGB_LITTER = 0x5a553c;
const RGB_ROOF = [0x8c8a84, 0x984634, 0x606066];
const RGB_WALL = 0xc4baa8, RGB_TREE = 0x345c28, RGB_CONIFER = 0x224226, RGB_SHRUB = 0x587838, RGB_WATER = 0x203e58;
const RGB_CARS = [0xe6e6e8, 0x1e1e22, 0xa8aaaf, 0xa01e1e, 0x283c8c];
const RGB_NOISE = 0x808080;
const I_GRASS = 26000, I_SOIL = 21000, I_ROAD = 9000, I_SAND = 30000, I_LITTER = 17000;
const I_ROOF = [15000, 17000, 11000];
const I_WALL = 12000, I_TREE = 19000, I_SHRUB = 23000, I_WATER = 1800, I_CAR = 24000, I_NOISE = 3000;

/** Struct-of-arrays staging buffer for one block. */
class Stage {
  count = 0;
  cap = 0;
  X!: Int32Array; Y!: Int32Array; Z!: Int32Array;
  intensity!: Uint16Array; rn!: Uint8Array; nr!: Uint8Array; sdf!: Uint8Array; eof!: Uint8Array;
  cls!: Uint8Array; ovl!: Uint8Array; angle!: Int16Array; psid!: Uint16Array; gps!: Float64Array;
  red!: Uint16Array; green!: Uint16Array; blue!: Uint16Array;
  // pulses
  pcount = 0;
  pcap = 0;
  pu!: Float64Array; pstart!: Int32Array; pn!: Uint8Array;

  constructor(cap: number, pcap: number) {
    this.alloc(cap);
    this.allocPulses(pcap);
  }

  private alloc(cap: number): void {
    const old = this.cap ? this : null;
    const n = this.count;
    const mk = <T extends Int32Array | Uint16Array | Uint8Array | Int16Array | Float64Array>(
      ctor: new (k: number) => T, prev: T | undefined,
    ): T => {
      const a = new ctor(cap);
      if (old && prev) a.set(prev.subarray(0, n) as never);
      return a;
    };
    this.X = mk(Int32Array, old?.X); this.Y = mk(Int32Array, old?.Y); this.Z = mk(Int32Array, old?.Z);
    this.intensity = mk(Uint16Array, old?.intensity);
    this.rn = mk(Uint8Array, old?.rn); this.nr = mk(Uint8Array, old?.nr);
    this.sdf = mk(Uint8Array, old?.sdf); this.eof = mk(Uint8Array, old?.eof);
    this.cls = mk(Uint8Array, old?.cls); this.ovl = mk(Uint8Array, old?.ovl);
    this.angle = mk(Int16Array, old?.angle); this.psid = mk(Uint16Array, old?.psid);
    this.gps = mk(Float64Array, old?.gps);
    this.red = mk(Uint16Array, old?.red); this.green = mk(Uint16Array, old?.green); this.blue = mk(Uint16Array, old?.blue);
    this.cap = cap;
  }

  private allocPulses(pcap: number): void {
    const n = this.pcount;
    const pu = new Float64Array(pcap), ps = new Int32Array(pcap), pn = new Uint8Array(pcap);
    if (this.pcap) { pu.set(this.pu.subarray(0, n)); ps.set(this.pstart.subarray(0, n)); pn.set(this.pn.subarray(0, n)); }
    this.pu = pu; this.pstart = ps; this.pn = pn; this.pcap = pcap;
  }

  /** Make room for at least `points` more returns and `pulses` more pulses. */
  reserve(points: number, pulses: number): void {
    if (this.count + points > this.cap) this.alloc(Math.max(this.cap * 2, this.count + points));
    if (this.pcount + pulses > this.pcap) this.allocPulses(Math.max(this.pcap * 2, this.pcount + pulses));
  }

  reset(): void { this.count = 0; this.pcount = 0; }

  /** Copy return j of `src` to the end of this stage. */
  copyFrom(src: Stage, j: number, nrOverride = 0): void {
    const i = this.count++;
    this.X[i] = src.X[j]; this.Y[i] = src.Y[j]; this.Z[i] = src.Z[j];
    this.intensity[i] = src.intensity[j]; this.rn[i] = src.rn[j]; this.nr[i] = nrOverride || src.nr[j];
    this.sdf[i] = src.sdf[j]; this.eof[i] = src.eof[j]; this.cls[i] = src.cls[j]; this.ovl[i] = src.ovl[j];
    this.angle[i] = src.angle[j]; this.psid[i] = src.psid[j]; this.gps[i] = src.gps[j];
    this.red[i] = src.red[j]; this.green[i] = src.green[j]; this.blue[i] = src.blue[j];
  }
}

interface StripPlan {
  strip: Strip;
  /** Columns of the full swath, across-track spacing, first/last+1 column inside the extent. */
  ncFull: number; dxs: number; c0: number; c1: number;
  lines: number; dy: number; linePeriod: number; pulseDt: number;
  tStart: number;
  blockLines: number; blocks: number;
  /** Per column: scan angle (0.006° units), intensity angle factor, overlap flag. */
  colAngle: Int16Array; colFactor: Float64Array; colOvl: Uint8Array;
}

export interface Plan {
  N: number;
  extent: number;
  model: SceneModel;
  strips: StripPlan[];
  /** Mean returns per evaluated pulse (calibrated). */
  rho: number;
  totalCandidates: number;
  spacing: number;
}

export class Simulator {
  readonly model: SceneModel;
  readonly E: number;
  rng: Rng;
  stage: Stage;
  // per-pulse state
  private pGps = 0; private pSdf = 0; private pEof = 0; private pAngle = 0; private pPsid = 0; private pOvl = 0;
  private pT = 0; private pAngleFactor = 1; private pLakeS = 1e9;
  private readonly zs = new Float64Array(8);

  constructor(model: SceneModel, stageCap: number, pulseCap: number) {
    this.model = model;
    this.E = model.extent;
    this.rng = new Rng(1);
    this.stage = new Stage(stageCap, pulseCap);
  }

  private emit(x: number, y: number, z: number, cls: number, inten: number, rgb: number, rn: number, nr: number): void {
    const st = this.stage;
    const i = st.count++;
    const rng = this.rng;
    st.X[i] = Math.round(x * 1000);
    st.Y[i] = Math.round(y * 1000);
    st.Z[i] = Math.round(z * 1000);
    const rr = rng.next();
    // Sensors digitise intensity with 12 bits; LAS scales it to 16.
    const iv = Math.floor(inten * this.pAngleFactor * (0.8 + 0.4 * rr)) & 0xfff0;
    st.intensity[i] = iv > 65520 ? 65520 : iv;
    st.rn[i] = rn; st.nr[i] = nr;
    st.sdf[i] = this.pSdf; st.eof[i] = this.pEof; st.cls[i] = cls; st.ovl[i] = this.pOvl;
    st.angle[i] = this.pAngle; st.psid[i] = this.pPsid; st.gps[i] = this.pGps;
    // Colour comes from an 8-bit orthophoto: a texture varying over ~2 m, a little pixel noise, scaled by 256.
    const rf = rr * 4096 - Math.floor(rr * 4096); // low bits of the same draw: independent enough
    const f = 0.85 + 0.3 * (0.5 + 0.5 * valueNoise(x * 0.5, y * 0.5, 0x5eed)) + 0.03 * (rf - 0.5);
    const r = ((rgb >>> 16) & 255) * f, g = ((rgb >>> 8) & 255) * f, b = (rgb & 255) * f;
    st.red[i] = (r > 255 ? 255 : r) << 8; st.green[i] = (g > 255 ? 255 : g) << 8; st.blue[i] = (b > 255 ? 255 : b) << 8;
  }

  private vegClass(hag: number): number {
    return hag < 2 ? CLASS.lowVegetation : hag < 5 ? CLASS.mediumVegetation : CLASS.highVegetation;
  }

  private groundReturn(x: number, y: number, g: number, cell: Cell, rn: number, nr: number, under: boolean, energy: number): void {
    const m = this.model;
    const zn = g + this.rng.tri() * 0.02;
    if (m.roads.length && m.roadDist(x, y) < ROAD_HALF) {
      this.emit(x, y, zn, CLASS.road, I_ROAD * energy, RGB_ROAD, rn, nr);
    } else if (under) {
      this.emit(x, y, zn, CLASS.ground, I_LITTER * energy, RGB_LITTER, rn, nr);
    } else if (this.pLakeS < 1.15) {
      this.emit(x, y, zn, CLASS.ground, I_SAND * energy, RGB_SAND, rn, nr);
    } else if (cell.soil) {
      this.emit(x, y, zn, CLASS.ground, I_SOIL * energy, RGB_SOIL, rn, nr);
    } else {
      this.emit(x, y, zn, CLASS.ground, I_GRASS * energy, RGB_GRASS, rn, nr);
    }
  }

  /** Trace the (slanted) pulse against one building; emits and returns true on a hit. */
  private traceBuilding(B: Building, x: number, y: number, g: number): boolean {
    if (y - B.by > B.R || B.by - y > B.R) return false;
    const t = this.pT;
    const zTop = B.zb + B.ridge + 0.05;
    const hTop = zTop - g;
    if (hTop <= 0) return false;
    const xTop = x - t * hTop;
    const xmin = xTop < x ? xTop : x, xmax = xTop < x ? x : xTop;
    if (xmax < B.bx - B.R || xmin > B.bx + B.R) return false;
    const NS = 10;
    let found = -1;
    for (let i = 0; i <= NS; i++) {
      const z = zTop - (hTop * i) / NS;
      if (insideBuilding(B, x - t * (z - g), y)) { found = i; break; }
    }
    if (found < 0) return false;
    let zIn = zTop - (hTop * found) / NS;
    if (found > 0) {
      let zOut = zTop - (hTop * (found - 1)) / NS;
      for (let k = 0; k < 10; k++) {
        const zm = 0.5 * (zIn + zOut);
        if (insideBuilding(B, x - t * (zm - g), y)) zIn = zm; else zOut = zm;
      }
      const px = x - t * (zIn - g);
      const rz = B.zb + roofHeight(B, px, y);
      if (zIn < rz) {
        // wall hit (grazing angle: low intensity)
        const gw = this.model.groundZ(px, y);
        const zw = zIn < gw + 0.15 ? gw + 0.15 : zIn;
        this.emit(px, y, zw + this.rng.tri() * 0.02, CLASS.building, I_WALL, RGB_WALL, 1, 1);
        return true;
      }
    }
    // above the roof inside the footprint: descend onto the roof (fixed point along the ray)
    let px = x - t * (zIn - g);
    for (let k = 0; k < 4; k++) {
      const nz = B.zb + roofHeight(B, px, y);
      const npx = x - t * (nz - g);
      if (!insideBuilding(B, npx, y)) break;
      px = npx;
    }
    const zr = B.zb + roofHeight(B, px, y);
    this.emit(px, y, zr + this.rng.tri() * 0.02, CLASS.building, I_ROOF[B.mat], RGB_ROOF[B.mat], 1, 1);
    return true;
  }

  /** Simulate one pulse aimed at ground point (x, y); writes 0..4 returns into the stage. */
  pulse(x: number, y: number): void {
    const m = this.model;
    const rng = this.rng;
    const g = m.groundZ(x, y);
    const cell = m.cellAt(x, y);

    const r0 = rng.next();
    if (r0 < NOISE_FRACTION) {
      if (r0 < NOISE_FRACTION * 0.5) {
        this.emit(x, y, g - 0.5 - rng.next() * 15, CLASS.lowNoise, I_NOISE, RGB_NOISE, 1, 1);
      } else {
        this.emit(x, y, g + 30 + rng.next() * 90, CLASS.highNoise, I_NOISE, RGB_NOISE, 1, 1);
      }
      return;
    }

    const ls = m.lake ? m.lakeS(x, y) : 1e9;
    this.pLakeS = ls;
    if (ls < 1) {
      if (rng.next() < WATER_RETURN_P) {
        this.emit(x, y, m.lake!.level + rng.tri() * 0.03, CLASS.water, I_WATER, RGB_WATER, 1, 1);
      }
      return;
    }

    // buildings (slanted ray: roofs, walls, occlusion)
    const bl = cell.buildings;
    for (let i = 0; i < bl.length; i++) if (this.traceBuilding(bl[i], x, y, g)) return;
    const xo = x - this.pT * MAX_OBJECT_HEIGHT * 1.2;
    if (Math.floor(xo / CELL) !== cell.cx) {
      const c2 = m.cellAt(xo, y);
      const b2 = c2.buildings;
      for (let i = 0; i < b2.length; i++) if (this.traceBuilding(b2[i], x, y, g)) { m.cellAt(x, y); return; }
      m.cellAt(x, y); // restore the cache to the pulse's cell
    }

    // cars
    const cars = cell.cars;
    for (let i = 0; i < cars.length; i++) {
      const C = cars[i];
      const dx = x - C.x, dy = y - C.y;
      const u = dx * C.c + dy * C.s, v = -dx * C.s + dy * C.c;
      if (u > 2.25 || u < -2.25 || v > 0.9 || v < -0.9) continue;
      const au = u < 0 ? -u : u;
      const h = au < 1.0 ? 1.5 : 1.05 - (au - 1.0) * 0.15;
      this.emit(x, y, g + h + rng.tri() * 0.02, CLASS.unclassified, I_CAR, RGB_CARS[C.color], 1, 1);
      return;
    }

    // trees (vertical ray; porous crowns give multiple returns)
    const trees = cell.trees;
    let best = -1, bestTop = -Infinity, bestQ = 0;
    for (let i = 0; i < trees.length; i++) {
      const T = trees[i];
      const dx = x - T.x, dy = y - T.y;
      const d2 = dx * dx + dy * dy;
      if (d2 >= T.r2) continue;
      const q = d2 / T.r2;
      const top = T.cone ? T.zTop - (T.zTop - T.zBase) * Math.sqrt(q) : T.zc + T.ha * Math.sqrt(1 - q);
      if (top > bestTop) { bestTop = top; best = i; bestQ = q; }
    }
    if (best >= 0) {
      const T = trees[best];
      const q = bestQ;
      if (rng.next() < 0.92 - 0.35 * q) {
        const bot = T.cone ? T.zBase : T.zc - T.ha * Math.sqrt(1 - q);
        const thick = bestTop - bot;
        const zs = this.zs;
        let n = 0;
        let zc = bestTop - rng.next() * Math.min(0.6, 0.2 * thick);
        zs[n++] = zc;
        const ri = rng.next();
        const ni = thick > 3 ? (ri < 0.45 ? 0 : ri < 0.82 ? 1 : 2) : 0;
        for (let j = 0; j < ni; j++) {
          const room = zc - bot - 1.2;
          if (room <= 0) break;
          zc = zc - 1.2 - rng.next() * room * 0.7;
          zs[n++] = zc;
        }
        const ground = rng.next() < T.gap && zc - g > 1.5;
        const nr = ground ? n + 1 : n;
        const rgb = T.cone ? RGB_CONIFER : RGB_TREE;
        for (let j = 0; j < n; j++) {
          const z = zs[j];
          this.emit(x, y, z, this.vegClass(z - g), I_TREE * (nr === 1 ? 1 : j === 0 ? 0.7 : 0.45), rgb, j + 1, nr);
        }
        if (ground) this.groundReturn(x, y, g, cell, nr, nr, true, 0.35);
      } else {
        this.groundReturn(x, y, g, cell, 1, 1, true, 0.9);
      }
      return;
    }

    // shrubs
    const sh = cell.shrubs;
    for (let i = 0; i < sh.length; i++) {
      const S = sh[i];
      const dx = x - S.x, dy = y - S.y;
      const d2 = dx * dx + dy * dy;
      if (d2 >= S.r2) continue;
      const hs = S.h * Math.sqrt(1 - d2 / S.r2);
      if (hs < 0.15) break;
      const hz = hs - rng.next() * 0.1;
      const z = g + hz;
      if (hs > 1.3 && rng.next() < 0.3) {
        this.emit(x, y, z, this.vegClass(hz), I_SHRUB * 0.6, RGB_SHRUB, 1, 2);
        this.groundReturn(x, y, g, cell, 2, 2, true, 0.4);
      } else {
        this.emit(x, y, z, this.vegClass(hz), I_SHRUB, RGB_SHRUB, 1, 1);
      }
      return;
    }

    this.groundReturn(x, y, g, cell, 1, 1, false, 1);
  }

  /** Set the per-pulse scanner state. */
  setPulse(sp: StripPlan, x: number, gps: number, sdf: number, eof: number, pulseId: number, u: number): void {
    const s = sp.strip;
    const t = (x - s.cx) / s.H;
    this.pT = t;
    this.pAngle = Math.round((Math.atan(t) * (180 / Math.PI)) / 0.006);
    this.pAngleFactor = 1 - 0.6 * t * t;
    const ns = this.model.strips.length;
    let near = Math.floor(x / this.model.stripSpacing);
    if (near < 0) near = 0; else if (near >= ns) near = ns - 1;
    this.setPulseFast(s.index + 1, t, this.pAngle, this.pAngleFactor, near === s.index ? 0 : 1, gps, sdf, eof, pulseId, u);
  }

  setPulseFast(psid: number, t: number, angle: number, af: number, ovl: number, gps: number, sdf: number, eof: number, pulseId: number, u: number): void {
    this.pT = t; this.pAngle = angle; this.pAngleFactor = af; this.pOvl = ovl; this.pPsid = psid;
    this.pGps = gps; this.pSdf = sdf; this.pEof = eof;
    const st = this.stage;
    const p = st.pcount++;
    st.pu[p] = u; st.pstart[p] = st.count; st.pn[p] = 0;
    void pulseId;
  }

  endPulse(): void {
    const st = this.stage;
    const p = st.pcount - 1;
    st.pn[p] = st.count - st.pstart[p];
  }

  /**
   * Simulate lines [l0, l1) of a strip. Pulses with u >= keep are skipped (not evaluated).
   * `pass` > 0 re-samples the same lines with a new random stream (used to top up the final block).
   */
  runBlock(sp: StripPlan, blockIndex: number, l0: number, l1: number, keep: number, pass: number): void {
    const m = this.model;
    const E = this.E;
    const s = sp.strip;
    this.rng = new Rng(hash4(m.seed, m.epoch * 7919 + pass, s.index, blockIndex));
    const rng = this.rng;
    const st = this.stage;
    const nc = sp.ncFull, dxs = sp.dxs, dy = sp.dy;
    const xLeft = s.cx - s.halfWidth;
    const jx = 0.3 * dxs, jy = 0.3 * dy;
    const tOff = pass * sp.pulseDt / 64;
    const colAngle = sp.colAngle, colFactor = sp.colFactor, colOvl = sp.colOvl;
    const psid = s.index + 1, invH = 1 / s.H, scx = s.cx;
    for (let l = l0; l < l1; l++) {
      st.reserve((sp.c1 - sp.c0) * 4 + 8, sp.c1 - sp.c0 + 2);
      const yl = s.dir > 0 ? (l + 0.5) * dy : E - (l + 0.5) * dy;
      const fwd = (l & 1) === 0;
      const tLine = sp.tStart + l * sp.linePeriod + tOff;
      for (let k = 0; k < nc; k++) {
        const c = fwd ? k : nc - 1 - k;
        if (c < sp.c0 || c >= sp.c1) continue;
        const u = rng.next();
        if (u >= keep) continue;
        let x = xLeft + (c + 0.5) * dxs + (rng.next() - 0.5) * jx;
        // lines are kept parallel (motion-compensated scan): even spacing across the swath
        let y = yl + (rng.next() - 0.5) * jy;
        if (x < 0) x = -x; else if (x > E) x = 2 * E - x;
        if (y < 0) y = -y; else if (y > E) y = 2 * E - y;
        this.setPulseFast(psid, (x - scx) * invH, colAngle[c], colFactor[c], colOvl[c], tLine + k * sp.pulseDt,
          fwd ? 1 : 0, c === 0 || c === nc - 1 ? 1 : 0, 0, u);
        this.pulse(x, y);
        this.endPulse();
      }
    }
  }

  /** Calibration: mean returns per pulse over `n` random pulses spread over all strips. */
  calibrate(plan: { strips: StripPlan[] }, n: number): number {
    const m = this.model;
    const E = this.E;
    const rng = new Rng(hash4(m.seed, m.epoch, 0xca1b, 0));
    let area = 0;
    for (const sp of plan.strips) area += sp.strip.x1 - sp.strip.x0;
    let total = 0;
    m.exactTerrain = true; // scattered queries: skip the raster cache
    for (let i = 0; i < n; i++) {
      this.stage.reset();
      let w = rng.next() * area;
      let sp = plan.strips[0];
      for (const q of plan.strips) { const a = q.strip.x1 - q.strip.x0; if (w < a) { sp = q; break; } w -= a; }
      const x = sp.strip.x0 + rng.next() * (sp.strip.x1 - sp.strip.x0);
      const y = rng.next() * E;
      this.rng = new Rng(hash4(m.seed, m.epoch, 0xca1c, i));
      this.setPulse(sp, x, 0, 0, 0, 0, 0);
      this.pulse(x, y);
      total += this.stage.count;
    }
    m.exactTerrain = false;
    this.stage.reset();
    return total / Math.max(1, n);
  }

  /**
   * Reduce the stage to exactly `need` returns (or fewer if it holds fewer), choosing pulses in
   * increasing u order (a spatially uniform thinning), then restore acquisition (gps) order.
   */
  select(need: number, sortByTime: boolean): void {
    const st = this.stage;
    if (st.count <= need && !sortByTime) return;
    const np = st.pcount;
    const order = new Int32Array(np);
    for (let i = 0; i < np; i++) order[i] = i;
    const pu = st.pu;
    order.sort((a, b) => pu[a] - pu[b] || a - b);
    const take = new Uint8Array(np); // 0 = no, else number of returns to take
    let acc = 0;
    for (let k = 0; k < np && acc < need; k++) {
      const p = order[k];
      const n = st.pn[p];
      if (n > 0 && acc + n <= need) { take[p] = n; acc += n; }
    }
    if (acc < need) {
      // only multi-return pulses are left: take the first returns of one (numberOfReturns adjusted)
      for (let k = 0; k < np && acc < need; k++) {
        const p = order[k];
        if (take[p] || st.pn[p] === 0) continue;
        const n = Math.min(st.pn[p], need - acc);
        take[p] = n; acc += n;
      }
    }
    let pulses = Array.from({ length: np }, (_, i) => i).filter((p) => take[p] > 0);
    if (sortByTime) {
      const gps = st.gps, ps = st.pstart;
      pulses = pulses.sort((a, b) => gps[ps[a]] - gps[ps[b]] || a - b);
    }
    const out = new Stage(Math.max(16, acc), Math.max(16, pulses.length));
    for (const p of pulses) {
      const n = take[p];
      const j0 = st.pstart[p];
      const op = out.pcount++;
      out.pu[op] = st.pu[p]; out.pstart[op] = out.count; out.pn[op] = n;
      for (let j = 0; j < n; j++) out.copyFrom(st, j0 + j, n < st.pn[p] ? n : 0);
    }
    this.stage = out;
  }
}

/** Build the acquisition plan for a scene: grid spacing chosen so the count lands at N. */
export function makePlan(model: SceneModel, N: number): { plan: Plan; sim: Simulator } {
  const E = model.extent;
  const t0 = 335_000_000 + (model.seed % 86_400) + (model.epoch === 2 ? 31_536_000 : 0);
  const strips: StripPlan[] = model.strips.map((strip) => ({
    strip, ncFull: 1, dxs: 1, c0: 0, c1: 1, lines: 1, dy: 1, linePeriod: 1, pulseDt: 1, tStart: t0, blockLines: 1, blocks: 1,
    colAngle: new Int16Array(1), colFactor: new Float64Array(1), colOvl: new Uint8Array(1),
  }));
  const sim = new Simulator(model, 1024, 256);
  const nCal = Math.max(2000, Math.min(16000, Math.round(N / 8)));
  let rho = N > 0 ? sim.calibrate({ strips }, nCal) : 1;
  if (!(rho > 0.2)) rho = 0.2;
  let area = 0;
  for (const sp of strips) area += (sp.strip.x1 - sp.strip.x0) * E;
  const candidates = N / (KEEP_NOMINAL * rho);
  const spacing = Math.sqrt(area / Math.max(1, candidates));
  let tStart = t0;
  let total = 0;
  for (const sp of strips) {
    const s = sp.strip;
    const W = 2 * s.halfWidth;
    sp.ncFull = Math.max(1, Math.ceil(W / spacing));
    sp.dxs = W / sp.ncFull;
    const xLeft = s.cx - s.halfWidth;
    let c0 = sp.ncFull, c1 = 0;
    for (let c = 0; c < sp.ncFull; c++) {
      const x = xLeft + (c + 0.5) * sp.dxs;
      if (x >= 0 && x <= E) { if (c < c0) c0 = c; c1 = c + 1; }
    }
    if (c1 <= c0) { c0 = Math.floor(sp.ncFull / 2); c1 = c0 + 1; }
    sp.colAngle = new Int16Array(sp.ncFull); sp.colFactor = new Float64Array(sp.ncFull); sp.colOvl = new Uint8Array(sp.ncFull);
    const ns = model.strips.length;
    for (let c = 0; c < sp.ncFull; c++) {
      const x = xLeft + (c + 0.5) * sp.dxs;
      const t = (x - s.cx) / s.H;
      sp.colAngle[c] = Math.round((Math.atan(t) * (180 / Math.PI)) / 0.006);
      sp.colFactor[c] = 1 - 0.6 * t * t;
      let near = Math.floor(x / model.stripSpacing);
      if (near < 0) near = 0; else if (near >= ns) near = ns - 1;
      sp.colOvl[c] = near === s.index ? 0 : 1;
    }
    sp.c0 = c0; sp.c1 = c1;
    sp.lines = Math.max(1, Math.round(E / spacing));
    sp.dy = E / sp.lines;
    sp.linePeriod = sp.dy / SPEED;
    sp.pulseDt = sp.linePeriod / sp.ncFull;
    sp.tStart = tStart;
    tStart += sp.lines * sp.linePeriod + 150;
    sp.blockLines = Math.max(1, Math.floor(BLOCK_PULSES / (c1 - c0)));
    sp.blocks = Math.ceil(sp.lines / sp.blockLines);
    total += sp.lines * (c1 - c0);
  }
  return { plan: { N, extent: E, model, strips, rho, totalCandidates: total, spacing }, sim };
}

function allocChunk(n: number): PointChunk {
  return {
    count: n,
    X: new Int32Array(n), Y: new Int32Array(n), Z: new Int32Array(n),
    attributes: {
      intensity: new Uint16Array(n),
      returnNumber: new Uint8Array(n),
      numberOfReturns: new Uint8Array(n),
      scanDirectionFlag: new Uint8Array(n),
      edgeOfFlightLine: new Uint8Array(n),
      classification: new Uint8Array(n),
      synthetic: new Uint8Array(n),
      keyPoint: new Uint8Array(n),
      withheld: new Uint8Array(n),
      overlap: new Uint8Array(n),
      scannerChannel: new Uint8Array(n),
      scanAngle: new Int16Array(n),
      userData: new Uint8Array(n),
      pointSourceId: new Uint16Array(n),
      gpsTime: new Float64Array(n),
      red: new Uint16Array(n),
      green: new Uint16Array(n),
      blue: new Uint16Array(n),
    },
  };
}

function copyInto(ch: PointChunk, off: number, st: Stage, a: number, n: number): void {
  const b = a + n;
  const A = ch.attributes;
  ch.X.set(st.X.subarray(a, b), off); ch.Y.set(st.Y.subarray(a, b), off); ch.Z.set(st.Z.subarray(a, b), off);
  (A.intensity as Uint16Array).set(st.intensity.subarray(a, b), off);
  (A.returnNumber as Uint8Array).set(st.rn.subarray(a, b), off);
  (A.numberOfReturns as Uint8Array).set(st.nr.subarray(a, b), off);
  (A.scanDirectionFlag as Uint8Array).set(st.sdf.subarray(a, b), off);
  (A.edgeOfFlightLine as Uint8Array).set(st.eof.subarray(a, b), off);
  (A.classification as Uint8Array).set(st.cls.subarray(a, b), off);
  (A.overlap as Uint8Array).set(st.ovl.subarray(a, b), off);
  (A.scanAngle as Int16Array).set(st.angle.subarray(a, b), off);
  (A.pointSourceId as Uint16Array).set(st.psid.subarray(a, b), off);
  (A.gpsTime as Float64Array).set(st.gps.subarray(a, b), off);
  (A.red as Uint16Array).set(st.red.subarray(a, b), off);
  (A.green as Uint16Array).set(st.green.subarray(a, b), off);
  (A.blue as Uint16Array).set(st.blue.subarray(a, b), off);
}

/**
 * A run of the acquisition's blocks (numbered across the strips in flight order) and the exact number of
 * points it yields. The whole scene is one run; scenePartition cuts it into runs that can be generated
 * independently (each on its own thread or host) and give the same points wherever they are generated.
 */
export interface BlockRun {
  /** First block and the block after the last. */
  from: number;
  to: number;
  points: number;
}

/** Number of blocks of the whole acquisition. */
export function blockCount(plan: Plan): number {
  let n = 0;
  for (const sp of plan.strips) n += sp.blocks;
  return n;
}

/**
 * Blocks of a run in order; each call returns the simulator's stage, filled. The sampling rate adapts to
 * what the run's earlier blocks gave, so that the run ends on exactly its number of points; its last block
 * is topped up or thinned to that number. The default run is the whole scene.
 */
function* blocks(plan: Plan, sim: Simulator, run: BlockRun = { from: 0, to: blockCount(plan), points: plan.N }): Generator<Stage> {
  const N = run.points;
  let emitted = 0;
  let remainingCand = 0;
  const nStrips = plan.strips.length;
  for (let si = 0, g = 0; si < nStrips; si++) {
    const sp = plan.strips[si];
    for (let b = 0; b < sp.blocks; b++, g++) {
      if (g < run.from || g >= run.to) continue;
      remainingCand += (Math.min(sp.lines, (b + 1) * sp.blockLines) - b * sp.blockLines) * (sp.c1 - sp.c0);
    }
  }
  for (let si = 0, g = 0; si < nStrips; si++) {
    const sp = plan.strips[si];
    const cols = sp.c1 - sp.c0;
    for (let b = 0; b < sp.blocks; b++, g++) {
      if (g < run.from) continue;
      if (g >= run.to) return;
      const l0 = b * sp.blockLines, l1 = Math.min(sp.lines, l0 + sp.blockLines);
      const cand = (l1 - l0) * cols;
      const last = g === run.to - 1;
      const need = N - emitted;
      let keep = last ? 1 : need / (plan.rho * remainingCand);
      if (keep > 1) keep = 1; else if (keep < 0) keep = 0;
      sim.stage.reset();
      sim.runBlock(sp, b, l0, l1, keep, 0);
      remainingCand -= cand;
      if (last) {
        let pass = 1;
        while (sim.stage.count < need && pass < 100000) sim.runBlock(sp, b, l0, l1, 1, pass++);
        if (sim.stage.count < need) throw new Error('scene: could not reach the requested point count');
        sim.select(need, pass > 1);
      } else if (sim.stage.count >= need) {
        sim.select(need, false);
      }
      emitted += sim.stage.count;
      yield sim.stage;
      if (emitted >= N) return;
    }
  }
}

/**
 * The scene cut into `parts` runs of about equal numbers of candidate pulses (so of points), each with its
 * share of the points (rounded so that the shares add up to N exactly). One part is the whole scene.
 */
export function scenePartition(plan: Plan, parts: number): BlockRun[] {
  const total = blockCount(plan);
  const n = Math.max(1, Math.min(parts, total));
  if (n === 1) return [{ from: 0, to: total, points: plan.N }];
  const runs: BlockRun[] = [];
  let cum = 0, from = 0, g = 0, start = 0;
  for (const sp of plan.strips) {
    const cols = sp.c1 - sp.c0;
    for (let b = 0; b < sp.blocks; b++, g++) {
      cum += (Math.min(sp.lines, (b + 1) * sp.blockLines) - b * sp.blockLines) * cols;
      const k = runs.length;
      if (k < n - 1 && cum >= (plan.totalCandidates * (k + 1)) / n) {
        const end = Math.round((plan.N * cum) / plan.totalCandidates);
        runs.push({ from, to: g + 1, points: end - start });
        from = g + 1;
        start = end;
      }
    }
  }
  runs.push({ from, to: total, points: plan.N - start });
  return runs.filter((r) => r.to > r.from);
}

/**
 * Stream the scene (or one run of its blocks) as PointChunks of `chunkSize` points (the last one may be
 * smaller). With `reuse`, every chunk is the same object and arrays, valid until the next one is asked for,
 * and the last one's arrays may be longer than its count (a consumer that encodes each chunk at once
 * spares the allocation: 11 MB of arrays per chunk of 256 k points).
 */
export function* streamChunks(plan: Plan, sim: Simulator, chunkSize: number, run?: BlockRun, reuse = false): Generator<PointChunk> {
  const N = run ? run.points : plan.N;
  if (N <= 0) return;
  let emitted = 0;
  let chunk: PointChunk | null = null;
  let off = 0;
  let spare: PointChunk | undefined;
  for (const st of blocks(plan, sim, run)) {
    let a = 0;
    while (a < st.count) {
      if (!chunk) {
        const n = Math.min(chunkSize, N - emitted);
        if (reuse) { spare ??= allocChunk(n); spare.count = n; chunk = spare; } else chunk = allocChunk(n);
        off = 0;
      }
      const n = Math.min(st.count - a, chunk.count - off);
      copyInto(chunk, off, st, a, n);
      a += n; off += n;
      if (off === chunk.count) { emitted += chunk.count; yield chunk; chunk = null; }
    }
  }
  if (chunk) throw new Error(`scene: internal count mismatch (${emitted + off} of ${N})`);
}
