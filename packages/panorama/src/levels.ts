/**
 * Splat sizes from the finest level drawn where a point is. The store's trees refine additively (a child adds
 * points to its parent's), so where a node is drawn with its children, its points and theirs together are as
 * dense as the children: sized from the node's own spacing, its splats are 2× (one level drawn below) to 4×
 * (two levels) too wide, hidden under the finer points but filled pixel by pixel all the same. Measured on
 * the 20 M-point demo store (ODS 2360 × 3200, 4 M points, one eye): the splats covered 37.3 M pixels of a
 * 3.8 M-pixel eye with each node's own spacing, 18.6 M with one level looked up, 14.0 M with two (this file),
 * 12.9 M with every level.
 *
 * A node's point gets a code when it is loaded (view-independent, kept with the node): which child's tight box
 * holds it, and which of that child's children's; at render time a table per drawn node maps codes to the
 * spacing of the points drawn together there (rasterizer `sizes`; see spacingIn).
 * Tight boxes, not octree cells: a point of the parent in a part of a child's cell where the child has no
 * points keeps the parent's spacing there (no holes at the edges of the data).
 */
import type { NodeRecord } from '@vantage/store';

/** Codes: child digit · 9 + grandchild digit (8: in the child's box, no grandchild's); NONE: no child's box. */
export const CODE_NONE = 72;
export const TABLE_SIZE = 73;

type Box = { min: readonly number[]; max: readonly number[] };
/** The boxes a node's points are coded against: its children (by octant digit) and theirs. */
export interface CellBoxes { children: ({ box: Box; children: (Box | null)[] } | null)[] }

const childDigits = (n: NodeRecord): number[] => [0, 1, 2, 3, 4, 5, 6, 7].filter((k) => n.childMask & (1 << k));

/** The boxes of a node's children and grandchildren (undefined for a leaf). */
export function cellBoxes(nodes: ReadonlyMap<string, NodeRecord>, n: NodeRecord): CellBoxes | undefined {
  const ds = childDigits(n);
  if (!ds.length) return undefined;
  const children: CellBoxes['children'] = new Array(8).fill(null);
  for (const d of ds) {
    const c = nodes.get(n.key + d);
    if (!c || c.numPoints === 0) continue;
    const g: (Box | null)[] = new Array(8).fill(null);
    for (const e of childDigits(c)) {
      const x = nodes.get(c.key + e);
      if (x && x.numPoints > 0) g[e] = { min: x.min, max: x.max };
    }
    children[d] = { box: { min: c.min, max: c.max }, children: g };
  }
  return { children };
}

/**
 * Finds the box holding a point among up to 8 boxes by octant digit (x << 2 | y << 1 | z): the boxes lie in
 * the 8 cells of their parent, so a plane per axis between the low and the high ones picks the one candidate
 * (3 compares), and one box test confirms it. Returns the digit or -1.
 */
class OctantFinder {
  private readonly split = [0, 0, 0];
  private readonly onlyHigh = [false, false, false];
  constructor(private readonly boxes: readonly (Box | null)[]) {
    for (let a = 0; a < 3; a++) {
      const m = 4 >> a;
      let maxLo = -Infinity, minHi = Infinity;
      boxes.forEach((b, d) => {
        if (!b) return;
        if (d & m) minHi = Math.min(minHi, b.min[a]); else maxLo = Math.max(maxLo, b.max[a]);
      });
      this.onlyHigh[a] = maxLo === -Infinity;
      this.split[a] = maxLo === -Infinity ? minHi : minHi === Infinity ? maxLo : (maxLo + minHi) / 2;
    }
  }
  find(x: number, y: number, z: number): number {
    const s = this.split, h = this.onlyHigh;
    const d = ((h[0] ? x >= s[0] : x > s[0]) ? 4 : 0) | ((h[1] ? y >= s[1] : y > s[1]) ? 2 : 0) | ((h[2] ? z >= s[2] : z > s[2]) ? 1 : 0);
    const b = this.boxes[d];
    return b && x >= b.min[0] && x <= b.max[0] && y >= b.min[1] && y <= b.max[1] && z >= b.min[2] && z <= b.max[2] ? d : -1;
  }
}

