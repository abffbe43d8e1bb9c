/**
 * Building / vegetation classification of the points above the ground (ASPRS classes).
 *
 * The method, in the order it runs (every threshold is a physical size in metres, converted to coordinate
 * units, so US-feet data gets the same answer as metric data):
 * 1. Candidates are the points a ground filter left unclassified: every class but 2 (ground), 7 / 18
 *    (noise) and 9 (water), which stay as they are. Their eigen-features (features.ts) are computed among
 *    the candidates only, so a roof edge or a car does not blend with the ground beside it.
 * 2. Smooth points (plane residual σ = √λ0 ≤ 10 cm and surface variation λ0/Σλ ≤ 3 %: roofing and sensor
 *    noise stay below that, leaves and branches do not) are grown into planar segments: two smooth points
 *    closer than their local point spacing join when their normals agree within 15° and each lies within
 *    10 cm of the other's plane. In sparse data a neighbourhood spans metres and takes in ridges, eaves and
 *    the normals' own error, so both tolerances grow to a tenth of the point spacing (σ) and of the pair's
 *    distance (plane: a chord within ~6° of the tangent plane) where that is more than 10 cm. Union-find
 *    over these symmetric pairs: segments do not depend on the order they are found in.
 * 3. A segment is a roof when it is large (≥ 10 m²: a garden shed; a car is ~8 m²), most of it stands at
 *    least 2 m above the ground (a person's height: cars, hedges and walls-tops below it are not roofs), it
 *    is not steeper than 60°, and at most 30 % of its points are non-last returns (a pulse that went on
 *    past the point means the surface is porous: foliage, not a roof).
 * 4. Roofs are completed: smaller segments that would be roofs but for their size and touch a roof join it
 *    (dormers, facets of complex roofs); non-porous points whose neighbours are mostly building (ridges,
 *    edges, chimneys) join, round by round; points right below a roof (within a point spacing in XY and at
 *    least 30 cm lower: façades, balconies) are building too.
 * 5. Low planar segments that are not roofs (mostly below 2 m, at least 2 m², lying ≥ 0.5 m above the
 *    ground, not porous: cars, containers, low walls' tops) are class 1, other.
 * 6. Every other candidate is vegetation, split by height above ground: 3 low (< 2 m), 4 medium (2-5 m),
 *    5 high (≥ 5 m).
 * 7. Noise (class 7, e.g. from an outlier filter) more than 2 m above the ground is high noise, 18
 *    (`noiseClass`): a return from the air (birds, haze, atmospheric scatter). Multipath, the other source of
 *    isolated returns, comes from a longer path and so always lies *below* the surface it hit: 7, low noise.
 *    2 m (a person's height, as roofHeight) is well beyond HAG's error and the ground filter's tolerance
 *    (0.5 m + slope), so a rejected ground-level return is never called high.
 */
import { FEATURE_SCALES, eigenvalues3, type PointFeatures } from './features.ts';
import { NeighbourGrid, UnionFind } from './segments.ts';

/** ASPRS classes this module writes or keeps. */
export const OBJECT_CLASS = { other: 1, ground: 2, lowVegetation: 3, mediumVegetation: 4, highVegetation: 5, building: 6 } as const;

/** Classes the classifier never rewrites (ground, noise, water). */
export const KEPT_CLASSES: readonly number[] = [2, 7, 9, 18];

/** The physical constants of the method, metres (see the module comment for why each is what it is). */
export const OBJECT_PARAMETERS = {
  /** Largest plane residual of a smooth point: this, or this share of its point spacing if more. */
  planeSigma: 0.1,
  planeSigmaRelative: 0.1,
  /** Largest λ0 / (λ0 + λ1 + λ2) of a smooth point. */
  surfaceVariation: 0.03,
  /** Largest angle between the normals of two joined smooth points (degrees). */
  normalAngle: 15,
  /** Largest distance of a point to its neighbour's plane when joining them: this, or this share of their distance if more. */
  planeDistance: 0.1,
  planeDistanceRelative: 0.1,
  /** Neighbour reach of region growing is the local point spacing, at most this. */
  maxReach: 3,
  /** Smallest roof segment (m²). */
  roofArea: 10,
  /** Height above ground most of a roof segment reaches. */
  roofHeight: 2,
  /** Steepest roof plane (degrees from horizontal). */
  roofSlope: 60,
  /** Largest share of non-last returns in a roof segment. */
  roofPorosity: 0.3,
  /** A point under a roof is building when it lies at least this much lower than a roof point above it. */
  underRoof: 0.3,
  /** Low objects (class 1): smallest segment area (m²) and lowest typical height above ground. */
  lowObjectArea: 2,
  lowObjectHeight: 0.5,
  /** Vegetation classes by height above ground: low below the first, medium below the second, high above. */
  vegetationBounds: [2, 5] as readonly [number, number],
  /** Noise higher than this above the ground is high noise (18), the rest low noise (7). */
  highNoise: 2,
} as const;

