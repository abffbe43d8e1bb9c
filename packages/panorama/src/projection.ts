/**
 * The panorama projection rules: one home (the server's rasterizer wasm/src/raster.cpp implements the
 * same numbers in C++; the pick route, the tests and the thin/XR clients use these functions).
 * Framework-free, no Node APIs (the browser pages import it as `@vantage/panorama/projection`).
 *
 * World frame: the dataset CRS's axes (x east, y north, z up), real coordinates.
 * Compass azimuth: degrees clockwise from +y; relative azimuth a = azimuth − heading, wrapped to [−180, 180).
 * Elevation el: degrees, +90 up. Pixel (i, j) covers [i, i+1) × [j, j+1); its centre is (i+0.5, j+0.5).
 *
 * - equirect (W×H): x = (a/360 + 0.5)·W, y = (0.5 − el/180)·H (the centre looks along the heading).
 * - ods (W×H, H even): two equirect eyes of W×H/2, left eye rows [0, H/2), right eye rows [H/2, H).
 * - cube (W×H, W/3 = H/2 = F): faces in a 3×2 grid, row 0 front, right, back; row 1 left, up, down.
 *
 * ODS, the tangent rule (why it is exact, no strips): each eye sits on the viewing circle of radius
 * r = ipd/2 around the position and looks along the circle's tangent. For a point P (relative to the
 * position, d = |P.xy|, β = atan2(P.y, P.x)) the one tangent line through P.xy touches the circle at
 * the point whose radius is perpendicular to it: the right triangle (centre, touch point, P.xy) has
 * hypotenuse d and side r, so the ray's direction differs from β by γ = asin(r/d), its horizontal
 * length is t = sqrt(d² − r²): left eye α_L = β − γ, right eye α_R = β + γ, el = atan2(P.z, t), and
 * the distance from the eye is sqrt(t² + P.z²). Points inside the circle (d ≤ r) have no tangent ray.
 */

export type Projection = 'equirect' | 'cube' | 'ods';
export type Eye = 'mono' | 'left' | 'right';
export type Vec3 = [number, number, number];

export interface PanoramaView {
  projection: Projection;
  width: number;
  height: number;
  /** Real coordinates (the dataset CRS). */
  position: [number, number, number];
  /** Degrees clockwise from +y (grid north). */
  heading: number;
  /** Metres, ods only (default 0.064). */
  ipd: number;
}

export interface ProjectedPoint {
  /** Fractional pixel coordinates of the whole image. */
  x: number;
  y: number;
  /** Metres from the eye (mono: from the position). */
  depth: number;
  eye: Eye;
}

export const DEFAULT_IPD = 0.064;
const DEG = Math.PI / 180;
const TWO_PI = 2 * Math.PI;

/** Degrees wrapped to [−180, 180). */
export function wrapDegrees(a: number): number {
  const w = ((((a + 180) % 360) + 360) % 360) - 180;
  return w === 180 ? -180 : w;
}

/** Maths angle (radians, CCW from +x) → compass azimuth (degrees, clockwise from +y). */
export function compassAzimuth(mathsAngle: number): number {
  return 90 - mathsAngle / DEG;
}

/** A view's size and projection are consistent (throws an Error naming the field otherwise). */
export function checkView(view: PanoramaView): void {
  if (view.projection !== 'equirect' && view.projection !== 'cube' && view.projection !== 'ods')
    throw new RangeError(`projection must be equirect, cube or ods, got ${String(view.projection)}`);
  const { width: w, height: h } = view;
  if (!Number.isInteger(w) || w < 1) throw new RangeError(`width must be a positive integer, got ${w}`);
  if (!Number.isInteger(h) || h < 1) throw new RangeError(`height must be a positive integer, got ${h}`);
  if (view.projection === 'ods' && h % 2 !== 0) throw new RangeError(`height of an ods panorama must be even (two eyes), got ${h}`);
  if (view.projection === 'cube' && (w % 3 !== 0 || w / 3 !== h / 2))
    throw new RangeError(`a cube panorama needs width/3 = height/2 (square faces in a 3×2 grid), got ${w}×${h}`);
  if (!view.position.every(Number.isFinite)) throw new RangeError('position must be three finite numbers');
  if (!Number.isFinite(view.heading)) throw new RangeError('heading must be a finite number');
}

/** Half the IPD (the viewing circle's radius) of an ods view; 0 otherwise. */
export function eyeRadius(view: PanoramaView): number {
  return view.projection === 'ods' ? (view.ipd ?? DEFAULT_IPD) / 2 : 0;
}

/** Rows [y0, y1) of an eye: the left eye is the top half of an ods image; mono is the whole image. */
export function eyeRows(view: PanoramaView, eye: Eye): [number, number] {
  if (view.projection !== 'ods' || eye === 'mono') return [0, view.height];
  const h = view.height / 2;
  return eye === 'left' ? [0, h] : [h, view.height];
}

