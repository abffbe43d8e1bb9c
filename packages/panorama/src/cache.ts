/**
 * Decoded nodes in memory, bounded by bytes (least recently used first out), shared by every render.
 *
 * A node's positions are Float32 xyz relative to the centre of the node's box, with the centre in float64:
 * float32 keeps about 7 digits, so offsets within a node's box (at most a few hundred metres for a root, a
 * few metres for the leaves that are drawn near the viewer) keep sub-millimetre precision, where offsets from
 * the dataset's origin would lose it for the far corners of a large dataset. The rasterizer takes the centre
 * as the batch's float64 origin.
 *
 * Every array lives in a SharedArrayBuffer: the raster workers read positions and colours in place (a
 * SharedArrayBuffer posted to a worker is shared, not copied), and colouring could move there without a
 * change of layout. The columns kept are those the styles read (packed rgb, intensity, classification,
 * returns), decoded with the positions on first use; other dimensions and layer columns are added when a
 * style asks for them. Colours are cached per (node, style key), counted in the same budget.
 *
 * Reads, brotli decompression and decoding run in the worker threads (decode.ts, through `NodeLoader`); loads
 * of the same node (or column) at the same time share one promise.
 */
import type { DatasetSource } from '@vantage/export/source';
import type { DatasetMeta, LayerMeta, LayerNodeRecord, NodeRecord } from '@vantage/store';
import type { Column, LayerLoadResult, LayerLoadTask, NodeLoadResult, NodeLoadTask } from './decode.ts';
import { cellBoxes, codeCounts } from './levels.ts';

export type { Column };

/** Dimensions every node is decoded with (what the rgb, elevation, intensity, classification and returns styles read). */
export const BASE_DIMENSIONS = ['rgb', 'intensity', 'classification', 'returnNumber', 'numberOfReturns'] as const;

export interface NodeData {
  /** Cache key: dataset version folder + node key. */
  readonly key: string;
  readonly count: number;
  /** Real coordinates of the node box's centre (the dataset's CRS). */
  readonly centre: [number, number, number];
  /** xyz Float32 relative to `centre`. */
  readonly positions: Float32Array;
  /** Per point: which child's and grandchild's box holds it (levels.ts); null for a leaf. */
  readonly codes: Uint8Array | null;
  /** Points per code (levels.ts codeCounts). */
  readonly codeCounts: Uint32Array | null;
  /**
   * 'rgb' (Uint8 × 3, already shifted to 8 bits), dimensions by name, layer columns as
   * '<layer>.<attr>@<layer version>' (a layer changes without a new dataset version).
   */
  readonly columns: Map<string, Column>;
  readonly colours: Map<string, Uint32Array>;
  /** Positions placed in another CRS's frame (frame.ts), by placement key. */
  readonly placed: Map<string, { centre: [number, number, number]; positions: Float32Array }>;
  bytes: number;
}

/** What reads and decodes payloads (the raster workers: workers.ts). */
export interface NodeLoader {
  node(t: NodeLoadTask): Promise<NodeLoadResult>;
  layer(t: LayerLoadTask): Promise<LayerLoadResult>;
}

/** One dataset version opened for reading (renderer-owned). */
export interface DatasetHandle {
  meta: DatasetMeta;
  /** Open for point() (version-stable reads on the main thread); its `files` name what the workers read. */
  source: DatasetSource;
  nodes: Map<string, NodeRecord>;
  /** 16-bit colours are shifted to 8 (the viewer's rule: when the dimension's max is over 255). */
  rgbShift: number;
  /** Layer versions by name (of the layers opened with the source). */
  layerVersions: Map<string, string>;
  /** The layers' files and node records, by name. */
  layerFiles: Map<string, { meta: LayerMeta; file: string; records: Map<string, LayerNodeRecord> }>;
}

/** The key a column is kept under (see NodeData.columns), or undefined when the dataset has no such column. */
export function columnId(h: DatasetHandle, name: string): string | undefined {
  if (name === 'rgb') return h.meta.dimensions.some((d) => d.name === 'red') ? 'rgb' : undefined;
  if (h.meta.dimensions.some((d) => d.name === name)) return name;
  const dot = name.indexOf('.');
  if (dot < 0) return undefined;
  const v = h.layerVersions.get(name.slice(0, dot));
  return v === undefined ? undefined : `${name}@${v}`;
}

const columnBytes = (m: Map<string, { byteLength: number }>): number => {
  let s = 0;
  for (const c of m.values()) s += c.byteLength;
  return s;
};

export class NodeCache {
  private entries = new Map<string, NodeData>(); // insertion order = least recently used first
  private inflight = new Map<string, Promise<unknown>>();
  private pins = new Map<string, number>();
  /** Bytes held now. */
  bytes = 0;
  /** Nodes read from disk so far (for stats and tests). */
  loads = 0;

  constructor(readonly maxBytes: number, private readonly loader: NodeLoader) {}

  get size(): number { return this.entries.size; }
  has(h: DatasetHandle, rec: NodeRecord): boolean { return this.entries.has(`${h.meta.dir}/${rec.key}`); }