/** The candidates of a cloud (see `objectCandidates`), each array in candidate order. */
export interface ObjectsInput {
  /** Interleaved xyz (3 per candidate), coordinate units, any origin; z in the same unit as x and y. */
  xyz: ArrayLike<number>;
  /** Height above ground, coordinate units. */
  hag: ArrayLike<number>;
  /** Return number and number of returns, where the data has them. */
  returnNumber?: ArrayLike<number>;
  numberOfReturns?: ArrayLike<number>;
  /** Eigen-features (features.ts), computed among the candidates only. */
  features: PointFeatures;
  /** Metres per coordinate unit (1 for metres, 1200 / 3937 for US survey feet). */
  metresPerUnit: number;
}

export interface ObjectsResult {
  /** New class of each candidate. */
  classes: Uint8Array;
  /** Planar segment of each candidate (its smallest candidate position), -1 for points that are not smooth. */
  segment: Int32Array;
  /** Counts for run reports. */
  stats: { candidates: number; smooth: number; segments: number; roofSegments: number; building: number; vegetation: number; other: number };
}

/** The points the classifier rewrites: every class but ground, noise and water. */
export function objectCandidates(classification: Uint8Array): Uint32Array {
  let m = 0;
  for (let i = 0; i < classification.length; i++) if (!isKept(classification[i])) m++;
  const out = new Uint32Array(m);
  for (let i = 0, j = 0; i < classification.length; i++) if (!isKept(classification[i])) out[j++] = i;
  return out;
}

const isKept = (c: number): boolean => c === 2 || c === 7 || c === 9 || c === 18;

/** Vegetation class of a height above ground in metres. */
export function vegetationClass(hagMetres: number): number {
  const [a, b] = OBJECT_PARAMETERS.vegetationBounds;
  return hagMetres < a ? OBJECT_CLASS.lowVegetation : hagMetres < b ? OBJECT_CLASS.mediumVegetation : OBJECT_CLASS.highVegetation;
}

/**
 * Class of a noise point (class 7 or 18 on input) from its height above ground in metres: 18 above
 * OBJECT_PARAMETERS.highNoise, else as it came (a point already called high noise stays so).
 */
export function noiseClass(inputClass: number, hagMetres: number): number {
  return inputClass === 7 && hagMetres > OBJECT_PARAMETERS.highNoise ? 18 : inputClass;
}

