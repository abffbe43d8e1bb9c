import { mix32 } from './rng.ts';

/** Lattice value in [-1, 1] for integer coordinates. */
function lattice(ix: number, iy: number, seed: number): number {
  return mix32(Math.imul(ix, 0x27d4eb2d) ^ Math.imul(iy, 0x165667b1) ^ seed) / 2147483648 - 1;
}

/** Smooth (C2, quintic fade) 2D value noise in [-1, 1]. */
export function valueNoise(x: number, y: number, seed: number): number {
  const fx0 = Math.floor(x), fy0 = Math.floor(y);
  const ix = fx0 | 0, iy = fy0 | 0;
  const fx = x - fx0, fy = y - fy0;
  const u = fx * fx * fx * (fx * (fx * 6 - 15) + 10);
  const v = fy * fy * fy * (fy * (fy * 6 - 15) + 10);
  const a = lattice(ix, iy, seed), b = lattice(ix + 1, iy, seed);
  const c = lattice(ix, iy + 1, seed), d = lattice(ix + 1, iy + 1, seed);
  const ab = a + (b - a) * u, cd = c + (d - c) * u;
  return ab + (cd - ab) * v;
}

/** Fractal Brownian motion with per-octave rotation (hides lattice axes). Parameters are fixed per scene. */
export class Fbm {
  readonly octaves: number;
  private readonly cs: Float64Array;
  private readonly sn: Float64Array;
  private readonly freq: Float64Array;
  private readonly amp: Float64Array;
  private readonly seeds: Int32Array;
  private readonly offs: Float64Array;
  constructor(seed: number, baseWavelength: number, octaves: number, gain: number, lacunarity = 2.03) {
    this.octaves = octaves;
    this.cs = new Float64Array(octaves);
    this.sn = new Float64Array(octaves);
    this.freq = new Float64Array(octaves);
    this.amp = new Float64Array(octaves);
    this.seeds = new Int32Array(octaves);
    this.offs = new Float64Array(octaves * 2);
    let f = 1 / baseWavelength, a = 1, norm = 0;
    for (let o = 0; o < octaves; o++) {
      const ang = 0.61 + o * 1.37;
      this.cs[o] = Math.cos(ang);
      this.sn[o] = Math.sin(ang);
      this.freq[o] = f;
      this.amp[o] = a;
      this.seeds[o] = mix32(seed + o * 0x9e3779b9) | 0;
      this.offs[2 * o] = (mix32(seed ^ (o * 7919)) / 4294967296) * 97;
      this.offs[2 * o + 1] = (mix32(seed ^ (o * 104729 + 1)) / 4294967296) * 97;
      norm += a;
      f *= lacunarity;
      a *= gain;
    }
    for (let o = 0; o < octaves; o++) this.amp[o] /= norm;
  }
  /** Roughly in [-1, 1] (typically within ±0.6). */
  at(x: number, y: number): number {
    let sum = 0;
    const n = this.octaves;
    for (let o = 0; o < n; o++) {
      const f = this.freq[o];
      const c = this.cs[o], s = this.sn[o];
      const px = (x * c - y * s) * f + this.offs[2 * o];
      const py = (x * s + y * c) * f + this.offs[2 * o + 1];
      sum += this.amp[o] * valueNoise(px, py, this.seeds[o]);
    }
    return sum;
  }
}
