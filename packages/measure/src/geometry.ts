/**
 * Lengths, areas, angles and height differences of measurement geometry: no imports, no Node APIs, so the web
 * tools compute what this tab keeps without a workspace with the very functions the server uses
 * (`@vantage/measure/geometry`). Geometry is computed relative to the first vertex where large projected
 * coordinates would lose precision.
 */
export type V3 = [number, number, number];

export function polylineLength(points: V3[]): { length3d: number; lengthXY: number; segments: number[]; heightDifference: number } {
  const segments: number[] = [];
  let length3d = 0, lengthXY = 0;
  for (let i = 1; i < points.length; i++) {
    const [dx, dy, dz] = [0, 1, 2].map((a) => points[i][a] - points[i - 1][a]);
    const s = Math.hypot(dx, dy, dz);
    segments.push(s);
    length3d += s;
    lengthXY += Math.hypot(dx, dy);
  }
  return { length3d, lengthXY, segments, heightDifference: points[points.length - 1][2] - points[0][2] };
}

/** The angle at the middle vertex b between the rays to a and c, degrees (0…180), in 3D. */
export function angleAt(a: V3, b: V3, c: V3): { angleDeg: number } {
  const u = [a[0] - b[0], a[1] - b[1], a[2] - b[2]], v = [c[0] - b[0], c[1] - b[1], c[2] - b[2]];
  const cross = Math.hypot(u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]);
  // atan2 of |u×v| and u·v: exact near 0° and 180°, where acos of the normalised dot loses digits.
  return { angleDeg: (Math.atan2(cross, u[0] * v[0] + u[1] * v[1] + u[2] * v[2]) * 180) / Math.PI };
}

/** Height difference from a to b, with the distances between them and the slope (percent; null when vertical). */
export function heightDifference(a: V3, b: V3): { heightDifference: number; lengthXY: number; length3d: number; slopePercent: number | null } {
  const lengthXY = Math.hypot(b[0] - a[0], b[1] - a[1]), dz = b[2] - a[2];
  return { heightDifference: dz, lengthXY, length3d: Math.hypot(lengthXY, dz), slopePercent: lengthXY > 0 ? (dz / lengthXY) * 100 : null };
}

/** Area of the polygon projected on XY (shoelace), its perimeter in XY and 3D. */
export function polygonArea(polygon: V3[]): { areaXY: number; perimeterXY: number; perimeter3d: number } {
  const [ox, oy] = polygon[0];
  let a = 0;
  for (let i = 0; i < polygon.length; i++) {
    const p = polygon[i], q = polygon[(i + 1) % polygon.length];
    a += (p[0] - ox) * (q[1] - oy) - (q[0] - ox) * (p[1] - oy);
  }
  const ring = [...polygon, polygon[0]];
  const l = polylineLength(ring);
  return { areaXY: Math.abs(a) / 2, perimeterXY: l.lengthXY, perimeter3d: l.length3d };
}

/** Even-odd point-in-polygon test in XY (vertices relative to the same origin as x, y). */
export function inPolygon(x: number, y: number, poly: Float64Array): boolean {
  let inside = false;
  const n = poly.length / 2;
  for (let i = 0, j = n - 1; i < n; j = i++) {
    const xi = poly[2 * i], yi = poly[2 * i + 1], xj = poly[2 * j], yj = poly[2 * j + 1];
    if ((yi > y) !== (yj > y) && x < ((xj - xi) * (y - yi)) / (yj - yi) + xi) inside = !inside;
  }
  return inside;
}
