import { buildGrid, forEachInBox, type PointGrid } from './grid.ts';

/**
 * Eigenvector of the smallest eigenvalue of a symmetric 3×3 matrix [a00 a01 a02 a11 a12 a22], by cyclic
 * Jacobi rotations: tiny, branch-light and accurate for the near-degenerate covariances of flat ground.
 * Writes the unit vector to out[o..o+2].
 */
export function smallestEigenvector(m: ArrayLike<number>, out: Float64Array, o: number): void {
  const a = [[m[0], m[1], m[2]], [m[1], m[3], m[4]], [m[2], m[4], m[5]]];
  const v = [[1, 0, 0], [0, 1, 0], [0, 0, 1]];
  for (let sweep = 0; sweep < 50; sweep++) {
    const off = Math.abs(a[0][1]) + Math.abs(a[0][2]) + Math.abs(a[1][2]);
    if (off < 1e-300) break;
    for (let p = 0; p < 2; p++) {
      for (let q = p + 1; q < 3; q++) {
        if (a[p][q] === 0) continue;
        const theta = (a[q][q] - a[p][p]) / (2 * a[p][q]);
        const t = Math.sign(theta || 1) / (Math.abs(theta) + Math.sqrt(theta * theta + 1));
        const c = 1 / Math.sqrt(t * t + 1), s = t * c;
        for (let k = 0; k < 3; k++) { // A ← A·J
          const akp = a[k][p], akq = a[k][q];
          a[k][p] = c * akp - s * akq; a[k][q] = s * akp + c * akq;
        }
        for (let k = 0; k < 3; k++) { // A ← Jᵀ·A
          const apk = a[p][k], aqk = a[q][k];
          a[p][k] = c * apk - s * aqk; a[q][k] = s * apk + c * aqk;
        }
        for (let k = 0; k < 3; k++) { // V ← V·J
          const vkp = v[k][p], vkq = v[k][q];
          v[k][p] = c * vkp - s * vkq; v[k][q] = s * vkp + c * vkq;
        }
      }
    }
  }
  let j = 0;
  if (a[1][1] < a[j][j]) j = 1;
  if (a[2][2] < a[j][j]) j = 2;
  const len = Math.hypot(v[0][j], v[1][j], v[2][j]);
  out[o] = v[0][j] / len; out[o + 1] = v[1][j] / len; out[o + 2] = v[2][j] / len;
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
  const { sx: gx, sy: gy, sz: gz } = grid;
  const n = Math.floor(cores.length / 3);
  const out = new Float64Array(3 * n);
  const r2 = radius * radius;
  const lo = new Float64Array(3), hi = new Float64Array(3), cov = new Float64Array(6);
  for (let c = 0; c < n; c++) {
    const cx = cores[3 * c], cy = cores[3 * c + 1], cz = cores[3 * c + 2];
    lo[0] = cx - radius; lo[1] = cy - radius; lo[2] = cz - radius;
    hi[0] = cx + radius; hi[1] = cy + radius; hi[2] = cz + radius;
    // Sums relative to the core: state-plane coordinates are ~1e5–1e6, their squares would lose digits.
    let k = 0, sx = 0, sy = 0, sz = 0, sxx = 0, sxy = 0, sxz = 0, syy = 0, syz = 0, szz = 0;
    forEachInBox(grid, lo, hi, (s) => {
      const dx = gx[s] - cx, dy = gy[s] - cy, dz = gz[s] - cz;
      if (dx * dx + dy * dy + dz * dz > r2) return;
      k++; sx += dx; sy += dy; sz += dz;
      sxx += dx * dx; sxy += dx * dy; sxz += dx * dz; syy += dy * dy; syz += dy * dz; szz += dz * dz;
    });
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
