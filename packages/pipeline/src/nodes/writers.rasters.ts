/**
 * writers.rasters: the context rasters of a stored dataset (@vantage/rasters: DTM, DSM, orthophoto) from the
 * points of its input, stored beside the dataset. The input comes from readers.dataset (through filters or
 * not); ground points are class 2 of the stream's classification, or of the classification column of a layer
 * of the dataset ('layer:<name>'; 'auto': the classifier's "classes" layer when the dataset has it), whose
 * values are matched to the points through the reader's selection (stream order = node order). The products
 * are encoded while the run lasts and published on commit, all at once; a failed or stopped run leaves the
 * stored rasters as they were. On a store with a storage backend (cluster mode) the commit uploads them into
 * the shared storage and replaces the shared index (@vantage/rasters stored.ts): every replica serves them.
 */
import fs from 'node:fs';
import path from 'node:path';
import { z } from 'zod';
import {
  PRODUCTS, RasterAccumulator, planRasters, prepareRasters, publishRastersAsync, resolveGround, resolveProducts,
  type PreparedRasters, type ProductName, type ResolvedGround,
} from '@vantage/rasters';
import { Store } from '@vantage/store';
import { defineNode } from '../registry.ts';
import type { NodeInstance, NodeIO, StreamInfo } from '../types.ts';
import { datasetSelectionOf, type DatasetSelection } from './dataset-selection.ts';

const RastersOptions = z.object({
  store: z.string({ error: 'store is required: the store folder of the dataset' }).min(1, 'store must name a store folder').describe('store folder (the one readers.dataset reads)'),
  products: z.union([z.literal('auto'), z.array(z.enum(PRODUCTS as [ProductName, ...ProductName[]])).min(1, 'products needs at least one of dtm, dsm, ortho')]).default('auto')
    .describe('products to build: "auto" (dtm, dsm, and ortho when the points have RGB) or a list of "dtm", "dsm", "ortho"'),
  resolution: z.number().positive('resolution must be positive').finite().optional()
    .describe('cell size in the dataset\'s units (default: twice the point spacing, rounded to 1, 2 or 5 × 10^k)'),
  ground: z.string().regex(/^(auto|class2|layer:[a-z][a-z0-9_-]{0,63})$/, 'ground is "auto", "class2" or "layer:<name>"').default('auto')
    .describe('ground points of the DTM: "auto" (the "classes" layer of the classifier when the dataset has it, else class 2), "class2", or "layer:<name>" (that layer\'s classification column)'),
}).strict();
type RastersOptions = z.output<typeof RastersOptions>;

/** The readers.dataset selection the input comes from, checked against this writer's store. */
function inputSelection(info: StreamInfo, storeOption: string): DatasetSelection {
  const sel = info.source.kind === 'dataset' ? datasetSelectionOf(info) : undefined;
  if (!sel) {
    const from = info.source.kind === 'file' ? `the file ${info.source.path}` : info.source.kind === 'derived' ? `${info.source.from}, which makes new points` : 'a dataset read elsewhere';
    throw new Error(`writers.rasters stores rasters beside a stored dataset: its input must come from readers.dataset, but it comes from ${from}`);
  }
  const root = path.resolve(storeOption);
  let real: string;
  try { real = fs.realpathSync(root); } catch { throw new Error(`writers.rasters: no store folder ${root}`); }
  if (real !== sel.storeRoot) throw new Error(`writers.rasters: the input comes from dataset "${sel.meta.id}" of store ${sel.storeRoot}, but this writer's store is ${root}`);
  return sel;
}

/** A layer's classification column in stream order: the selected nodes one after the other, masked like the reader. */
class LayerClasses {
  private node = 0;
  private at = 0;
  private column: ArrayLike<number> | null = null;

  constructor(private readonly store: Store, private readonly sel: DatasetSelection, private readonly layer: string) {}

  take(count: number): Uint8Array {
    const out = new Uint8Array(count);
    for (let i = 0; i < count;) {
      if (!this.column || this.at === this.column.length) this.next();
      const c = this.column!, take = Math.min(count - i, c.length - this.at);
      for (let k = 0; k < take; k++) out[i + k] = c[this.at + k];
      i += take; this.at += take;
    }
    return out;
  }

  private next(): void {
    const n = this.sel.nodes[this.node++];
    if (!n) throw new Error(`the input carries more points than readers.dataset read (${this.sel.pointCount})`);
    const got = this.store.layerNode(this.sel.meta.id, this.layer, n.record.key);
    const all = got?.attributes.classification as ArrayLike<number> | undefined;
    if (!all) throw new Error(`layer "${this.layer}" holds no classification for node ${n.record.key}`);
    if (!n.mask) this.column = all;
    else {
      const c = new Uint8Array(n.count);
      for (let k = 0, j = 0; k < n.mask.length; k++) if (n.mask[k]) c[j++] = all[k];
      this.column = c;
    }
    this.at = 0;
  }
}