/** The eye a row belongs to. */
export function eyeOfRow(view: PanoramaView, y: number): Eye {
  if (view.projection !== 'ods') return 'mono';
  return y < view.height / 2 ? 'left' : 'right';
}

// ------------------------------------------------------------------ cube faces

export type CubeFace = 'front' | 'right' | 'back' | 'left' | 'up' | 'down';
/** In tie-break order; cell = (column, row) in the 3×2 grid. */
export const CUBE_FACES: readonly { face: CubeFace; cell: [number, number] }[] = [
  { face: 'front', cell: [0, 0] },
  { face: 'right', cell: [1, 0] },
  { face: 'back', cell: [2, 0] },
  { face: 'left', cell: [0, 1] },
  { face: 'up', cell: [1, 1] },
  { face: 'down', cell: [2, 1] },
];

/** The heading's horizontal unit vector f and r = f turned 90° clockwise (to the right). */
export function headingAxes(heading: number): { f: Vec3; r: Vec3; u: Vec3 } {
  const s = Math.sin(heading * DEG), c = Math.cos(heading * DEG);
  return { f: [s, c, 0], r: [c, -s, 0], u: [0, 0, 1] };
}

const neg = (v: Vec3): Vec3 => [-v[0], -v[1], -v[2]];
const dot = (a: Vec3, b: Vec3): number => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];

/** Each face's (look, image-right, image-up) for a heading, in CUBE_FACES order. */
export function cubeFaceAxes(heading: number): { look: Vec3; right: Vec3; up: Vec3 }[] {
  const { f, r, u } = headingAxes(heading);
  return [
    { look: f, right: r, up: u },
    { look: r, right: neg(f), up: u },
    { look: neg(f), right: neg(r), up: u },
    { look: neg(r), right: f, up: u },
    { look: u, right: r, up: neg(f) },
    { look: neg(u), right: r, up: f },
  ];
}

/** The face of a direction (largest look component; ties: the first face) and its face coordinates. */
export function cubeFaceOf(heading: number, dir: Vec3): { index: number; X: number; Y: number; Z: number } {
  const axes = cubeFaceAxes(heading);
  let best = 0, bestZ = -Infinity;
  for (let i = 0; i < 6; i++) {
    const z = dot(dir, axes[i]!.look);
    if (z > bestZ) (bestZ = z), (best = i);
  }
  const a = axes[best]!;
  return { index: best, X: dot(dir, a.right), Y: dot(dir, a.up), Z: bestZ };
}

/** Side of a cube face in pixels. */
export function cubeFaceSize(view: PanoramaView): number {
  return view.width / 3;
}

// ------------------------------------------------------------------ forward

/** Equirect pixel of a direction given by its maths angle α (radians) and elevation (radians) in rows [y0, y0+h). */
function equirectPixel(view: PanoramaView, alpha: number, el: number, y0: number, h: number): { x: number; y: number } {
  const a = wrapDegrees(compassAzimuth(alpha) - view.heading);
  const x = (a / 360 + 0.5) * view.width;
  return { x: x >= view.width ? x - view.width : x, y: y0 + (0.5 - el / Math.PI) * h };
}

/**
 * Where a point lands: fractional pixel coordinates of the whole image and its depth (metres from the
 * eye). ods: two entries (left, right); otherwise one; [] when not drawable (at the position, or
 * inside the ods viewing circle).
 */
export function projectPoint(view: PanoramaView, p: readonly [number, number, number]): ProjectedPoint[] {
  const px = p[0] - view.position[0], py = p[1] - view.position[1], pz = p[2] - view.position[2];
  const d2 = px * px + py * py;
  if (view.projection === 'ods') {
    const r = eyeRadius(view);
    if (d2 <= r * r) return [];
    const d = Math.sqrt(d2), t = Math.sqrt(d2 - r * r);
    const beta = Math.atan2(py, px), gamma = Math.asin(r / d);
    const el = Math.atan2(pz, t), depth = Math.sqrt(t * t + pz * pz);
    const h = view.height / 2;
    const L = equirectPixel(view, beta - gamma, el, 0, h), R = equirectPixel(view, beta + gamma, el, h, h);
    return [
      { x: L.x, y: L.y, depth, eye: 'left' },
      { x: R.x, y: R.y, depth, eye: 'right' },
    ];
  }
  const depth = Math.sqrt(d2 + pz * pz);
  if (depth === 0) return [];
  if (view.projection === 'equirect') {
    const q = equirectPixel(view, Math.atan2(py, px), Math.atan2(pz, Math.sqrt(d2)), 0, view.height);
    return [{ x: q.x, y: q.y, depth, eye: 'mono' }];
  }
  const F = cubeFaceSize(view);
  const { index, X, Y, Z } = cubeFaceOf(view.heading, [px, py, pz]);
  const [cx, cy] = CUBE_FACES[index]!.cell;
  return [{ x: cx * F + ((X / Z + 1) / 2) * F, y: cy * F + ((1 - Y / Z) / 2) * F, depth, eye: 'mono' }];
}

