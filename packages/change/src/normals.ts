import { buildGrid, lowerBound, type PointGrid } from './grid.ts';

const clamp = (i: number, n: number): number => (i < 0 ? 0 : i >= n ? n - 1 : i);

/**
 * Eigenvector of the smallest eigenvalue of a symmetric 3×3 matrix [a00 a01 a02 a11 a12 a22]: the
 * eigenvalue in closed form (Smith 1961, trigonometric), the vector as the longest cross product of two
 * rows of A − λI (they span the plane the vector is normal to). No allocation and no iteration: this
 * runs once per core point. Writes the unit vector to out[o..o+2].
 */
export function smallestEigenvector(m: ArrayLike<number>, out: Float64Array, o: number): void {
  const a00 = m[0], a01 = m[1], a02 = m[2], a11 = m[3], a12 = m[4], a22 = m[5];
  const p1 = a01 * a01 + a02 * a02 + a12 * a12;
  const q = (a00 + a11 + a22) / 3;
  const b00 = a00 - q, b11 = a11 - q, b22 = a22 - q;
  const p2 = b00 * b00 + b11 * b11 + b22 * b22 + 2 * p1;
  if (p1 === 0 || p2 === 0) {
    // Diagonal (or isotropic): the axis of the smallest diagonal entry.
    const j = a00 <= a11 && a00 <= a22 ? 0 : a11 <= a22 ? 1 : 2;
    out[o] = j === 0 ? 1 : 0; out[o + 1] = j === 1 ? 1 : 0; out[o + 2] = j === 2 ? 1 : 0;
    return;
  }
  const p = Math.sqrt(p2 / 6);
  const det = b00 * (b11 * b22 - a12 * a12) - a01 * (a01 * b22 - a12 * a02) + a02 * (a01 * a12 - b11 * a02);
  const r = Math.max(-1, Math.min(1, det / (2 * p * p * p)));
  const lambda = q + 2 * p * Math.cos(Math.acos(r) / 3 + (2 * Math.PI) / 3);
  const r00 = a00 - lambda, r11 = a11 - lambda, r22 = a22 - lambda;
  // Rows (r00 a01 a02), (a01 r11 a12), (a02 a12 r22); their pairwise cross products.
  const c0x = a01 * a12 - a02 * r11, c0y = a02 * a01 - r00 * a12, c0z = r00 * r11 - a01 * a01;
  const c1x = a01 * r22 - a02 * a12, c1y = a02 * a02 - r00 * r22, c1z = r00 * a12 - a01 * a02;
  const c2x = r11 * r22 - a12 * a12, c2y = a12 * a02 - a01 * r22, c2z = a01 * a12 - r11 * a02;
  const n0 = c0x * c0x + c0y * c0y + c0z * c0z, n1 = c1x * c1x + c1y * c1y + c1z * c1z, n2 = c2x * c2x + c2y * c2y + c2z * c2z;
  let x = c0x, y = c0y, z = c0z, nn = n0;
  if (n1 > nn) { x = c1x; y = c1y; z = c1z; nn = n1; }
  if (n2 > nn) { x = c2x; y = c2y; z = c2z; nn = n2; }
  if (!(nn > 0)) { out[o] = 0; out[o + 1] = 0; out[o + 2] = 1; return; }
  const len = Math.sqrt(nn);
  out[o] = x / len; out[o + 1] = y / len; out[o + 2] = z / len;
}

export interface NormalOptions {
  /** Neighbours are the points of the cloud within this distance (≤) of the core. */
  radius: number;
  /** Normals are flipped to point into this half-space (default +Z, right for airborne data). */
  orientation?: [number, number, number];
  /** A grid already built over the cloud, to share with other queries. */
  grid?: PointGrid;
}

/**
 * Normals at `cores` (interleaved xyz): PCA of the `cloud` points within `radius`, the eigenvector of the
 * smallest eigenvalue of their (population) covariance, oriented towards `orientation`. Interleaved xyz
 * out; NaN where fewer than 3 neighbours make the plane undefined.
 */
export function normalsAt(cloud: Float64Array, cores: Float64Array, opts: NormalOptions): Float64Array {
  const { radius } = opts;
  if (!(radius > 0)) throw new RangeError(`normal radius must be positive (got ${radius})`);
  const [ox, oy, oz] = opts.orientation ?? [0, 0, 1];
  const grid = opts.grid ?? buildGrid(cloud, radius);
  const { sx: gx_, sy: gy_, sz: gz } = grid;
  const n = Math.floor(cores.length / 3);
  const out = new Float64Array(3 * n);
  const r2 = radius * radius;
  const cov = new Float64Array(6);
  const { start, dims: [gx, gy], min: [mx0, my0], cell } = grid;
  for (let c = 0; c < n; c++) {
    const cx = cores[3 * c], cy = cores[3 * c + 1], cz = cores[3 * c + 2];
    // Sums relative to the core: state-plane coordinates are ~1e5–1e6, their squares would lose digits.
    // The loop is written out (no visitor closure): it is the hot path of M3C2.
    let k = 0, sx = 0, sy = 0, sz = 0, sxx = 0, sxy = 0, sxz = 0, syy = 0, syz = 0, szz = 0;
    const i0 = clamp(Math.floor((cx - radius - mx0) / cell), gx), i1 = clamp(Math.floor((cx + radius - mx0) / cell), gx);
    const j0 = clamp(Math.floor((cy - radius - my0) / cell), gy), j1 = clamp(Math.floor((cy + radius - my0) / cell), gy);
    const zl = cz - radius, zh = cz + radius;
    for (let j = j0; j <= j1; j++) {
      for (let i = i0; i <= i1; i++) {
        const cc = i + gx * j, end = start[cc + 1];
        for (let s = lowerBound(gz, start[cc], end, zl); s < end && gz[s] <= zh; s++) {
          const dx = gx_[s] - cx, dy = gy_[s] - cy, dz = gz[s] - cz;
          if (dx * dx + dy * dy + dz * dz > r2) continue;
          k++; sx += dx; sy += dy; sz += dz;
          sxx += dx * dx; sxy += dx * dy; sxz += dx * dz; syy += dy * dy; syz += dy * dz; szz += dz * dz;
        }
      }
    }
    if (k < 3) { out[3 * c] = out[3 * c + 1] = out[3 * c + 2] = NaN; continue; }
    const mx = sx / k, my = sy / k, mz = sz / k;
    cov[0] = sxx / k - mx * mx; cov[1] = sxy / k - mx * my; cov[2] = sxz / k - mx * mz;
    cov[3] = syy / k - my * my; cov[4] = syz / k - my * mz; cov[5] = szz / k - mz * mz;
    smallestEigenvector(cov, out, 3 * c);
    if (out[3 * c] * ox + out[3 * c + 1] * oy + out[3 * c + 2] * oz < 0) {
      out[3 * c] = -out[3 * c]; out[3 * c + 1] = -out[3 * c + 1]; out[3 * c + 2] = -out[3 * c + 2];
    }
  }
  return out;
}
