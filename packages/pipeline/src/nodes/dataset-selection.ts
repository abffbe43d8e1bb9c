/**
 * What readers.dataset and writers.attributes share: the selection of a dataset read (which nodes, which of
 * their points, in which order), so that results can be stored back as per-point attribute layers of the
 * dataset (see @vantage/store's layers).
 *
 * Stream order. readers.dataset emits the selected nodes in catalog order (level, then key: the order of
 * `Store.nodes`), each node's points in their stored order (the order `decodeNode` gives), skipping points
 * outside the bbox. So the stream index of a point follows from the options and the catalog alone:
 * `planDatasetRead` computes the node list and, for nodes the bbox cuts, which of their points are read.
 * writers.attributes walks the same list to put every value back at (node key, index in node).
 *
 * The writer finds the reader's selection through the stream's `source` object (filters pass it on when
 * they spread their input's StreamInfo). It checks that the points arrive as they were read: the package
 * starts are contiguous, the count is the one read, and an order-sensitive hash of X/Y per node matches the
 * reader's (filters may rewrite Z or any attribute, not move, drop, add or reorder points).
 */
import type { PointChunk } from '@vantage/las';
import type { DatasetMeta, NodeRecord } from '@vantage/store';
import type { StreamInfo } from '../types.ts';

/** One node of a dataset read, in stream order. */
export interface SelectedNode {
  record: NodeRecord;
  /** Points of the node that are read (all of them unless the bbox cuts the node). */
  count: number;
  /** For nodes the bbox cuts: 1 for each point of the node that is read, in stored order. */
  mask?: Uint8Array;
  /** Order-sensitive hash of the read points' X/Y, set by the reader before it emits the node's points. */
  check?: number;
}

/** What a readers.dataset instance reads: enough to map every stream index to (node, index in node). */
export interface DatasetSelection {
  /** Real path of the store folder. */
  storeRoot: string;
  meta: DatasetMeta;
  version: string;
  bbox?: [number, number, number, number];
  maxLevel?: number;
  nodes: SelectedNode[];
  pointCount: number;
}

/** Reader selections by the `source` object of the stream they describe (filters pass that object on). */
const SELECTIONS = new WeakMap<object, DatasetSelection>();

/** Records the selection a reader's stream comes from, under the stream's `source` object. */
export function recordSelection(source: object, sel: DatasetSelection): void {
  SELECTIONS.set(source, sel);
}

/** The dataset selection a stream comes from, when it comes from readers.dataset in this process. */
export function datasetSelectionOf(info: StreamInfo): DatasetSelection | undefined {
  return SELECTIONS.get(info.source);
}

export const versionOf = (meta: DatasetMeta): string => meta.dir.slice(meta.dir.indexOf('@') + 1);

/** Order-sensitive 32-bit hash (FNV-1a style over the 32-bit words) of X/Y of points [from, to). */
export function hashXY(h: number, X: Int32Array, Y: Int32Array, from: number, to: number): number {
  for (let i = from; i < to; i++) {
    h = Math.imul(h ^ X[i], 0x01000193);
    h = Math.imul(h ^ Y[i], 0x01000193);
  }
  return h >>> 0;
}
export const HASH_SEED = 0x811c9dc5;

/** Points of a decoded node inside the bbox (inclusive edges), as a 0/1 mask. */
function bboxMask(c: PointChunk, meta: DatasetMeta, bbox: [number, number, number, number]): Uint8Array {
  const [sx, sy] = meta.scale, [ox, oy] = meta.offset;
  const m = new Uint8Array(c.count);
  for (let i = 0; i < c.count; i++) {
    const x = c.X[i] * sx + ox, y = c.Y[i] * sy + oy;
    m[i] = x >= bbox[0] && x <= bbox[2] && y >= bbox[1] && y <= bbox[3] ? 1 : 0;
  }
  return m;
}

/**
 * The nodes (in stream order) and points a read of `meta` with these options covers. Exact: nodes whose
 * tight bounds the bbox cuts are decoded to count their points inside it (nodes clearly inside or outside
 * are not decoded). `read` reads a node's points (`Store.openNodeReader`'s `points`).
 */
export function planDatasetRead(
  meta: DatasetMeta, nodes: NodeRecord[], opts: { bbox?: [number, number, number, number]; maxLevel?: number },
  read: (n: NodeRecord) => PointChunk,
): { nodes: SelectedNode[]; pointCount: number } {
  const out: SelectedNode[] = [];
  let total = 0;
  const b = opts.bbox;
  // One grid step of slack: node bounds are doubles computed elsewhere; points near an edge are tested exactly.
  const ex = meta.scale[0], ey = meta.scale[1];
  for (const n of nodes) {
    if (n.numPoints === 0 || (opts.maxLevel !== undefined && n.level > opts.maxLevel)) continue;
    if (!b) {
      out.push({ record: n, count: n.numPoints });
      total += n.numPoints;
      continue;
    }
    if (n.max[0] < b[0] - ex || n.min[0] > b[2] + ex || n.max[1] < b[1] - ey || n.min[1] > b[3] + ey) continue;
    if (n.min[0] >= b[0] + ex && n.max[0] <= b[2] - ex && n.min[1] >= b[1] + ey && n.max[1] <= b[3] - ey) {
      out.push({ record: n, count: n.numPoints });
      total += n.numPoints;
      continue;
    }
    const c = read(n);
    const mask = bboxMask(c, meta, b);
    let k = 0;
    for (let i = 0; i < mask.length; i++) k += mask[i];
    if (!k) continue;
    out.push(k === n.numPoints ? { record: n, count: k } : { record: n, count: k, mask });
    total += k;
  }
  return { nodes: out, pointCount: total };
}