/** Rounds of roof completion: a ridge or edge band is a few points wide, so it ends well before. */
const MAX_ROUNDS = 8;
/** A point k's reach may exceed j's: neighbours of j that count j are within the larger of the two reaches. */
const FRONTIER_REACH = 3;
export function classifyObjects(inp: ObjectsInput): ObjectsResult {
  const P = OBJECT_PARAMETERS;
  const { xyz, features: f, metresPerUnit } = inp;
  if (!(metresPerUnit > 0) || !Number.isFinite(metresPerUnit)) throw new Error(`metresPerUnit must be a positive number, got ${metresPerUnit}`);
  const m = f.spacing.length;
  if (xyz.length !== 3 * m || inp.hag.length !== m) throw new Error(`features are for ${m} points but xyz has ${xyz.length / 3} and hag ${inp.hag.length}`);
  const u = 1 / metresPerUnit; // coordinate units per metre
  const out = new Uint8Array(m);

  // Heights in metres and porosity (a non-last return: the pulse went on through the surface).
  const hag = new Float32Array(m), porous = new Uint8Array(m);
  const rn = inp.returnNumber, nr = inp.numberOfReturns;
  for (let j = 0; j < m; j++) {
    hag[j] = inp.hag[j] * metresPerUnit;
    if (rn && nr && rn[j] < nr[j]) porous[j] = 1;
  }

  // --- 2. smooth points and their reach
  const smooth = new Uint8Array(m);
  const reach = new Float64Array(m);
  const lam = f.lambda, nrm = f.normal;
  const sigmaMax2 = (P.planeSigma * u) ** 2;
  let nSmooth = 0;
  const spacings: number[] = [];
  for (let j = 0; j < m; j++) {
    const l0 = Math.max(0, lam[3 * j]), l1 = lam[3 * j + 1], l2 = lam[3 * j + 2];
    const s = l0 + l1 + l2;
    reach[j] = Math.min(Number.isFinite(f.spacing[j]) ? f.spacing[j] : Infinity, P.maxReach * u);
    const relS = P.planeSigmaRelative * reach[j];
    if (s > 0 && l0 <= Math.max(sigmaMax2, relS * relS) && l0 <= P.surfaceVariation * s) { smooth[j] = 1; nSmooth++; }
    if (j % 64 === 0 && Number.isFinite(f.spacing[j])) spacings.push(f.spacing[j]);
  }
  spacings.sort((a, b) => a - b);
  const cell = Math.max(spacings.length ? spacings[spacings.length >> 1] : u, 0.05 * u);
  const grid = new NeighbourGrid(xyz, cell);

  const cosMax = Math.cos((P.normalAngle * Math.PI) / 180);
  const dPlane = P.planeDistance * u;
  const uf = new UnionFind(m);
  for (let j = 0; j < m; j++) {
    if (!smooth[j]) continue;
    const nx = nrm[3 * j], ny = nrm[3 * j + 1], nz = nrm[3 * j + 2];
    const x = xyz[3 * j], y = xyz[3 * j + 1], z = xyz[3 * j + 2];
    grid.forEachWithin(j, reach[j], (k) => {
      if (!smooth[k]) return;
      const mx = nrm[3 * k], my = nrm[3 * k + 1], mz = nrm[3 * k + 2];
      if (Math.abs(nx * mx + ny * my + nz * mz) < cosMax) return;
      const dx = xyz[3 * k] - x, dy = xyz[3 * k + 1] - y, dz = xyz[3 * k + 2] - z;
      const dp = Math.max(dPlane, P.planeDistanceRelative * Math.sqrt(dx * dx + dy * dy + dz * dz));
      if (Math.abs(nx * dx + ny * dy + nz * dz) > dp || Math.abs(mx * dx + my * dy + mz * dz) > dp) return;
      uf.union(j, k);
    });
  }

  // --- 3. segment statistics and roofs
  const root = uf.roots();
  // Dense segment numbers in order of their roots (a root is its segment's smallest position, so it comes
  // first): per-segment tables then cost the segments, not the points.
  const seg = new Int32Array(m).fill(-1);
  let nSeg = 0;
  for (let j = 0; j < m; j++) if (smooth[j]) seg[j] = root[j] === j ? nSeg++ : seg[root[j]];
  const segRoot = new Uint32Array(nSeg);
  for (let j = 0; j < m; j++) if (smooth[j] && root[j] === j) segRoot[seg[j]] = j;
  const segCount = new Uint32Array(nSeg), segHigh = new Uint32Array(nSeg), segLow = new Uint32Array(nSeg), segPorous = new Uint32Array(nSeg);
  const segArea = new Float64Array(nSeg), segNz = new Float64Array(nSeg);
  const k0 = FEATURE_SCALES[0];
  for (let j = 0; j < m; j++) {
    if (!smooth[j]) continue;
    const r = seg[j];
    segCount[r]++;
    if (hag[j] >= P.roofHeight) segHigh[r]++;
    if (hag[j] >= P.lowObjectHeight) segLow[r]++;
    segPorous[r] += porous[j];
    segNz[r] += Math.abs(nrm[3 * j + 2]);
    // k points within the k-th neighbour distance ρ of a surface: each point stands for π ρ² / k of it.
    const rho = Math.min(f.spacing[j], P.maxReach * u) * metresPerUnit;
    segArea[r] += (Math.PI * rho * rho) / k0;
  }
  // Plane fit of each segment (moments about its root point, in double): a low object is one flat face.
  const mom = new Float64Array(9 * nSeg);
  for (let j = 0; j < m; j++) {
    if (!smooth[j]) continue;
    const r = seg[j], o = 9 * r, q = segRoot[r];
    const dx = xyz[3 * j] - xyz[3 * q], dy = xyz[3 * j + 1] - xyz[3 * q + 1], dz = xyz[3 * j + 2] - xyz[3 * q + 2];
    mom[o] += dx; mom[o + 1] += dy; mom[o + 2] += dz;
    mom[o + 3] += dx * dx; mom[o + 4] += dx * dy; mom[o + 5] += dx * dz; mom[o + 6] += dy * dy; mom[o + 7] += dy * dz; mom[o + 8] += dz * dz;
  }
  // Plane fit of each segment: its residual σ (metres).
  const segSigma = new Float64Array(nSeg);
  for (let r = 0; r < nSeg; r++) {
    const c = segCount[r], o = 9 * r;
    const mx = mom[o] / c, my = mom[o + 1] / c, mz = mom[o + 2] / c;
    const [l0] = eigenvalues3(mom[o + 3] / c - mx * mx, mom[o + 4] / c - mx * my, mom[o + 5] / c - mx * mz, mom[o + 6] / c - my * my, mom[o + 7] / c - my * mz, mom[o + 8] / c - mz * mz);
    segSigma[r] = Math.sqrt(Math.max(0, l0)) * metresPerUnit;
  }
  const cosSlope = Math.cos((P.roofSlope * Math.PI) / 180);
  // Everything a roof is but large.
  const roofLike = (r: number): boolean => {
    const c = segCount[r];
    return segHigh[r] * 2 >= c && segNz[r] / c >= cosSlope && segPorous[r] <= P.roofPorosity * c;
  };
  const roof = new Uint8Array(nSeg);
  let segments = 0, roofSegments = 0;
  for (let r = 0; r < nSeg; r++) {
    const c = segCount[r];
    segments++;
    if (segArea[r] >= P.roofArea && roofLike(r)) {
      roof[r] = 1;
      roofSegments++;
    }
  }
  const building = new Uint8Array(m);
  for (let j = 0; j < m; j++) if (smooth[j] && roof[seg[j]]) building[j] = 1;

  // --- 4. completing roofs. Roof-like segments too small to stand alone (dormers, facets of complex
  // roofs) that touch a roof join it; then non-porous points whose neighbours are mostly building (ridges,
  // edges, chimneys) join, round by round until nothing changes. Each round reads the previous round's
  // labels only, so the result does not depend on the order points are visited in.
  {
    const touches = new Uint8Array(nSeg);
    for (let j = 0; j < m; j++) {
      if (!smooth[j] || building[j]) continue;
      const r = seg[j];
      if (touches[r] || !roofLike(r)) continue;
      grid.forEachWithin(j, reach[j], (k) => { if (building[k]) touches[r] = 1; });
    }
    for (let j = 0; j < m; j++) if (smooth[j] && touches[seg[j]]) building[j] = 1;
  }
  let frontier: Uint32Array | null = null; // points to look at this round (null: all)
  for (let round = 0; round < MAX_ROUNDS; round++) {
    const add: number[] = [];
    const visit = (j: number) => {
      if (building[j] || porous[j]) return;
      let b = 0, t = 0;
      grid.forEachWithin(j, reach[j], (k) => { t++; b += building[k]; });
      if (t > 0 && 2 * b > t) add.push(j);
    };
    if (frontier) for (const j of frontier) visit(j);
    else for (let j = 0; j < m; j++) visit(j);
    if (!add.length) break;
    for (const j of add) building[j] = 1;
    // Only neighbours of what changed can change next (each at most once in the list: marks).
    const mark = new Uint8Array(m), next: number[] = [];
    for (const j of add) grid.forEachWithin(j, FRONTIER_REACH * reach[j], (k) => { if (!mark[k] && !building[k]) { mark[k] = 1; next.push(k); } });
    next.sort((x, y) => x - y);
    frontier = Uint32Array.from(next);
  }
  // façades: right below a roof point
  const under = P.underRoof * u;
  const below: number[] = [];
  for (let j = 0; j < m; j++) {
    if (building[j]) continue;
    const z = xyz[3 * j + 2];
    let hit = false;
    grid.forEachWithin(j, reach[j], (k) => { if (!hit && building[k] && smooth[k] && xyz[3 * k + 2] - z >= under) hit = true; }, true);
    if (hit) below.push(j);
  }
  for (const j of below) building[j] = 1;

  // --- 5./6. other and vegetation
  let nB = 0, nV = 0, nO = 0;
  for (let j = 0; j < m; j++) {
    if (building[j]) { out[j] = OBJECT_CLASS.building; nB++; continue; }
    const r = seg[j];
    if (smooth[j] && !roof[r] && segArea[r] >= P.lowObjectArea && segHigh[r] * 2 < segCount[r] && segLow[r] * 2 >= segCount[r] && segPorous[r] <= P.roofPorosity * segCount[r] && segSigma[r] <= P.planeSigma) {
      out[j] = OBJECT_CLASS.other; nO++;
      continue;
    }
    out[j] = vegetationClass(hag[j]);
    nV++;
  }
  const segment = new Int32Array(m);
  for (let j = 0; j < m; j++) segment[j] = smooth[j] ? root[j] : -1;
  return { classes: out, segment, stats: { candidates: m, smooth: nSmooth, segments, roofSegments, building: nB, vegetation: nV, other: nO } };
}
