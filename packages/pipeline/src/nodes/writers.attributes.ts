/**
 * writers.attributes: results of a plan over readers.dataset stored as a layer of the dataset, every value at
 * the place of its point in its node (the selection of dataset-selection.ts maps stream order back).
 *
 * The parts, each a unit of its own: `inputSelection` and `layerColumns` check the plan when it opens;
 * `NodeFill` puts one node's values in place as the packages arrive and checks that its points came as they
 * were read; the store's `LayerFileWriter` writes the node payloads; `AttributesWriter` is the node instance
 * around them.
 */
import fs from 'node:fs';
import path from 'node:path';
import { z } from 'zod';
import type { TypedArray } from '@vantage/las';
import {
  LAYER_NAME_RE, LayerFileWriter, Store, allocLayerColumn, layerProductIn, noDataFor,
  type LayerAttribute, type LayerMeta, type LayerNodeRecord, type LayerProduct, type LayerType,
} from '@vantage/store';
import { defineNode } from '../registry.ts';
import type { NodeInstance, NodeIO, PointPackage, SideProduct, StreamInfo } from '../types.ts';
import { HASH_SEED, datasetSelectionOf, hashXY, type DatasetSelection, type SelectedNode } from './dataset-selection.ts';

const INT64 = new Set(['u64', 'i64']);

interface ColumnSpec { name: string; type: LayerType; noData: number; description?: string }

type AttributesOptions = z.output<typeof AttributesOptions>;

const AttributesOptions = z.object({
  store: z.string({ error: 'store is required: the store folder of the dataset' }).min(1, 'store must name a store folder').describe('store folder (the one readers.dataset reads)'),
  layer: z.string({ error: 'layer is required: the name of the layer to write' })
    .regex(LAYER_NAME_RE, 'a layer name is a lowercase letter followed by up to 63 lowercase letters, digits, "_" or "-"').describe('layer name'),
  attributes: z.array(z.string().min(1)).min(1, 'attributes needs at least one name (or leave it out)').optional()
    .describe('attributes to store (default: every attribute of the input that the dataset does not have, and those the plan rewrote, e.g. a new classification)'),
  provenance: z.record(z.string(), z.unknown()).optional().describe('what made the layer (plan, process, inputs), stored with it'),
  runId: z.string().min(1).max(200).optional().describe('job / run id stored with the layer (default: the engine run id)'),
}).strict();

/** The readers.dataset selection the input comes from, checked against this writer's store and the input's count. */
export function inputSelection(info: StreamInfo, storeOption: string): DatasetSelection {
  const src = info.source;
  if (src.kind !== 'dataset') {
    throw new Error(`writers.attributes stores results against a stored dataset: its input must come from readers.dataset (through filters that keep point order and count), but it comes from ${src.kind === 'file' ? `the file ${src.path}` : `${src.from}, which makes new points`}`);
  }
  const sel = datasetSelectionOf(info);
  if (!sel) throw new Error(`writers.attributes: the input names dataset "${src.id}" but not the readers.dataset selection it was read with (a filter replaced the stream's source); pass the input's source on unchanged`);
  const root = path.resolve(storeOption);
  let real: string;
  try { real = fs.realpathSync(root); } catch { throw new Error(`writers.attributes: no store folder ${root}`); }
  if (real !== sel.storeRoot) throw new Error(`writers.attributes: the input comes from dataset "${sel.meta.id}" of store ${sel.storeRoot}, but this writer's store is ${root}`);
  if (info.pointCount !== sel.pointCount) {
    throw new Error(`writers.attributes: the input announces ${info.pointCount} points but readers.dataset reads ${sel.pointCount}: a filter between them drops or adds points (flag or classify instead of dropping)`);
  }
  return sel;
}

/** The layer's columns: the named attributes, or every attribute of the input that the dataset does not have. */
export function layerColumns(info: StreamInfo, sel: DatasetSelection, attributes: string[] | undefined): ColumnSpec[] {
  const own = new Set(['X', 'Y', 'Z', ...sel.meta.dimensions.map((d) => d.name)]);
  // New attributes, and the dataset's own that the plan computed anew (a classifier's classification).
  const rewritten = new Set(info.rewritten ?? []);
  const names = attributes ?? info.dimensions.map((d) => d.name).filter((n) => !own.has(n) || rewritten.has(n));
  if (!names.length) {
    throw new Error(`writers.attributes: nothing to store: the input carries only the dataset's own attributes (${info.dimensions.map((d) => d.name).join(', ')}); add a filter that computes attributes, or name the ones to store in "attributes"`);
  }
  if (new Set(names).size !== names.length) throw new Error('writers.attributes: attributes lists a name twice');
  return names.map((name) => {
    const d = info.dimensions.find((x) => x.name === name);
    if (!d) throw new Error(`writers.attributes: attribute "${name}" is not on the input (it carries ${info.dimensions.map((x) => x.name).join(', ')})`);
    if (INT64.has(d.type)) throw new Error(`writers.attributes: attribute "${name}" is ${d.type}; layers hold 8- to 32-bit integers and floats`);
    const type = d.type as LayerType;
    const noData = d.noData ?? noDataFor(type);
    return { name, type, noData, ...(d.description ? { description: d.description } : {}) };
  });
}