  /**
   * The node with at least `columns` (ids of columnId; 'rgb' and the base dimensions always). `loaded` tells
   * whether its payload was read for this call.
   */
  async node(h: DatasetHandle, rec: NodeRecord, columns: readonly string[] = []): Promise<{ data: NodeData; loaded: boolean }> {
    const key = `${h.meta.dir}/${rec.key}`;
    let data = this.entries.get(key);
    let loaded = false;
    if (!data) {
      data = await this.once(key, async () => {
        const d = await this.decode(h, rec, key);
        this.entries.set(key, d);
        this.bytes += d.bytes;
        this.loads++;
        return d;
      });
      loaded = true;
    } else {
      this.entries.delete(key); // touch: most recently used
      this.entries.set(key, data);
    }
    const missing = columns.filter((c) => !data!.columns.has(c));
    if (missing.length) await Promise.all(missing.map((c) => this.once(`${key}#${c}`, () => this.addColumn(h, rec, data!, c))));
    return { data, loaded };
  }

  /** The colours of a node for a style key, made by `make` on first use. */
  colours(data: NodeData, styleKey: string, make: () => Uint32Array): Uint32Array {
    let c = data.colours.get(styleKey);
    if (!c) {
      c = make();
      data.colours.set(styleKey, c);
      this.grow(data, c.byteLength);
    }
    return c;
  }

  /** The node's positions in another frame (a dataset drawn in another CRS), made by `make` on first use. */
  placedPositions(data: NodeData, key: string, make: () => { centre: [number, number, number]; positions: Float32Array }): { centre: [number, number, number]; positions: Float32Array } {
    let c = data.placed.get(key);
    if (!c) {
      c = make();
      data.placed.set(key, c);
      this.grow(data, c.positions.byteLength);
    }
    return c;
  }

  /** Nodes a render in progress uses are not evicted until unpinned. */
  pin(keys: Iterable<string>): void { for (const k of keys) this.pins.set(k, (this.pins.get(k) ?? 0) + 1); }
  unpin(keys: Iterable<string>): void {
    for (const k of keys) {
      const n = (this.pins.get(k) ?? 1) - 1;
      if (n > 0) this.pins.set(k, n); else this.pins.delete(k);
    }
    this.evict();
  }

  /** Drops least recently used nodes (not pinned) until the budget holds. */
  evict(): void {
    if (this.bytes <= this.maxBytes) return;
    for (const [k, d] of this.entries) {
      if (this.bytes <= this.maxBytes) break;
      if (this.pins.has(k)) continue;
      this.entries.delete(k);
      this.bytes -= d.bytes;
    }
  }

  clear(): void { this.entries.clear(); this.bytes = 0; }

  private grow(data: NodeData, n: number): void {
    data.bytes += n;
    if (this.entries.get(data.key) === data) this.bytes += n;
  }

  private once<T>(key: string, fn: () => Promise<T>): Promise<T> {
    let p = this.inflight.get(key) as Promise<T> | undefined;
    if (!p) {
      p = fn().finally(() => this.inflight.delete(key));
      this.inflight.set(key, p);
    }
    return p;
  }

  private nodeTask(h: DatasetHandle, rec: NodeRecord, dimensions: string[], positions: boolean): NodeLoadTask {
    return {
      kind: 'node', file: h.source.files.nodesFile, byteOffset: rec.byteOffset, byteSize: rec.byteSize, numPoints: rec.numPoints,
      scale: h.meta.scale, offset: h.meta.offset, centre: [0, 1, 2].map((k) => (rec.min[k] + rec.max[k]) / 2) as [number, number, number],
      dimensions, rgbShift: h.rgbShift, positions, what: `node ${rec.key} of dataset ${h.meta.id}`,
      cells: positions ? cellBoxes(h.nodes, rec) : undefined,
    };
  }

  private async decode(h: DatasetHandle, rec: NodeRecord, key: string): Promise<NodeData> {
    const has = new Set(h.meta.dimensions.map((d) => d.name));
    const dims = BASE_DIMENSIONS.filter((d) => has.has(d === 'rgb' ? 'red' : d));
    const t = this.nodeTask(h, rec, dims, true);
    const r = await this.loader.node(t);
    const columns = new Map(Object.entries(r.columns));
    const d: NodeData = { key, count: r.count, centre: t.centre, positions: r.positions!, codes: r.codes ?? null, codeCounts: r.codes ? codeCounts(r.codes) : null, columns, colours: new Map(), placed: new Map(), bytes: 0 };
    d.bytes = d.positions.byteLength + (d.codes?.byteLength ?? 0) + columnBytes(columns);
    return d;
  }

  private async addColumn(h: DatasetHandle, rec: NodeRecord, data: NodeData, id: string): Promise<void> {
    if (data.columns.has(id)) return;
    const at = id.indexOf('@');
    let col: Column | undefined;
    if (at < 0) col = (await this.loader.node(this.nodeTask(h, rec, [id], false))).columns[id];
    else {
      const name = id.slice(0, at), dot = name.indexOf('.');
      const layer = h.layerFiles.get(name.slice(0, dot));
      const a = layer?.meta.attributes.find((x) => x.name === name.slice(dot + 1));
      if (!layer || !a) throw new Error(`dataset ${h.meta.id} has no layer attribute ${name}`);
      const r = layer.records.get(rec.key);
      col = (await this.loader.layer({
        kind: 'layer', file: layer.file, byteOffset: r?.byteOffset ?? 0, byteSize: r?.byteSize ?? 0, numPoints: rec.numPoints,
        attribute: a.name, type: a.type, noData: a.noData, what: `layer ${layer.meta.name} node ${rec.key} of dataset ${h.meta.id}`,
      })).column;
    }
    if (!col) throw new Error(`node ${rec.key} of dataset ${h.meta.id} has no ${id} column`);
    if (data.columns.has(id)) return;
    data.columns.set(id, col);
    this.grow(data, col.byteLength);
  }
}
