/**
 * writers.attributes: results of a plan over readers.dataset stored as a layer of the dataset, every value at
 * the place of its point in its node (the selection of dataset-selection.ts maps stream order back).
 */
import fs from 'node:fs';
import path from 'node:path';
import zlib from 'node:zlib';
import { z } from 'zod';
import type { TypedArray } from '@vantage/las';
import {
  LAYER_NAME_RE, Store, allocLayerColumn, encodeLayerNode, noDataFor,
  type LayerAttribute, type LayerMeta, type LayerNodeRecord, type LayerType,
} from '@vantage/store';
import { defineNode } from '../registry.ts';
import type { NodeIO, StreamInfo } from '../types.ts';
import { HASH_SEED, datasetSelectionOf, hashXY, type DatasetSelection } from './dataset-selection.ts';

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
        const s = datasetSelectionOf(info);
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