/**
 * One node's layer columns, filled in stream order: values go to the places of the read points in the node
 * (no-data elsewhere, for nodes the bbox cuts), and an X/Y hash of the points as they arrive is kept to
 * compare with the reader's.
 */
export class NodeFill {
  /** One column per ColumnSpec, numPoints long. */
  readonly columns: TypedArray[];
  /** Points of the node filled so far. */
  filled = 0;
  private hash = HASH_SEED;
  /** Index in the node of each read point, for nodes the bbox cuts. */
  private readonly where: Uint32Array | null = null;

  constructor(readonly node: SelectedNode, private readonly cols: ColumnSpec[]) {
    this.columns = cols.map((c) => {
      const a = allocLayerColumn(c.type, node.record.numPoints);
      if (node.mask) a.fill(c.noData);
      return a;
    });
    if (node.mask) {
      this.where = new Uint32Array(node.count);
      for (let k = 0, j = 0; k < node.mask.length; k++) if (node.mask[k]) this.where[j++] = k;
    }
  }

  get full(): boolean {
    return this.filled === this.node.count;
  }

  /** Takes points [i, i + take) of a package (`srcs`: its columns, in ColumnSpec order); take <= what the node misses. */
  take(pkg: PointPackage, srcs: TypedArray[], i: number, take: number): void {
    this.hash = hashXY(this.hash, pkg.X, pkg.Y, i, i + take);
    const at = this.filled, where = this.where;
    this.cols.forEach((_, k) => {
      const s = srcs[k], d = this.columns[k];
      if (!where) (d as Float64Array).set((s as Float64Array).subarray(i, i + take), at);
      else for (let j = 0; j < take; j++) d[where[at + j]] = s[i + j] as number;
    });
    this.filled += take;
  }

  /** The full node's columns by name, once its points are known to have come as readers.dataset read them. */
  finish(): Record<string, TypedArray> {
    const node = this.node;
    if (node.check === undefined || this.hash !== node.check) {
      throw new Error(`the points of node ${node.record.key} arrive in another order, with other X/Y or with points missing, compared with what readers.dataset read: a filter between them drops, adds, reorders or moves points (writers.attributes needs filters that keep point order and count; flag or classify instead of dropping)`);
    }
    const out: Record<string, TypedArray> = {};
    this.cols.forEach((c, k) => { out[c.name] = this.columns[k]; });
    return out;
  }
}

/** Smallest and largest value of each column, no-data left out: the attribute ranges the layer records. */
class ColumnRanges {
  private readonly ranges: { min: number; max: number }[];

  constructor(private readonly cols: ColumnSpec[]) {
    this.ranges = cols.map(() => ({ min: Infinity, max: -Infinity }));
  }

  add(columns: TypedArray[]): void {
    this.cols.forEach((c, k) => {
      const a = columns[k] as Float64Array; // numeric view of any column type
      const r = this.ranges[k];
      const isNaN = Number.isNaN(c.noData);
      for (let j = 0; j < a.length; j++) {
        const v = a[j];
        if (v !== v || (!isNaN && v === c.noData)) continue;
        if (v < r.min) r.min = v;
        if (v > r.max) r.max = v;
      }
    });
  }

  attributes(): LayerAttribute[] {
    return this.cols.map((c, k) => {
      const r = this.ranges[k], some = r.min <= r.max;
      return {
        name: c.name, type: c.type, noData: Number.isNaN(c.noData) ? 'NaN' as const : c.noData,
        min: some ? r.min : null, max: some ? r.max : null,
        ...(c.description ? { description: c.description } : {}),
      };
    });
  }
}

/** A writers.attributes node: opens against the reader's selection, fills the layer, publishes it on commit. */
class AttributesWriter implements NodeInstance {
  private sel!: DatasetSelection;
  private cols: ColumnSpec[] = [];
  private store: Store | null = null;
  private work: { version: string; workDir: string } | null = null;
  private file: LayerFileWriter | null = null;
  private pending: { meta: LayerMeta; nodes: LayerNodeRecord[] } | null = null;
  private products: SideProduct[] = [];

  constructor(private readonly o: AttributesOptions) {}

