/**
 * readers.dataset and writers.attributes: pipelines over stored datasets, and their results stored back
 * as per-point attribute layers of the dataset (see @vantage/store's layers).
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
import fs from 'node:fs';
import path from 'node:path';
import zlib from 'node:zlib';
import { z } from 'zod';
import { decodeNode } from '@vantage/codec';
import type { CrsInfo, DimensionInfo, PointChunk, TypedArray } from '@vantage/las';
import {
  DATASET_ID_RE, LAYER_NAME_RE, Store, allocLayerColumn, encodeLayerNode, noDataFor,
  type DatasetMeta, type LayerAttribute, type LayerMeta, type LayerNodeRecord, type LayerType, type NodeRecord,
} from '@vantage/store';
import { defineNode } from '../registry.ts';
import type { NodeIO, PointPackage, StreamInfo, Vec3 } from '../types.ts';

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

/** The dataset selection a stream comes from, when it comes from readers.dataset in this process. */
export function datasetSelectionOf(info: StreamInfo): DatasetSelection | undefined {
  return SELECTIONS.get(info.source);
}

const versionOf = (meta: DatasetMeta): string => meta.dir.slice(meta.dir.indexOf('@') + 1);

/** Order-sensitive 32-bit hash (FNV-1a style over the 32-bit words) of X/Y of points [from, to). */
export function hashXY(h: number, X: Int32Array, Y: Int32Array, from: number, to: number): number {
  for (let i = from; i < to; i++) {
    h = Math.imul(h ^ X[i], 0x01000193);
    h = Math.imul(h ^ Y[i], 0x01000193);
  }
  return h >>> 0;
}
const HASH_SEED = 0x811c9dc5;

function decodeStored(buf: Buffer): PointChunk {
  return decodeNode(new Uint8Array(zlib.brotliDecompressSync(buf)));
}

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
 * are not decoded). `read` reads a node's stored payload.
 */
export function planDatasetRead(
  meta: DatasetMeta, nodes: NodeRecord[], opts: { bbox?: [number, number, number, number]; maxLevel?: number },
  read: (n: NodeRecord) => Buffer,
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
    const c = decodeStored(read(n));
    const mask = bboxMask(c, meta, b);
    let k = 0;
    for (let i = 0; i < mask.length; i++) k += mask[i];
    if (!k) continue;
    out.push(k === n.numPoints ? { record: n, count: k } : { record: n, count: k, mask });
    total += k;
  }
  return { nodes: out, pointCount: total };
}

/** Copies of points [from, to) of a chunk (typed-array copies: packages never share buffers). */
function sliceChunk(c: PointChunk, from: number, to: number): PointChunk {
  const attributes: Record<string, TypedArray> = {};
  for (const [k, a] of Object.entries(c.attributes)) attributes[k] = a.slice(from, to) as TypedArray;
  return { count: to - from, X: c.X.slice(from, to), Y: c.Y.slice(from, to), Z: c.Z.slice(from, to), attributes };
}

function selectMask(c: PointChunk, mask: Uint8Array, count: number): PointChunk {
  const idx = new Uint32Array(count);
  for (let i = 0, j = 0; i < mask.length; i++) if (mask[i]) idx[j++] = i;
  const pick = <T extends TypedArray>(a: T): T => {
    const r = new (a.constructor as new (n: number) => T)(count);
    for (let j = 0; j < count; j++) r[j] = a[idx[j]];
    return r;
  };
  const attributes: Record<string, TypedArray> = {};
  for (const [k, a] of Object.entries(c.attributes)) attributes[k] = pick(a);
  return { count, X: pick(c.X), Y: pick(c.Y), Z: pick(c.Z), attributes };
}

function concatChunks(parts: PointChunk[], n: number): PointChunk {
  if (parts.length === 1) return parts[0];
  const first = parts[0];
  const cat = <T extends TypedArray>(get: (c: PointChunk) => T): T => {
    const r = new ((get(first) as TypedArray).constructor as new (n: number) => T)(n);
    let at = 0;
    for (const p of parts) { const a = get(p); (r as unknown as { set(a: T, at: number): void }).set(a, at); at += a.length; }
    return r;
  };
  const attributes: Record<string, TypedArray> = {};
  for (const k of Object.keys(first.attributes)) attributes[k] = cat((c) => c.attributes[k]);
  return { count: n, X: cat((c) => c.X), Y: cat((c) => c.Y), Z: cat((c) => c.Z), attributes };
}

