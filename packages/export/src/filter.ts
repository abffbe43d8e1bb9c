/**
 * Which points an export takes: a box (minx,miny,minz,maxx,maxy,maxz, bounds included), an XY polygon
 * extruded over all heights (crossing-number rule), a class list, value ranges of attributes (layer
 * attributes as `<layer>.<attribute>`; points without a value never match); all that are given must hold. The parsers
 * are the one home of the text forms (`1,2,3,…`) the HTTP route and the CLI accept; their messages name the
 * field and the problem.
 *
 * Coordinates are the dataset's real ones, computed from the stored integers as readers compute them
 * (int × scale + offset, in doubles), so a point in the output is exactly a point the box or polygon holds.
 */
import type { PointChunk } from '@vantage/las/types';
import type { DatasetMeta, NodeRecord } from '@vantage/store';

export type Box3 = [number, number, number, number, number, number];

export interface ExportFilter {
  /** minx, miny, minz, maxx, maxy, maxz (inclusive). */
  bbox?: Box3;
  /** XY vertices x1, y1, x2, y2, … (at least 3; closed implicitly). */
  polygon?: number[];
  /** ASPRS class values (the dataset's `classification`). */
  classes?: number[];
  /** min ≤ value ≤ max of an attribute: a stored one (`intensity`) or a layer's (`<layer>.<attribute>`). */
  ranges?: AttributeRange[];
}

export interface AttributeRange { attribute: string; min: number; max: number }

/** The most ranges one export accepts. */
export const MAX_RANGES = 16;

/** The most polygon vertices accepted (a lasso drawn in the viewer has tens to hundreds). */
export const MAX_POLYGON_VERTICES = 10_000;

/** A comma list of finite numbers, or the problem with it. */
function numbers(s: string, field: string): number[] {
  const parts = s.split(',');
  const v = parts.map((p) => (p.trim() === '' ? NaN : Number(p)));
  const bad = v.findIndex((x) => !Number.isFinite(x));
  if (bad >= 0) throw new FilterError(field, `value ${bad + 1} ("${parts[bad]!.trim().slice(0, 40)}") is not a finite number`);
  return v;
}

export class FilterError extends Error {
  constructor(readonly field: string, readonly problem: string) {
    super(`${field}: ${problem}`);
    this.name = 'FilterError';
  }
}

export function parseBbox(s: string, field = 'bbox'): Box3 {
  const v = numbers(s, field);
  if (v.length !== 6) throw new FilterError(field, `needs 6 numbers minx,miny,minz,maxx,maxy,maxz, got ${v.length}`);
  for (let k = 0; k < 3; k++) {
    if (v[k]! > v[k + 3]!) throw new FilterError(field, `min${'xyz'[k]} ${v[k]} exceeds max${'xyz'[k]} ${v[k + 3]}`);
  }
  return v as Box3;
}

export function parsePolygon(s: string, field = 'polygon'): number[] {
  const v = numbers(s, field);
  if (v.length % 2) throw new FilterError(field, `needs x,y pairs, got ${v.length} numbers (odd)`);
  if (v.length < 6) throw new FilterError(field, `needs at least 3 vertices x1,y1,x2,y2,x3,y3, got ${v.length / 2}`);
  if (v.length / 2 > MAX_POLYGON_VERTICES) throw new FilterError(field, `has ${v.length / 2} vertices, at most ${MAX_POLYGON_VERTICES} are accepted`);
  return v;
}

export function parseClasses(s: string, field = 'classes'): number[] {
  const parts = s.split(',');
  const out = new Set<number>();
  for (const p of parts) {
    const t = p.trim();
    if (!/^\d{1,3}$/.test(t) || Number(t) > 255) throw new FilterError(field, `"${t.slice(0, 40)}" is not a class value (an integer 0-255)`);
    out.add(Number(t));
  }
  return [...out].sort((a, b) => a - b);
}

/** `name:min:max[;name:min:max…]` (names: letters, digits, "_", "-", "."). */
export function parseRanges(s: string, field = 'range'): AttributeRange[] {
  const parts = s.split(';');
  if (parts.length > MAX_RANGES) throw new FilterError(field, `has ${parts.length} ranges, at most ${MAX_RANGES} are accepted`);
  return parts.map((p) => {
    const m = /^([A-Za-z0-9_.-]{1,300}):([^:]*):([^:]*)$/.exec(p.trim());
    if (!m) throw new FilterError(field, `"${p.trim().slice(0, 60)}" is not attribute:min:max (e.g. intensity:100:2000)`);
    const [min, max] = [m[2]!, m[3]!].map((v) => (v.trim() === '' ? NaN : Number(v)));
    if (!Number.isFinite(min) || !Number.isFinite(max)) throw new FilterError(field, `the bounds of ${m[1]} ("${m[2]}", "${m[3]}") must be finite numbers`);
    if (min! > max!) throw new FilterError(field, `the min ${min} of ${m[1]} exceeds its max ${max}`);
    return { attribute: m[1]!, min: min!, max: max! };
  });
}

