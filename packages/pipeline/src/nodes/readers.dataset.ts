/**
 * readers.dataset: the points of a stored dataset node by node, in the stream order that
 * dataset-selection.ts defines (so that writers.attributes can store results back against the nodes).
 */
import fs from 'node:fs';
import path from 'node:path';
import { z } from 'zod';
import type { CrsInfo, DimensionInfo, PointChunk, TypedArray } from '@vantage/las';
import { DATASET_ID_RE, Store } from '@vantage/store';
import { defineNode } from '../registry.ts';
import type { PointPackage, StreamInfo, Vec3 } from '../types.ts';
import { HASH_SEED, hashXY, planDatasetRead, recordSelection, versionOf, type DatasetSelection } from './dataset-selection.ts';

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

type NodeReader = ReturnType<Store['openNodeReader']>;

/**
 * Plans the read these options make (exact: nodes the bbox cuts are decoded to count their points inside it)
 * and returns it with the node reader it was planned with, still open: one descriptor for the whole run, so
 * the reads stay on this version even if the dataset is re-ingested meanwhile.
 */
function openSelection(o: { store: string; dataset: string; bbox?: [number, number, number, number]; maxLevel?: number }): { sel: DatasetSelection; reader: NodeReader } {
  const root = path.resolve(o.store);
  const store = Store.open(root, { create: false });
  let reader: NodeReader | null = null;
  try {
    const meta = store.getDataset(o.dataset);
    if (!meta) {
      const ids = store.listDatasets().map((d) => d.id);
      throw new Error(`readers.dataset: no dataset "${o.dataset}" in store ${root} (${ids.length ? `datasets: ${ids.join(', ')}` : 'the store is empty'})`);
    }
    const r = (reader = store.openNodeReader(meta));
    const planned = planDatasetRead(meta, store.nodes(meta.id), { bbox: o.bbox, maxLevel: o.maxLevel }, (n) => r.points(n));
    if (!planned.pointCount) {
      const what = o.bbox ? `bbox [${o.bbox.join(', ')}]` : `maxLevel ${o.maxLevel}`;
      throw new Error(`readers.dataset: ${what} selects no points of dataset "${meta.id}" (its bounds are x ${meta.min[0]}..${meta.max[0]}, y ${meta.min[1]}..${meta.max[1]})`);
    }
    const sel = { storeRoot: fs.realpathSync(root), meta, version: versionOf(meta), bbox: o.bbox, maxLevel: o.maxLevel, ...planned };
    return { sel, reader: r };
  } catch (e) {
    reader?.close();
    throw e;
  } finally {
    store.close();
  }
}

export const datasetReader = defineNode({
  type: 'readers.dataset',
  // A plan written for datasets runs on files: settings of readers.las's options switch the node (applySettings).
  twin: 'readers.las',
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
  store: { option: 'store', access: 'view', datasetOption: 'dataset' },
  estimatePoints(o) {
    const { sel, reader } = openSelection(o);
    reader.close();
    return sel.pointCount;
  },
  create(o) {
    let sel: DatasetSelection;
    let reader: NodeReader | null = null;
    const close = (): void => { reader?.close(); reader = null; };
    return {
      open() {
        ({ sel, reader } = openSelection(o));
        const min: Vec3 = [Infinity, Infinity, Infinity], max: Vec3 = [-Infinity, -Infinity, -Infinity];
        for (const n of sel.nodes) for (let a = 0; a < 3; a++) { min[a] = Math.min(min[a], n.record.min[a]); max[a] = Math.max(max[a], n.record.max[a]); }
        if (o.bbox) {
          min[0] = Math.max(min[0], o.bbox[0]); min[1] = Math.max(min[1], o.bbox[1]);
          max[0] = Math.min(max[0], o.bbox[2]); max[1] = Math.min(max[1], o.bbox[3]);
        }
        const m = sel.meta;
        const source = { kind: 'dataset' as const, id: m.id, version: sel.version };
        recordSelection(source, sel);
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
            let c = reader!.points(node.record);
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