  open(inputs: Record<string, StreamInfo>): Record<string, StreamInfo> {
    const info = inputs.in;
    this.sel = inputSelection(info, this.o.store);
    this.cols = layerColumns(info, this.sel, this.o.attributes);
    this.products = info.products ?? [];
    const store = (this.store = Store.open(path.resolve(this.o.store), { create: false }));
    const now = store.getDataset(this.sel.meta.id);
    if (!now || now.dir !== this.sel.meta.dir) {
      this.closeStore();
      throw new Error(`writers.attributes: dataset "${this.sel.meta.id}" changed since it was opened for reading`);
    }
    return {};
  }

  async run(io: NodeIO): Promise<void> {
    const { sel, cols, o } = this;
    const work = (this.work = this.store!.beginLayer(o.layer));
    const file = (this.file = new LayerFileWriter(work.workDir));
    const ranges = new ColumnRanges(cols);
    let ni = -1, node: NodeFill | null = null;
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
      for (let i = 0; i < pkg.count;) {
        if (!node || node.full) {
          if (ni + 1 >= sel.nodes.length) throw new Error(`the input carries more points than readers.dataset read (${sel.pointCount})`);
          node = new NodeFill(sel.nodes[++ni], cols);
        }
        const take = Math.min(node.node.count - node.filled, pkg.count - i);
        node.take(pkg, srcs, i, take);
        i += take;
        if (node.full) {
          const columns = node.finish();
          ranges.add(node.columns);
          file.append(node.node.record, columns);
        }
      }
      expected += pkg.count;
      io.report('writing', expected / sel.pointCount);
    }
    if (expected !== sel.pointCount) {
      throw new Error(`the input carried ${expected} points but readers.dataset read ${sel.pointCount}: a filter between them drops or adds points (flag or classify instead of dropping)`);
    }
    file.finish();
    // Side products of the stream (e.g. change regions) go into the layer folder, published with it.
    const products: LayerProduct[] = [];
    for (const p of this.products) {
      const product = { name: p.name, file: `${p.name}${p.extension}`, mediaType: p.mediaType };
      fs.writeFileSync(layerProductIn(work.workDir, product.file), await p.content);
      products.push(product);
    }
    const meta: LayerMeta = {
      datasetId: sel.meta.id, name: o.layer, version: work.version, datasetDir: sel.meta.dir, attributes: ranges.attributes(),
      pointCount: sel.pointCount, nodeCount: file.records.length, bytes: file.bytes,
      selection: { ...(sel.bbox ? { bbox: sel.bbox } : {}), ...(sel.maxLevel !== undefined ? { maxLevel: sel.maxLevel } : {}) },
      // What made the layer: the plan as it ran (every node's options), plus what the caller adds.
      provenance: { plan: io.run.plan, ...(o.provenance ?? {}) },
      runId: o.runId ?? io.run.id, createdAt: new Date().toISOString(),
      ...(products.length ? { products } : {}),
    };
    this.pending = { meta, nodes: file.records };
    io.result({ layer: o.layer, dataset: sel.meta.id, datasetVersion: sel.version, layerVersion: work.version, nodes: file.records.length, points: expected, attributes: cols.map((c) => c.name), bytes: file.bytes });
  }

  async commit(): Promise<void> {
    try {
      if (!this.pending || !this.work) throw new Error('writers.attributes: nothing to commit (the run did not finish)');
      await this.store!.publishLayer(this.work.workDir, this.pending.meta, this.pending.nodes);
      this.work = null;
    } finally {
      this.closeStore();
    }
  }

  async abort(): Promise<void> {
    this.file?.close();
    if (this.work) fs.rmSync(this.work.workDir, { recursive: true, force: true });
    this.work = null;
    this.pending = null;
    this.closeStore();
  }

  private closeStore(): void {
    this.store?.close();
    this.store = null;
  }
}

export const attributesWriter = defineNode({
  type: 'writers.attributes',
  // A plan written for datasets runs on files: settings of writers.las's options switch the node (applySettings).
  twin: 'writers.las',
  kind: 'writer',
  description:
    'Stores attributes of the points as a layer of the dataset they were read from (readers.dataset, through filters that ' +
    'keep point order and count): per node one column per attribute, values at the points\' places in the node, no-data ' +
    'for points that were not read. Side products of the stream (e.g. change regions) are stored in the layer folder as ' +
    '<name><extension> (regions.geojson). The layer appears atomically when the run succeeded and replaces a layer of the same ' +
    'name; a failed or stopped run leaves nothing.',
  options: AttributesOptions,
  inputs: { in: 'points' },
  outputs: {},
  requires: [],
  produces: [],
  store: { option: 'store', access: 'edit' },
  create: (o) => new AttributesWriter(o),
});
