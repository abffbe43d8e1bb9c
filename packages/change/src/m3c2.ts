import { buildGrid, lowerBound, type PointGrid } from './grid.ts';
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
  /**
   * 'mean' (default): mean positions along the normal and their population standard deviation, as Lague et
   * al. and CloudCompare. 'median': median positions, and IQR / 1.349 (the standard deviation a normal
   * distribution with that interquartile range has) as the spread, robust to a few stray points.
   */
  statistic?: 'mean' | 'median';
  /** Grids already built over the epochs with cell = cylinderRadius (to share between calls). */
  grids?: [PointGrid, PointGrid];
}

/** Per core point, columns of equal length (interleaved xyz for `normals`). NaN distance where a cylinder is empty. */
export interface M3C2Result {
  /** Position of epoch 2 minus position of epoch 1 along the normal (mean or median). */
  distance: Float64Array;
  /** 1.96·(√(σ1²/n1 + σ2²/n2) + registration error); NaN where n1 or n2 < minPointsForStats. */
  lod95: Float64Array;
  /** 1 where |distance| > LoD95. */
  significant: Uint8Array;
  n1: Uint32Array;
  n2: Uint32Array;
  /** Spread of each epoch's positions along the normal (population standard deviation, or IQR / 1.349). */
  std1: Float64Array;
  std2: Float64Array;
  normals: Float64Array;
}

/** IQR of a standard normal distribution: IQR / 1.349 estimates σ. */
const IQR_PER_SIGMA = 1.3489795003921634;

/**
 * The points of a grid inside a cylinder: centre c, unit axis n, radius R, half-length H. Only the columns
 * near the XY shadow of the axis are read (a tilted cylinder's bounding box would hold many times more),
 * each by binary search on its z range. Positions along the axis (t) go to `ts` when given.
 */
class CylinderQuery {
  /** Positions along the axis of the last query's points (median mode). */
  ts = new Float64Array(256);

  /** Count, sum and sum of squares of t; fills `ts[0..count)` when `keep`. */
  run(g: PointGrid, c: [number, number, number], n: [number, number, number], R: number, H: number, keep: boolean, out: Float64Array): void {
    const [cx, cy, cz] = c, [nx, ny, nz] = n;
    const { sx, sy, sz, start, cell, min } = g;
    const [gx, gy] = g.dims;
    // XY segment of the axis, and the z range of the whole cylinder.
    const ax = cx - H * nx, ay = cy - H * ny, bx = cx + H * nx, by = cy + H * ny;
    const rz = Math.abs(H * nz) + R * Math.sqrt(Math.max(0, 1 - nz * nz));
    const zl = cz - rz, zh = cz + rz;
    const i0 = clampCell(Math.floor((Math.min(ax, bx) - R - min[0]) / cell), gx), i1 = clampCell(Math.floor((Math.max(ax, bx) + R - min[0]) / cell), gx);
    const j0 = clampCell(Math.floor((Math.min(ay, by) - R - min[1]) / cell), gy), j1 = clampCell(Math.floor((Math.max(ay, by) + R - min[1]) / cell), gy);
    const dx = bx - ax, dy = by - ay, len2 = dx * dx + dy * dy;
    // A cell whose centre is farther than this from the segment holds no point within R of it.
    const hd = cell * Math.SQRT1_2, reach = R + hd, reach2 = reach * reach;
    const R2 = R * R;
    const nxy = Math.sqrt(nx * nx + ny * ny);
    let k = 0, s1 = 0, s2 = 0;
    // Tilted axes cross many columns, each only over a short stretch of the axis: there, a point's
    // position along the XY direction of the axis is t·|nxy| ± R·|nz|, so the stretch (and its z range,
    // z = cz + t·nz ± R·|nxy|) follows from the column's position.
    const tall = (j1 - j0 + 1) * (i1 - i0 + 1) > 9 && nxy > 1e-6;
    let zlo = zl, zhi = zh;
    for (let j = j0; j <= j1; j++) {
      const ccy = min[1] + (j + 0.5) * cell;
      let ia = i0, ib = i1;
      if (tall) {
        // The stretch of the segment within reach of this row, and the columns within reach of that.
        const ya = ccy - 0.5 * cell - R, yb = ccy + 0.5 * cell + R;
        let u0 = 0, u1 = 1;
        if (Math.abs(dy) > 1e-12) {
          const p = (ya - ay) / dy, q = (yb - ay) / dy;
          u0 = Math.max(0, Math.min(p, q)); u1 = Math.min(1, Math.max(p, q));
          if (u0 > u1) continue;
        }
        const xa = ax + Math.min(u0 * dx, u1 * dx), xb = ax + Math.max(u0 * dx, u1 * dx);
        ia = clampCell(Math.floor((xa - R - min[0]) / cell), gx); ib = clampCell(Math.floor((xb + R - min[0]) / cell), gx);
      }
      for (let i = ia; i <= ib; i++) {
        if (tall) {
          const ccx = min[0] + (i + 0.5) * cell;
          const u = Math.max(0, Math.min(1, ((ccx - ax) * dx + (ccy - ay) * dy) / len2));
          const ex = ccx - (ax + u * dx), ey = ccy - (ay + u * dy);
          if (ex * ex + ey * ey > reach2) continue;
          const along = ((ccx - cx) * nx + (ccy - cy) * ny) / nxy;
          const t0 = Math.max(-H, (along - hd - R) / nxy), t1 = Math.min(H, (along + hd + R) / nxy);
          if (t0 > t1) continue;
          const za = cz + t0 * nz, zb = cz + t1 * nz, rr = R * nxy;
          zlo = Math.max(zl, Math.min(za, zb) - rr); zhi = Math.min(zh, Math.max(za, zb) + rr);
        }
        const cc = i + gx * j;
        const end = start[cc + 1];
        for (let s = lowerBound(sz, start[cc], end, zlo); s < end && sz[s] <= zhi; s++) {
          const px = sx[s] - cx, py = sy[s] - cy, pz = sz[s] - cz;
          const t = px * nx + py * ny + pz * nz;
          if (t > H || t < -H || px * px + py * py + pz * pz - t * t > R2) continue;
          if (keep) {
            if (k === this.ts.length) { const b = new Float64Array(2 * k); b.set(this.ts); this.ts = b; }
            this.ts[k] = t;
          }
          k++; s1 += t; s2 += t * t;
        }
      }
    }
    out[0] = k; out[1] = s1; out[2] = s2;
  }
}