/** A range's column in one node, and the value that means "no value" there (never matched). */
export interface RangeColumn { values: ArrayLike<number | bigint>; noData?: number }

/** The filter compiled against a dataset's grid: node pruning and per-point selection. */
export class PointSelector {
  private readonly scale: number[];
  private readonly offset: number[];
  private readonly px?: Float64Array;
  private readonly py?: Float64Array;
  /** XY bounds of the polygon (nodes beyond them are skipped). */
  private readonly pbox?: [number, number, number, number];
  private readonly classSet?: Uint8Array;

  constructor(meta: Pick<DatasetMeta, 'scale' | 'offset'>, readonly filter: ExportFilter) {
    this.scale = meta.scale;
    this.offset = meta.offset;
    const poly = filter.polygon;
    if (poly) {
      const n = poly.length / 2;
      this.px = new Float64Array(n);
      this.py = new Float64Array(n);
      for (let i = 0; i < n; i++) { this.px[i] = poly[2 * i]!; this.py[i] = poly[2 * i + 1]!; }
      this.pbox = [Math.min(...this.px), Math.min(...this.py), Math.max(...this.px), Math.max(...this.py)];
    }
    if (filter.classes) {
      this.classSet = new Uint8Array(256);
      for (const c of filter.classes) this.classSet[c] = 1;
    }
  }

  /** Whether every point passes (no filter at all). */
  get everything(): boolean {
    return !this.filter.bbox && !this.px && !this.classSet && !this.filter.ranges?.length;
  }

  /**
   * Whether a node may hold selected points, from its tight bounds (widened by one grid step: the bounds
   * are doubles computed from the integers, a point on the box's face must not be lost to rounding).
   */
  mayMeet(node: NodeRecord): boolean {
    if (node.numPoints === 0 || node.byteSize === 0) return false;
    const s = this.scale, b = this.filter.bbox;
    if (b) {
      for (let k = 0; k < 3; k++) {
        if (node.max[k]! + Math.abs(s[k]!) < b[k]! || node.min[k]! - Math.abs(s[k]!) > b[k + 3]!) return false;
      }
    }
    const pb = this.pbox;
    if (pb) {
      if (node.max[0]! + Math.abs(s[0]!) < pb[0] || node.min[0]! - Math.abs(s[0]!) > pb[2]) return false;
      if (node.max[1]! + Math.abs(s[1]!) < pb[1] || node.min[1]! - Math.abs(s[1]!) > pb[3]) return false;
    }
    return true;
  }

  /** Indices of the chunk's points that pass, in stored order; null when all do. `ranges`: the columns of `filter.ranges`, in order. */
  select(c: PointChunk, ranges: RangeColumn[] = []): Uint32Array | null {
    if (this.everything) return null;
    const rs = this.filter.ranges ?? [];
    if (ranges.length !== rs.length) throw new Error(`select: ${ranges.length} range columns for ${rs.length} ranges`);
    const n = c.count;
    const keep = new Uint32Array(n);
    let m = 0;
    const [sx, sy, sz] = this.scale as [number, number, number];
    const [ox, oy, oz] = this.offset as [number, number, number];
    const b = this.filter.bbox;
    const cls = this.classSet ? (c.attributes.classification as Uint8Array | undefined) : undefined;
    const { X, Y, Z } = c;
    for (let i = 0; i < n; i++) {
      if (this.classSet && !this.classSet[cls ? cls[i]! : 0]) continue;
      const x = X[i]! * sx + ox, y = Y[i]! * sy + oy;
      if (b) {
        const z = Z[i]! * sz + oz;
        if (x < b[0] || x > b[3] || y < b[1] || y > b[4] || z < b[2] || z > b[5]) continue;
      }
      if (this.px && !this.inPolygon(x, y)) continue;
      let inRanges = true;
      for (let k = 0; k < rs.length && inRanges; k++) {
        const v = Number(ranges[k]!.values[i]!);
        // NaN fails both comparisons: float no-data never matches; integer no-data is excluded by value.
        inRanges = v >= rs[k]!.min && v <= rs[k]!.max && v !== ranges[k]!.noData;
      }
      if (!inRanges) continue;
      keep[m++] = i;
    }
    return m === n ? null : keep.subarray(0, m);
  }

  /** Crossing-number test (W. R. Franklin's pnpoly): a point on a left/bottom edge is in, on a right/top edge out. */
  private inPolygon(x: number, y: number): boolean {
    const px = this.px!, py = this.py!;
    const pb = this.pbox!;
    if (x < pb[0] || x > pb[2] || y < pb[1] || y > pb[3]) return false;
    let inside = false;
    for (let a = 0, b = px.length - 1; a < px.length; b = a++) {
      const ya = py[a]!, yb = py[b]!;
      if ((ya > y) !== (yb > y) && x < ((px[b]! - px[a]!) * (y - ya)) / (yb - ya) + px[a]!) inside = !inside;
    }
    return inside;
  }
}
