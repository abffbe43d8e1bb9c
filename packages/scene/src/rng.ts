/** Small, fast, seedable integer hashing and PRNG utilities (no per-call allocation). */

/** 32-bit finaliser (lowbias32). Returns an unsigned 32-bit integer. */
export function mix32(h: number): number {
  h = Math.imul(h ^ (h >>> 16), 0x7feb352d);
  h = Math.imul(h ^ (h >>> 15), 0x846ca68b);
  return (h ^ (h >>> 16)) >>> 0;
}

export function hash2(a: number, b: number): number {
  return mix32(mix32(a ^ 0x9e3779b9) ^ Math.imul(b | 0, 0x85ebca6b));
}

export function hash3(a: number, b: number, c: number): number {
  return mix32(hash2(a, b) ^ Math.imul(c | 0, 0xc2b2ae35));
}

export function hash4(a: number, b: number, c: number, d: number): number {
  return mix32(hash3(a, b, c) ^ Math.imul(d | 0, 0x27d4eb2f));
}

/** Fold any JS number seed into a 32-bit seed. */
export function seed32(seed: number): number {
  if (!Number.isFinite(seed)) throw new RangeError(`seed must be finite, got ${seed}`);
  const s = Math.trunc(seed);
  const lo = (s % 4294967296) >>> 0;
  const hi = Math.floor(s / 4294967296) | 0;
  return mix32(lo ^ mix32(hi ^ 0x5bd1e995));
}

/** mulberry32: tiny, fast, good enough statistical quality for simulation. */
export class Rng {
  s: number;
  constructor(seed: number) {
    this.s = mix32(seed ^ 0xa3c59ac3) | 0;
  }
  /** Uniform in [0, 1). */
  next(): number {
    let t = (this.s = (this.s + 0x6d2b79f5) | 0);
    t = Math.imul(t ^ (t >>> 15), t | 1);
    t ^= t + Math.imul(t ^ (t >>> 7), t | 61);
    return ((t ^ (t >>> 14)) >>> 0) / 4294967296;
  }
  range(lo: number, hi: number): number {
    return lo + (hi - lo) * this.next();
  }
  int(n: number): number {
    return Math.floor(this.next() * n);
  }
  /** Approximately standard normal (Irwin–Hall, 4 terms), bounded (|x| < 3.5). */
  normal(): number {
    return (this.next() + this.next() + this.next() + this.next() - 2) * 1.7320508075688772;
  }
  /** Cheap bell-shaped noise with unit variance (triangular, 2 draws), bounded (|x| < 2.45). */
  tri(): number {
    return (this.next() + this.next() - 1) * 2.449489742783178;
  }
}