class RastersWriter implements NodeInstance {
  private sel!: DatasetSelection;
  private products: ProductName[] = [];
  private ground!: ResolvedGround;
  private store: Store | null = null;
  private prepared: PreparedRasters | null = null;
  private info!: StreamInfo;

  constructor(private readonly o: RastersOptions) {}

  open(inputs: Record<string, StreamInfo>): Record<string, StreamInfo> {
    const info = (this.info = inputs.in);
    this.sel = inputSelection(info, this.o.store);
    const store = (this.store = Store.open(path.resolve(this.o.store), { create: false }));
    try {
      const meta = store.getDataset(this.sel.meta.id);
      if (!meta || meta.dir !== this.sel.meta.dir) throw new Error(`writers.rasters: dataset "${this.sel.meta.id}" changed since it was opened for reading`);
      // Clear errors before a point is read: a product the data cannot give, a ground source that is not there.
      this.products = resolveProducts({ id: meta.id, dimensions: info.dimensions, pointFormat: info.pointFormat }, this.o.products);
      this.ground = resolveGround(store, meta, this.o.ground as never);
      if (this.ground.layer && info.pointCount !== this.sel.pointCount) {
        throw new Error(`writers.rasters: ground from layer "${this.ground.layer}" needs the points as readers.dataset read them, but a filter between them drops or adds points (use ground "class2", or classify in the plan)`);
      }
      if (!this.ground.layer && !info.dimensions.some((d) => d.name === 'classification')) throw new Error('writers.rasters: the input has no classification: ground points cannot be told');
    } catch (e) {
      this.closeStore();
      throw e;
    }
    return {};
  }

  async run(io: NodeIO): Promise<void> {
    const { sel, info } = this;
    const store = this.store!;
    const grid = planRasters(sel.nodes.map((n) => n.record), sel.pointCount, info.min, info.max, this.o.resolution, sel.bbox);
    const acc = new RasterAccumulator(grid, new Set(this.products));
    const layer = this.ground.layer ? new LayerClasses(store, sel, this.ground.layer) : null;
    const t0 = performance.now();
    let seen = 0;
    io.report('rasterising', 0);
    for await (const pkg of io.input()) {
      if (layer && pkg.start !== seen) throw new Error(`expected a package starting at point ${seen}, got one starting at ${pkg.start}: a filter between readers.dataset and this writer reorders points`);
      const a = pkg.attributes as Record<string, ArrayLike<number> | undefined>;
      const classes = layer ? layer.take(pkg.count) : a.classification!;
      acc.add({ count: pkg.count, X: pkg.X, Y: pkg.Y, Z: pkg.Z, scale: info.scale, offset: info.offset, classes, red: a.red, green: a.green, blue: a.blue });
      seen += pkg.count;
      io.report('rasterising', seen / Math.max(1, info.pointCount));
    }
    const readMs = performance.now() - t0;
    io.report('filling and encoding', 1);
    this.prepared = prepareRasters(acc, { store, meta: sel.meta, products: this.products, ground: this.ground, readMs });
    const entries = this.prepared.entries;
    // Flat values: the CLI's summary prints them as they are (per-product build time: gap filling and encoding).
    io.result({
      dataset: sel.meta.id, ground: this.ground.ground, cells: `${grid.nx} × ${grid.ny} of ${grid.cell}`, points: acc.stats.points,
      products: entries.map((e) => e.name).join(', '), version: entries[0]?.version ?? '', readMs: Math.round(readMs),
      buildMs: entries.map((e) => `${e.name} ${e.buildMs}`).join(', '), bytes: entries.reduce((n, e) => n + e.bytes, 0),
    });
  }

  async commit(): Promise<void> {
    try {
      if (!this.prepared) throw new Error('writers.rasters: nothing to commit (the run did not finish)');
      await publishRastersAsync(this.store!, this.sel.meta, this.prepared.workDir, this.prepared.entries);
      this.prepared = null;
    } finally {
      this.closeStore();
    }
  }

  async abort(): Promise<void> {
    if (this.prepared) fs.rmSync(this.prepared.workDir, { recursive: true, force: true });
    this.prepared = null;
    this.closeStore();
  }

  private closeStore(): void {
    this.store?.close();
    this.store = null;
  }
}

export const rastersWriter = defineNode({
  type: 'writers.rasters',
  kind: 'writer',
  description:
    'Builds the context rasters of the dataset its input was read from (readers.dataset) and stores them beside it as GeoTIFFs: ' +
    'a DTM (mean height of the ground points per cell, gaps interpolated near the data), a DSM (highest point per cell) and an ' +
    'orthophoto (colour of the highest point). Ground: class 2, or a layer\'s classification ("auto": the classifier\'s "classes" ' +
    'layer when there is one). The products appear together when the run succeeded and replace the previous ones; a failed or ' +
    'stopped run leaves them as they were. Served as GeoTIFF, XYZ image tiles and Cesium terrain (GET /api/datasets/:id/rasters).',
  options: RastersOptions,
  inputs: { in: 'points' },
  outputs: {},
  requires: [],
  produces: [],
  store: { option: 'store', access: 'edit' },
  create: (o) => new RastersWriter(o),
});
