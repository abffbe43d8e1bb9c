/**
 * Change regions as the viewer outlines them, without a renderer: the rings of a GeoJSON FeatureCollection
 * (Polygon / MultiPolygon, real coordinates of the dataset), whether a region rose or dropped, and the height
 * each vertex is drawn at: its own z when the GeoJSON has one, else the points' surface there (HeightGrid).
 */

type Position = number[];
export interface RegionFeature {
  type?: string;
  geometry?: { type?: string; coordinates?: unknown } | null;
  properties?: Record<string, unknown> | null;
}
export interface RegionCollection { type?: string; features?: RegionFeature[] }

export interface RegionOutline {
  /** Closed rings (first vertex not repeated at the end): outer boundaries and holes alike. */
  rings: Position[][];
  /** +1 raised (volume gained), -1 lowered, 0 neither or unknown. */
  sign: number;
  properties: Record<string, unknown>;
}

const isPos = (p: unknown): p is Position => Array.isArray(p) && p.length >= 2 && p.every((v) => typeof v === 'number' && Number.isFinite(v));

function ringsOf(g: RegionFeature['geometry']): Position[][] {
  const polys = g?.type === 'Polygon' ? [g.coordinates] : g?.type === 'MultiPolygon' && Array.isArray(g.coordinates) ? g.coordinates : [];
  const out: Position[][] = [];
  for (const poly of polys) {
    if (!Array.isArray(poly)) continue;
    for (const ring of poly) {
      if (!Array.isArray(ring)) continue;
      const r = ring.filter(isPos);
      // GeoJSON repeats the first position at the end; a line loop closes by itself.
      if (r.length > 1 && r[0].every((v, k) => v === r[r.length - 1][k])) r.pop();
      if (r.length >= 2) out.push(r);
    }
  }
  return out;
}

const num = (v: unknown): number | undefined => (typeof v === 'number' && Number.isFinite(v) ? v : undefined);

/** Raised or lowered, from what the region says: its sign (filters.changeregions), else its net volume, else its mean distance. */
export function regionSign(p: Record<string, unknown>): number {
  if (num(p.sign) !== undefined) return Math.sign(num(p.sign)!);
  const gained = num(p.volumeGained), lost = num(p.volumeLost);
  const v = gained !== undefined || lost !== undefined ? (gained ?? 0) - (lost ?? 0) : num(p.meanDistance) ?? 0;
  return Math.sign(v);
}

/** The outlines of a regions document; features that are not polygons, and broken coordinates, are skipped. */
export function regionOutlines(fc: RegionCollection): RegionOutline[] {
  const out: RegionOutline[] = [];
  for (const f of Array.isArray(fc?.features) ? fc.features : []) {
    const rings = ringsOf(f?.geometry);
    if (!rings.length) continue;
    const properties = f.properties && typeof f.properties === 'object' ? f.properties : {};
    out.push({ rings, sign: regionSign(properties), properties });
  }
  return out;
}

/**
 * The top of the points on a square grid over the dataset's footprint: where outlines without z are drawn, so
 * that they lie on the surface they enclose (roofs, crowns, the ground). Cells without points take the
 * nearest filled cell's height along their row or column, else `fallback`.
 */
export class HeightGrid {
  readonly top: Float32Array;
  private readonly cell: number;

  constructor(readonly min: [number, number], max: [number, number], readonly cells = 256) {
    this.cell = Math.max(max[0] - min[0], max[1] - min[1], 1e-9) / cells;
    this.top = new Float32Array(cells * cells).fill(-Infinity);
  }

  private index(x: number, y: number): number {
    const i = Math.min(this.cells - 1, Math.max(0, Math.floor((x - this.min[0]) / this.cell)));
    const j = Math.min(this.cells - 1, Math.max(0, Math.floor((y - this.min[1]) / this.cell)));
    return j * this.cells + i;
  }

  add(x: number, y: number, z: number): void {
    const k = this.index(x, y);
    if (z > this.top[k]) this.top[k] = z;
  }

  at(x: number, y: number, fallback: number): number {
    const k = this.index(x, y);
    if (this.top[k] > -Infinity) return this.top[k];
    const i0 = k % this.cells, j0 = Math.floor(k / this.cells);
    for (let d = 1; d < this.cells; d++) {
      for (const [i, j] of [[i0 - d, j0], [i0 + d, j0], [i0, j0 - d], [i0, j0 + d]]) {
        if (i >= 0 && j >= 0 && i < this.cells && j < this.cells && this.top[j * this.cells + i] > -Infinity) return this.top[j * this.cells + i];
      }
    }
    return fallback;
  }
}

/**
 * The outlines as line segments (two vertices each, x y z), by sign, in the scene: `height` gives the z of a
 * vertex without one (real dataset coordinates, like the GeoJSON's), `place` carries a real dataset point into
 * the scene (its placement: shifted, or reprojected into the workspace frame), so an outline lies on the
 * points it encloses whichever CRS its dataset is in.
 */
export function outlineSegments(outlines: RegionOutline[], height: (x: number, y: number) => number, place: (p: [number, number, number]) => [number, number, number]): Map<number, Float32Array> {
  const bySign = new Map<number, number[]>();
  for (const o of outlines) {
    const pos = bySign.get(o.sign) ?? [];
    bySign.set(o.sign, pos);
    for (const ring of o.rings) {
      const placed = ring.map((p) => place([p[0], p[1], p.length > 2 ? p[2] : height(p[0], p[1])]));
      for (let i = 0; i < placed.length; i++) pos.push(...placed[i], ...placed[(i + 1) % placed.length]);
    }
  }
  const out = new Map<number, Float32Array>();
  for (const [sign, pos] of bySign) if (pos.length) out.set(sign, new Float32Array(pos));
  return out;
}