const BboxSchema = z.tuple([z.number(), z.number(), z.number(), z.number()])
  .refine((b) => b.every(Number.isFinite) && b[0] <= b[2] && b[1] <= b[3], 'bbox is [minx, miny, maxx, maxy] with min <= max, in the dataset\'s coordinates');

export const datasetReader = defineNode({
  type: 'readers.dataset',
  kind: 'reader',
  description:
    'Reads the points of a stored dataset node by node (catalog order: level, then key; points in stored order), optionally ' +
    'only the nodes meeting a bbox and only the points inside it, down to maxLevel. The point count is exact (nodes the bbox ' +
    'cuts are counted when the plan opens). Each point\'s stream index maps back to (node, index in node), so ' +
    'writers.attributes can store results as a layer of the dataset.',
  options: z.object({
    store: z.string({ error: 'store is required: the store folder (e.g. --set read.store=/data/store)' }).min(1, 'store must name a store folder').describe('store folder (holds catalog.sqlite)'),
    dataset: z.string({ error: 'dataset is required: the id of a dataset in the store' })
      .regex(DATASET_ID_RE, 'a dataset id is lowercase letters, digits and "-", at most 64 characters').describe('dataset id'),
    bbox: BboxSchema.optional().describe('[minx, miny, maxx, maxy] in the dataset\'s coordinates: read only the points inside (edges included)'),
    maxLevel: z.number().int().min(0).max(30).optional().describe('read only nodes down to this octree level (0 = root)'),
  }).strict(),
  inputs: {},
  outputs: { out: 'points' },
  requires: [],
  produces: ['X', 'Y', 'Z'],
  create(o) {
    let sel: DatasetSelection;
    let reader: ReturnType<Store['openNodeReader']> | null = null;
    const close = (): void => { reader?.close(); reader = null; };
    return {
      open() {
        const root = path.resolve(o.store);
        const store = Store.open(root, { create: false });
        try {
          const meta = store.getDataset(o.dataset);
          if (!meta) {
            const ids = store.listDatasets().map((d) => d.id);
            throw new Error(`readers.dataset: no dataset "${o.dataset}" in store ${root} (${ids.length ? `datasets: ${ids.join(', ')}` : 'the store is empty'})`);
          }
          // One descriptor for the whole run: the reads stay on this version even if the dataset is re-ingested.
          reader = store.openNodeReader(meta);
          const planned = planDatasetRead(meta, store.nodes(meta.id), { bbox: o.bbox, maxLevel: o.maxLevel }, (n) => reader!.read(n));
          if (!planned.pointCount) {
            const what = o.bbox ? `bbox [${o.bbox.join(', ')}]` : `maxLevel ${o.maxLevel}`;
            throw new Error(`readers.dataset: ${what} selects no points of dataset "${meta.id}" (its bounds are x ${meta.min[0]}..${meta.max[0]}, y ${meta.min[1]}..${meta.max[1]})`);
          }
          sel = { storeRoot: fs.realpathSync(root), meta, version: versionOf(meta), bbox: o.bbox, maxLevel: o.maxLevel, ...planned };
        } catch (e) {
          close();
          throw e;
        } finally {
          store.close();
        }
        const min: Vec3 = [Infinity, Infinity, Infinity], max: Vec3 = [-Infinity, -Infinity, -Infinity];
        for (const n of sel.nodes) for (let a = 0; a < 3; a++) { min[a] = Math.min(min[a], n.record.min[a]); max[a] = Math.max(max[a], n.record.max[a]); }
        if (o.bbox) {
          min[0] = Math.max(min[0], o.bbox[0]); min[1] = Math.max(min[1], o.bbox[1]);
          max[0] = Math.min(max[0], o.bbox[2]); max[1] = Math.min(max[1], o.bbox[3]);
        }
        const m = sel.meta;
        const source = { kind: 'dataset' as const, id: m.id, version: sel.version };
        SELECTIONS.set(source, sel);
        const info: StreamInfo = {
          pointCount: sel.pointCount, scale: m.scale, offset: m.offset, min, max,
          dimensions: m.dimensions.map(({ min: _a, max: _b, ...d }) => d as DimensionInfo),
          pointFormat: m.pointFormat, crs: m.crs as CrsInfo, source,
        };
        return { out: info };
      },
      async run(io) {
        try {
          const max = io.maxPackagePoints;
          let parts: PointChunk[] = [], n = 0, seq = 0, start = 0;
          const flush = async (): Promise<void> => {
            if (!n) return;
            const c = concatChunks(parts, n);
            const pkg: PointPackage = { ...c, seq: seq++, start };
            parts = []; start += n; n = 0;
            await io.emit(pkg);
            io.report('reading', start / sel.pointCount);
          };
          for (const node of sel.nodes) {
            await io.checkpoint();
            let c = decodeStored(reader!.read(node.record));
            if (c.count !== node.record.numPoints) throw new Error(`node ${node.record.key} of dataset "${sel.meta.id}" holds ${c.count} points, the catalog says ${node.record.numPoints}`);
            if (node.mask) c = selectMask(c, node.mask, node.count);
            node.check = hashXY(HASH_SEED, c.X, c.Y, 0, c.count);
            // Small nodes share packages; big ones are split.
            for (let off = 0; off < c.count;) {
              const take = Math.min(max - n, c.count - off);
              parts.push(off === 0 && take === c.count ? c : sliceChunk(c, off, off + take));
              n += take; off += take;
              if (n === max) await flush();
            }
          }
          await flush();
          if (start !== sel.pointCount) throw new Error(`read ${start} points, planned ${sel.pointCount}`);
          io.result({ dataset: sel.meta.id, version: sel.version, nodes: sel.nodes.length, points: start });
        } finally {
          close();
        }
      },
      async abort() {
        close();
      },
    };
  },
});

