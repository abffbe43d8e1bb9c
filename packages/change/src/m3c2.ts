import { buildGrid, forEachInBox } from './grid.ts';
import { normalsAt } from './normals.ts';

export interface M3C2Options {
  /** Radius of the projection cylinder. */
  cylinderRadius: number;
  /** Half-length of the cylinder along the normal (it spans ±halfLength around the core). */
  halfLength: number;
  /** Registration error added to the LoD95 (same units as the coordinates; default 0). */
  registrationError?: number;
  /** Normals at the cores (interleaved xyz, unit length), e.g. from another tool; else computed. */
  normals?: Float64Array;
  /** Radius of the PCA normals computed when `normals` is absent (on epoch 1, as PDAL does). */
  normalRadius?: number;
  /** Orientation of computed normals (default +Z). */
  orientation?: [number, number, number];
  /**
   * Fewest points per epoch for a LoD95: below it the variance says little, so LoD95 is NaN and the core
   * is not significant (the distance is still given). Default 5, CloudCompare's "min points for statistics".
   */
  minPointsForStats?: number;
}

/** Per core point, columns of equal length (interleaved xyz for `normals`). NaN distance where a cylinder is empty. */
export interface M3C2Result {
  /** Mean position of epoch 2 minus mean position of epoch 1, along the normal. */
  distance: Float64Array;
  /** 1.96·(√(σ1²/n1 + σ2²/n2) + registration error); NaN where n1 or n2 < minPointsForStats. */
  lod95: Float64Array;
  /** 1 where |distance| > LoD95. */
  significant: Uint8Array;
  n1: Uint32Array;
  n2: Uint32Array;
  /** Population standard deviation of each epoch's positions along the normal. */
  std1: Float64Array;
  std2: Float64Array;
  normals: Float64Array;
}

/**
 * M3C2 (Lague, Brodu & Leroux 2013) with an exact cylinder: every point p with |(p−c)·n| ≤ halfLength and
 * distance from the axis ≤ cylinderRadius counts. Clouds and cores are interleaved xyz (Float64Array).
 */
export function m3c2(epoch1: Float64Array, epoch2: Float64Array, cores: Float64Array, opts: M3C2Options): M3C2Result {
  const { cylinderRadius: R, halfLength: H } = opts;
  if (!(R > 0) || !(H > 0)) throw new RangeError(`cylinder radius and half-length must be positive (got ${R}, ${H})`);
  const reg = opts.registrationError ?? 0;
  const minStats = opts.minPointsForStats ?? 5;
  const n = Math.floor(cores.length / 3);
  let normals = opts.normals;
  if (normals) {
    if (normals.length !== 3 * n) throw new RangeError(`normals hold ${normals.length / 3} vectors for ${n} cores`);
  } else {
    if (!(opts.normalRadius! > 0)) throw new RangeError('m3c2 needs either normals or a positive normalRadius');
    normals = normalsAt(epoch1, cores, { radius: opts.normalRadius!, orientation: opts.orientation });
  }
  const g1 = buildGrid(epoch1, R), g2 = buildGrid(epoch2, R);
  const res: M3C2Result = {
    distance: new Float64Array(n), lod95: new Float64Array(n), significant: new Uint8Array(n),
    n1: new Uint32Array(n), n2: new Uint32Array(n), std1: new Float64Array(n), std2: new Float64Array(n), normals,
  };
  const lo = new Float64Array(3), hi = new Float64Array(3);
  const R2 = R * R;
  for (let c = 0; c < n; c++) {
    const cx = cores[3 * c], cy = cores[3 * c + 1], cz = cores[3 * c + 2];
    const nx = normals[3 * c], ny = normals[3 * c + 1], nz = normals[3 * c + 2];
    // Axis-aligned box of the cylinder: the axis ends ±H·n, widened by the disc's reach R·√(1−n_a²).
    const axis = [nx, ny, nz], centre = [cx, cy, cz];
    for (let a = 0; a < 3; a++) {
      const reach = Math.abs(H * axis[a]) + R * Math.sqrt(Math.max(0, 1 - axis[a] * axis[a]));
      lo[a] = centre[a] - reach; hi[a] = centre[a] + reach;
    }
    const stats = (cloud: Float64Array, grid: typeof g1): [number, number, number] => {
      let k = 0, s = 0, ss = 0;
      forEachInBox(grid, lo, hi, (i) => {
        const dx = cloud[3 * i] - cx, dy = cloud[3 * i + 1] - cy, dz = cloud[3 * i + 2] - cz;
        const t = dx * nx + dy * ny + dz * nz;
        if (Math.abs(t) > H || dx * dx + dy * dy + dz * dz - t * t > R2) return;
        k++; s += t; ss += t * t;
      });
      const mean = k ? s / k : NaN;
      return [k, mean, k ? Math.max(0, ss / k - mean * mean) : NaN];
    };
    const [k1, m1, v1] = stats(epoch1, g1);
    const [k2, m2, v2] = stats(epoch2, g2);
    const d = m2 - m1;
    const lod = k1 < minStats || k2 < minStats ? NaN : 1.96 * (Math.sqrt(v1 / k1 + v2 / k2) + reg);
    res.n1[c] = k1; res.n2[c] = k2;
    res.std1[c] = Math.sqrt(v1); res.std2[c] = Math.sqrt(v2);
    res.distance[c] = d; res.lod95[c] = lod;
    res.significant[c] = Math.abs(d) > lod ? 1 : 0;
  }
  return res;
}