/**
 * The pixel a ray direction (unit or not) appears at, seen from `eye` (ods: a ray leaving the viewing
 * circle tangentially in that direction, in that eye's rows; 'mono' of an ods view: the left eye's
 * rows; otherwise from the position). For placing annotations or a controller ray in a panorama: for a
 * point at a finite distance use projectPoint, which knows where each eye sits.
 */
export function directionToPixel(view: PanoramaView, dir: readonly [number, number, number], eye: Eye = 'mono'): { x: number; y: number } {
  const [dx, dy, dz] = dir;
  if (view.projection === 'cube') {
    const F = cubeFaceSize(view);
    const { index, X, Y, Z } = cubeFaceOf(view.heading, [dx, dy, dz]);
    const [cx, cy] = CUBE_FACES[index]!.cell;
    return { x: cx * F + ((X / Z + 1) / 2) * F, y: cy * F + ((1 - Y / Z) / 2) * F };
  }
  const [y0, y1] = eyeRows(view, view.projection === 'ods' && eye === 'mono' ? 'left' : eye);
  return equirectPixel(view, Math.atan2(dy, dx), Math.atan2(dz, Math.hypot(dx, dy)), y0, y1 - y0);
}

// ------------------------------------------------------------------ inverse

/** Unit direction of compass azimuth A and elevation el (degrees). */
export function directionOf(azimuthDeg: number, elDeg: number): Vec3 {
  const A = azimuthDeg * DEG, e = elDeg * DEG;
  return [Math.sin(A) * Math.cos(e), Math.cos(A) * Math.cos(e), Math.sin(e)];
}

/**
 * The ray at a pixel position (fractional; a pixel's centre is (i+0.5, j+0.5)): its origin (ods: the
 * eye's point on the viewing circle; otherwise the position) and unit direction. Inverts projectPoint.
 */
export function pixelRay(view: PanoramaView, x: number, y: number): { origin: Vec3; direction: Vec3 } {
  const pos = view.position;
  if (view.projection === 'cube') {
    const F = cubeFaceSize(view);
    const col = Math.min(2, Math.max(0, Math.floor(x / F))), row = Math.min(1, Math.max(0, Math.floor(y / F)));
    const index = CUBE_FACES.findIndex((c) => c.cell[0] === col && c.cell[1] === row);
    const a = cubeFaceAxes(view.heading)[index]!;
    const X = ((x - col * F) / F) * 2 - 1, Y = 1 - ((y - row * F) / F) * 2;
    const v: Vec3 = [0, 1, 2].map((k) => a.look[k]! + X * a.right[k]! + Y * a.up[k]!) as Vec3;
    const n = Math.hypot(...v);
    return { origin: [pos[0], pos[1], pos[2]], direction: [v[0] / n, v[1] / n, v[2] / n] };
  }
  const eye = eyeOfRow(view, y);
  const [y0, y1] = eyeRows(view, eye);
  const a = (x / view.width - 0.5) * 360;
  const el = (0.5 - (y - y0) / (y1 - y0)) * 180;
  const direction = directionOf(a + view.heading, el);
  if (eye === 'mono') return { origin: [pos[0], pos[1], pos[2]], direction };
  // The eye point: the horizontal direction u turned 90° to the left (left eye) or right, times r.
  const r = eyeRadius(view), alpha = (90 - (a + view.heading)) * DEG;
  const s = eye === 'left' ? r : -r;
  return { origin: [pos[0] - s * Math.sin(alpha), pos[1] + s * Math.cos(alpha), pos[2]], direction };
}

/** Radians per pixel, the finest of the two axes (what LOD and splat sizes are measured against). */
export function pixelAngle(view: PanoramaView): number {
  if (view.projection === 'cube') {
    // A face of F px spans tan ∈ [−1, 1]: 2/F radians per pixel at the face centre (the coarsest spot;
    // towards the edges pixels get up to 2× finer, 3× at the corners). The rasterizer measures cube
    // splats against this with the point's depth along the face's look axis, which is what makes a
    // splat cover the same world size everywhere on a perspective face.
    return 2 / cubeFaceSize(view);
  }
  const rows = view.projection === 'ods' ? view.height / 2 : view.height;
  return Math.min(TWO_PI / view.width, Math.PI / rows);
}