/** Codes points (real coordinates) against a node's boxes: `code(x, y, z)`. */
export function coder(cells: CellBoxes): (x: number, y: number, z: number) => number {
  const top = new OctantFinder(cells.children.map((c) => c?.box ?? null));
  const below = cells.children.map((c) => (c ? new OctantFinder(c.children) : null));
  return (x, y, z) => {
    const d = top.find(x, y, z);
    if (d < 0) return CODE_NONE;
    const e = below[d]!.find(x, y, z);
    return d * 9 + (e < 0 ? 8 : e);
  };
}

/** Points per code (how many of a node's points each child's and grandchild's box holds). */
export function codeCounts(codes: Uint8Array): Uint32Array {
  const c = new Uint32Array(TABLE_SIZE);
  for (let i = 0; i < codes.length; i++) c[codes[i]]++;
  return c;
}

/**
 * Measured spacings are widened by √2: round splats as wide as a square grid's spacing leave its cell corners
 * uncovered. Measured on the demo store (ODS eye from 1.7 m over the ground at its centre, 4 M points, size 1):
 * empty pixels 56.4 % with each node's own spacing (the sky is most of them), 64.4 % / 63.1 % / 60.0 % with
 * factors 1 / √2 / 2, mostly isolated points (sky noise, far walls) no longer blown up to their coarse node's
 * spacing; one eye's draw 0.40-0.45 → 0.31-0.40 CPU s at √2 (a loaded machine: min of 5 runs each).
 */
export const COVER = Math.SQRT2;

/** Largest face of a box: the area its points cover when they sample a surface (terrain, a wall). */
const faceArea = (n: NodeRecord): number => {
  const dx = n.max[0] - n.min[0], dy = n.max[1] - n.min[1], dz = n.max[2] - n.min[2];
  return Math.max(dx * dy, dx * dz, dy * dz);
};

/**
 * The spacing of the points drawn in a box: sqrt(area / points) of the box's own points and those of the drawn
 * ancestors that fall in it (`inside`), never under the node's nominal spacing (its sampling grid) nor over
 * `coarser` (the spacing it refines). The nominal spacing alone is too small where the data is sparser than
 * the node's grid (a leaf holds what is left, maybe a few points per cell of its parent's grid): sized from
 * it alone, the points would leave holes the parent's wide splats used to cover.
 */
const spacingIn = (n: NodeRecord, inside: number, coarser: number): number => {
  const a = faceArea(n), m = n.numPoints + inside;
  const measured = m > 0 && a > 0 ? COVER * Math.sqrt(a / m) : coarser;
  return Math.min(coarser, Math.max(n.spacing, measured));
};

/**
 * The spacing per code for a drawn node: that of the points drawn together in the box the code names (the
 * deepest drawn node among the node, that child and that grandchild, with its drawn ancestors' points there;
 * `countsOf` gives a node's codeCounts when it is loaded). Undefined when none of its children is drawn
 * (every point then has the node's own spacing).
 */
export function spacingTable(
  nodes: ReadonlyMap<string, NodeRecord>, n: NodeRecord, drawn: { has(key: string): boolean }, countsOf: (key: string) => Uint32Array | null | undefined,
): Float32Array | undefined {
  let any = false;
  const t = new Float32Array(TABLE_SIZE).fill(n.spacing);
  const own = countsOf(n.key);
  if (!own) return undefined;
  for (const d of childDigits(n)) {
    const c = nodes.get(n.key + d);
    if (!c || !drawn.has(c.key)) continue;
    any = true;
    let fromN = 0;
    for (let e = 0; e <= 8; e++) fromN += own[d * 9 + e];
    const sc = spacingIn(c, fromN, n.spacing);
    const cc = countsOf(c.key);
    for (let e = 0; e <= 8; e++) {
      const g = e < 8 ? nodes.get(c.key + e) : undefined;
      let fromC = 0;
      if (g && cc) for (let f = 0; f <= 8; f++) fromC += cc[e * 9 + f];
      t[d * 9 + e] = g && drawn.has(g.key) ? spacingIn(g, own[d * 9 + e] + fromC, sc) : sc;
    }
  }
  return any ? t : undefined;
}
