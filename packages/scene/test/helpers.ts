import type { PointChunk } from '../../las/src/types.ts';
import { describeScene, generateScene, type SceneOptions } from '../src/index.ts';

export interface Cloud {
  count: number;
  /** Real coordinates. */
  x: Float64Array; y: Float64Array; z: Float64Array;
  cls: Uint8Array; rn: Uint8Array; nr: Uint8Array; psid: Uint16Array; gps: Float64Array;
  intensity: Uint16Array; overlap: Uint8Array; eof: Uint8Array; sdf: Uint8Array; angle: Int16Array;
}

/** Generate a whole scene into flat arrays (tests only: not bounded memory). */
export function collect(opts: SceneOptions, chunkSize?: number): Cloud {
  const info = describeScene(opts);
  const n = opts.points;
  const c: Cloud = {
    count: 0,
    x: new Float64Array(n), y: new Float64Array(n), z: new Float64Array(n),
    cls: new Uint8Array(n), rn: new Uint8Array(n), nr: new Uint8Array(n), psid: new Uint16Array(n), gps: new Float64Array(n),
    intensity: new Uint16Array(n), overlap: new Uint8Array(n), eof: new Uint8Array(n), sdf: new Uint8Array(n), angle: new Int16Array(n),
  };
  const [sx, sy, sz] = info.scale, [ox, oy, oz] = info.offset;
  for (const ch of generateScene(opts, chunkSize)) {
    const o = c.count;
    const a = ch.attributes;
    for (let i = 0; i < ch.count; i++) {
      c.x[o + i] = ch.X[i] * sx + ox; c.y[o + i] = ch.Y[i] * sy + oy; c.z[o + i] = ch.Z[i] * sz + oz;
    }
    c.cls.set(a.classification as Uint8Array, o); c.rn.set(a.returnNumber as Uint8Array, o);
    c.nr.set(a.numberOfReturns as Uint8Array, o); c.psid.set(a.pointSourceId as Uint16Array, o);
    c.gps.set(a.gpsTime as Float64Array, o); c.intensity.set(a.intensity as Uint16Array, o);
    c.overlap.set(a.overlap as Uint8Array, o); c.eof.set(a.edgeOfFlightLine as Uint8Array, o);
    c.sdf.set(a.scanDirectionFlag as Uint8Array, o); c.angle.set(a.scanAngle as Int16Array, o);
    c.count += ch.count;
  }
  return c;
}

/**
 * Hash of the concatenated stream of every array (X, Y, Z and each attribute), so the
 * result does not depend on how the points are split into chunks.
 */
export function hashChunks(chunks: Iterable<PointChunk>): { hash: string; count: number; sizes: number[] } {
  const state = new Map<string, [number, number]>();
  let count = 0;
  const sizes: number[] = [];
  const feed = (key: string, arr: ArrayBufferView) => {
    let st = state.get(key);
    if (!st) { st = [0x811c9dc5 | 0, 0x1234567 | 0]; state.set(key, st); }
    let [h1, h2] = st;
    const bytes = new Uint8Array(arr.buffer, arr.byteOffset, arr.byteLength);
    for (let i = 0; i < bytes.length; i++) {
      h1 = Math.imul(h1 ^ bytes[i], 0x01000193);
      h2 = (Math.imul(h2 + bytes[i], 0x5bd1e995) ^ (h2 >>> 13)) | 0;
    }
    st[0] = h1; st[1] = h2;
  };
  for (const ch of chunks) {
    sizes.push(ch.count);
    count += ch.count;
    feed('X', ch.X); feed('Y', ch.Y); feed('Z', ch.Z);
    for (const k of Object.keys(ch.attributes)) feed(k, ch.attributes[k]);
  }
  const parts = [...state.keys()].sort().map((k) => `${k}:${(state.get(k)![0] >>> 0).toString(16)}${(state.get(k)![1] >>> 0).toString(16)}`);
  return { hash: parts.join(','), count, sizes };
}

export function median(a: number[]): number {
  if (!a.length) return NaN;
  const s = a.slice().sort((p, q) => p - q);
  const m = s.length >> 1;
  return s.length % 2 ? s[m] : 0.5 * (s[m - 1] + s[m]);
}

/** Distance from a point to a polygon's boundary. */
export function distToPolygon(x: number, y: number, poly: [number, number][]): number {
  let d = Infinity;
  for (let i = 0, j = poly.length - 1; i < poly.length; j = i++) {
    const [x1, y1] = poly[j], [x2, y2] = poly[i];
    const dx = x2 - x1, dy = y2 - y1;
    const t = Math.max(0, Math.min(1, ((x - x1) * dx + (y - y1) * dy) / (dx * dx + dy * dy)));
    d = Math.min(d, Math.hypot(x - x1 - t * dx, y - y1 - t * dy));
  }
  return d;
}