const clampCell = (i: number, n: number): number => (i < 0 ? 0 : i >= n ? n - 1 : i);

/** Quantile q of the sorted a[0..n) by linear interpolation (numpy's default). */
function quantile(a: Float64Array, n: number, q: number): number {
  const h = (n - 1) * q, lo = Math.floor(h), hi = Math.min(n - 1, lo + 1);
  return a[lo] + (h - lo) * (a[hi] - a[lo]);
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
  const median = opts.statistic === 'median';
  const n = Math.floor(cores.length / 3);
  let normals = opts.normals;
  if (normals) {
    if (normals.length !== 3 * n) throw new RangeError(`normals hold ${normals.length / 3} vectors for ${n} cores`);
  } else {
    if (!(opts.normalRadius! > 0)) throw new RangeError('m3c2 needs either normals or a positive normalRadius');
  }
  const [g1, g2] = opts.grids ?? [buildGrid(epoch1, R), buildGrid(epoch2, R)];
  // The normals' sphere query reads the same columns (a few more of them): one grid serves both.
  normals ??= normalsAt(epoch1, cores, { radius: opts.normalRadius!, orientation: opts.orientation, grid: g1 });
  const res: M3C2Result = {
    distance: new Float64Array(n), lod95: new Float64Array(n), significant: new Uint8Array(n),
    n1: new Uint32Array(n), n2: new Uint32Array(n), std1: new Float64Array(n), std2: new Float64Array(n), normals,
  };
  const q = new CylinderQuery();
  const acc = new Float64Array(3);
  const c: [number, number, number] = [0, 0, 0], nv: [number, number, number] = [0, 0, 0];
  /** [count, position, variance] of one epoch's points in the cylinder. */
  const stats = (g: PointGrid): [number, number, number] => {
    q.run(g, c, nv, R, H, median, acc);
    const k = acc[0];
    if (!k) return [0, NaN, NaN];
    if (!median) {
      const mean = acc[1] / k;
      return [k, mean, Math.max(0, acc[2] / k - mean * mean)];
    }
    const ts = q.ts.subarray(0, k).sort();
    const sigma = (quantile(ts, k, 0.75) - quantile(ts, k, 0.25)) / IQR_PER_SIGMA;
    return [k, quantile(ts, k, 0.5), sigma * sigma];
  };
  for (let i = 0; i < n; i++) {
    c[0] = cores[3 * i]; c[1] = cores[3 * i + 1]; c[2] = cores[3 * i + 2];
    nv[0] = normals[3 * i]; nv[1] = normals[3 * i + 1]; nv[2] = normals[3 * i + 2];
    if (!(Number.isFinite(nv[0]) && Number.isFinite(nv[1]) && Number.isFinite(nv[2]))) {
      // No normal (too few neighbours): no cylinder, no distance.
      res.distance[i] = res.lod95[i] = res.std1[i] = res.std2[i] = NaN;
      continue;
    }
    const [k1, m1, v1] = stats(g1);
    const [k2, m2, v2] = stats(g2);
    const d = m2 - m1;
    const lod = k1 < minStats || k2 < minStats ? NaN : 1.96 * (Math.sqrt(v1 / k1 + v2 / k2) + reg);
    res.n1[i] = k1; res.n2[i] = k2;
    res.std1[i] = Math.sqrt(v1); res.std2[i] = Math.sqrt(v2);
    res.distance[i] = d; res.lod95[i] = lod;
    res.significant[i] = Math.abs(d) > lod ? 1 : 0;
  }
  return res;
}