const INT64 = new Set(['u64', 'i64']);

interface ColumnSpec { name: string; type: LayerType; noData: number; description?: string }

export const attributesWriter = defineNode({
  type: 'writers.attributes',
  kind: 'writer',
  description:
    'Stores attributes of the points as a layer of the dataset they were read from (readers.dataset, through filters that ' +
    'keep point order and count): per node one column per attribute, values at the points\' places in the node, no-data ' +
    'for points that were not read. The layer appears atomically when the run succeeded and replaces a layer of the same ' +
    'name; a failed or stopped run leaves nothing.',
  options: z.object({
    store: z.string({ error: 'store is required: the store folder of the dataset' }).min(1, 'store must name a store folder').describe('store folder (the one readers.dataset reads)'),
    layer: z.string({ error: 'layer is required: the name of the layer to write' })
      .regex(LAYER_NAME_RE, 'a layer name is a lowercase letter followed by up to 63 lowercase letters, digits, "_" or "-"').describe('layer name'),
    attributes: z.array(z.string().min(1)).min(1, 'attributes needs at least one name (or leave it out)').optional()
      .describe('attributes to store (default: every attribute of the input that the dataset does not have)'),
    provenance: z.record(z.string(), z.unknown()).optional().describe('what made the layer (plan, process, inputs), stored with it'),
    runId: z.string().min(1).max(200).optional().describe('job / run id stored with the layer (default: the engine run id)'),
  }).strict(),
  inputs: { in: 'points' },
  outputs: {},
  requires: [],
  produces: [],
  create(o) {
    let info: StreamInfo;
    let sel: DatasetSelection;
    let cols: ColumnSpec[] = [];
    let store: Store | null = null;
    let work: { version: string; workDir: string } | null = null;
    let fd: number | null = null;
    let pending: { meta: LayerMeta; nodes: LayerNodeRecord[] } | null = null;
    const closeFd = (): void => { if (fd !== null) fs.closeSync(fd); fd = null; };
    const closeStore = (): void => { store?.close(); store = null; };
    return {
      open(inputs) {
        info = inputs.in;
        const src = info.source;
        if (src.kind !== 'dataset') {
          throw new Error(`writers.attributes stores results against a stored dataset: its input must come from readers.dataset (through filters that keep point order and count), but it comes from ${src.kind === 'file' ? `the file ${src.path}` : `${src.from}, which makes new points`}`);
        }
        const s = SELECTIONS.get(src);
        if (!s) throw new Error(`writers.attributes: the input names dataset "${src.id}" but not the readers.dataset selection it was read with (a filter replaced the stream's source); pass the input's source on unchanged`);
        sel = s;
        const root = path.resolve(o.store);
        let real: string;
        try { real = fs.realpathSync(root); } catch { throw new Error(`writers.attributes: no store folder ${root}`); }
        if (real !== sel.storeRoot) throw new Error(`writers.attributes: the input comes from dataset "${sel.meta.id}" of store ${sel.storeRoot}, but this writer's store is ${root}`);
        if (info.pointCount !== sel.pointCount) {
          throw new Error(`writers.attributes: the input announces ${info.pointCount} points but readers.dataset reads ${sel.pointCount}: a filter between them drops or adds points (flag or classify instead of dropping)`);
        }
        const own = new Set(['X', 'Y', 'Z', ...sel.meta.dimensions.map((d) => d.name)]);
        const names = o.attributes ?? info.dimensions.map((d) => d.name).filter((n) => !own.has(n));
        if (!names.length) {
          throw new Error(`writers.attributes: nothing to store: the input carries only the dataset's own attributes (${info.dimensions.map((d) => d.name).join(', ')}); add a filter that computes attributes, or name the ones to store in "attributes"`);
        }
        if (new Set(names).size !== names.length) throw new Error('writers.attributes: attributes lists a name twice');
        cols = names.map((name) => {
          const d = info.dimensions.find((x) => x.name === name);
          if (!d) throw new Error(`writers.attributes: attribute "${name}" is not on the input (it carries ${info.dimensions.map((x) => x.name).join(', ')})`);
          if (INT64.has(d.type)) throw new Error(`writers.attributes: attribute "${name}" is ${d.type}; layers hold 8- to 32-bit integers and floats`);
          const type = d.type as LayerType;
          const noData = d.noData ?? noDataFor(type);
          return { name, type, noData, ...(d.description ? { description: d.description } : {}) };
        });
        store = Store.open(root, { create: false });
        const now = store.getDataset(sel.meta.id);
        if (!now || now.dir !== sel.meta.dir) {
          closeStore();
          throw new Error(`writers.attributes: dataset "${sel.meta.id}" changed since it was opened for reading`);
        }
        return {};
      },
      async run(io: NodeIO) {
        const st = store!;
        work = st.beginLayer(o.layer);
        const file = path.join(work.workDir, 'layer.bin');
        fd = fs.openSync(file, 'w');
        const records: LayerNodeRecord[] = [];
        const ranges = cols.map(() => ({ min: Infinity, max: -Infinity }));
        let bytes = 0;
        // The node being filled.
        let ni = -1, inNode = 0, hash = HASH_SEED;
        let dst: TypedArray[] = [];
        let where: Uint32Array | null = null; // index in node of each read point, for nodes the bbox cuts
        const startNode = (i: number): void => {
          ni = i; inNode = 0; hash = HASH_SEED;
          const node = sel.nodes[i];
          dst = cols.map((c) => {
            const a = allocLayerColumn(c.type, node.record.numPoints);
            if (node.mask) a.fill(c.noData);
            return a;
          });
          if (node.mask) {
            where = new Uint32Array(node.count);
            for (let k = 0, j = 0; k < node.mask.length; k++) if (node.mask[k]) where[j++] = k;
          } else where = null;
        };
        const finishNode = (): void => {
          const node = sel.nodes[ni];
          if (node.check === undefined || hash !== node.check) {
            throw new Error(`the points of node ${node.record.key} arrive in another order, with other X/Y or with points missing, compared with what readers.dataset read: a filter between them drops, adds, reorders or moves points (writers.attributes needs filters that keep point order and count; flag or classify instead of dropping)`);
          }
          const columns: Record<string, TypedArray> = {};
          cols.forEach((c, k) => {
            const a = dst[k] as Float64Array; // numeric view of any column type
            const r = ranges[k];
            const isNaN = Number.isNaN(c.noData);
            for (let j = 0; j < a.length; j++) {
              const v = a[j];
              if (v !== v || (!isNaN && v === c.noData)) continue;
              if (v < r.min) r.min = v;
              if (v > r.max) r.max = v;
            }
            columns[c.name] = dst[k];
          });
          const raw = encodeLayerNode(node.record.numPoints, columns);
          const br = zlib.brotliCompressSync(raw, { params: { [zlib.constants.BROTLI_PARAM_QUALITY]: 4, [zlib.constants.BROTLI_PARAM_SIZE_HINT]: raw.length } });
          fs.writeSync(fd!, br, 0, br.length, bytes);
          records.push({ key: node.record.key, numPoints: node.record.numPoints, byteOffset: bytes, byteSize: br.length });
          bytes += br.length;
        };
        let expected = 0;
        io.report('writing', 0);
        for await (const pkg of io.input()) {
          if (pkg.start !== expected) {
            throw new Error(`expected a package starting at point ${expected}, got one starting at ${pkg.start}: a filter between readers.dataset and this writer drops, adds or reorders points`);
          }
          const srcs = cols.map((c) => {
            const a = pkg.attributes[c.name];
            if (!a || a.length < pkg.count) throw new Error(`a package lacks attribute "${c.name}" that the input announced`);
            return a;
          });
          let i = 0;
          while (i < pkg.count) {
            if (ni < 0 || inNode === sel.nodes[ni].count) {
              if (ni + 1 >= sel.nodes.length) throw new Error(`the input carries more points than readers.dataset read (${sel.pointCount})`);
              startNode(ni + 1);
            }
            const node = sel.nodes[ni];
            const take = Math.min(node.count - inNode, pkg.count - i);
            hash = hashXY(hash, pkg.X, pkg.Y, i, i + take);
            cols.forEach((_, k) => {
              const s = srcs[k], d = dst[k];
              if (!where) (d as Float64Array).set((s as Float64Array).subarray(i, i + take), inNode);
              else for (let j = 0; j < take; j++) d[where[inNode + j]] = s[i + j] as number;
            });
            i += take; inNode += take;
            if (inNode === node.count) finishNode();
          }
          expected += pkg.count;
          io.report('writing', expected / sel.pointCount);
        }
        if (expected !== sel.pointCount) {
          throw new Error(`the input carried ${expected} points but readers.dataset read ${sel.pointCount}: a filter between them drops or adds points (flag or classify instead of dropping)`);
        }
        fs.fsyncSync(fd);
        closeFd();
        const attributes: LayerAttribute[] = cols.map((c, k) => ({
          name: c.name, type: c.type, noData: Number.isNaN(c.noData) ? 'NaN' as const : c.noData,
          min: ranges[k].min <= ranges[k].max ? ranges[k].min : null, max: ranges[k].min <= ranges[k].max ? ranges[k].max : null,
          ...(c.description ? { description: c.description } : {}),
        }));
        const meta: LayerMeta = {
          datasetId: sel.meta.id, name: o.layer, version: work.version, datasetDir: sel.meta.dir, attributes,
          pointCount: sel.pointCount, nodeCount: records.length, bytes,
          selection: { ...(sel.bbox ? { bbox: sel.bbox } : {}), ...(sel.maxLevel !== undefined ? { maxLevel: sel.maxLevel } : {}) },
          // What made the layer: the plan as it ran (every node's options), plus what the caller adds.
          provenance: { plan: io.run.plan, ...(o.provenance ?? {}) },
          runId: o.runId ?? io.run.id, createdAt: new Date().toISOString(),
        };
        pending = { meta, nodes: records };
        io.result({ layer: o.layer, dataset: sel.meta.id, datasetVersion: sel.version, layerVersion: work.version, nodes: records.length, points: expected, attributes: cols.map((c) => c.name), bytes });
      },
      async commit() {
        try {
          if (!pending || !work) throw new Error('writers.attributes: nothing to commit (the run did not finish)');
          store!.publishLayer(work.workDir, pending.meta, pending.nodes);
          work = null;
        } finally {
          closeStore();
        }
      },
      async abort() {
        closeFd();
        if (work) fs.rmSync(work.workDir, { recursive: true, force: true });
        work = null;
        pending = null;
        closeStore();
      },
    };
  },
});
