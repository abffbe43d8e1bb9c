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
 * Reads and brotli decompression run on libuv's thread pool (DatasetSource), off the main thread; loads of
 * the same node (or column) at the same time share one promise.
 */
import type { DatasetSource } from '@vantage/export/source';
import type { TypedArray } from '@vantage/las/types';
import type { DatasetMeta, NodeRecord } from '@vantage/store';

/** Dimensions every node is decoded with (what the rgb, elevation, intensity, classification and returns styles read). */
export const BASE_DIMENSIONS = ['red', 'green', 'blue', 'intensity', 'classification', 'returnNumber', 'numberOfReturns'] as const;

/** A column as the cache keeps it: small integers in their own type; 64-bit ones as Float64 (GPS time keeps its digits). */
export type Column = Exclude<TypedArray, BigInt64Array | BigUint64Array>;

export interface NodeData {
  /** Cache key: dataset version folder + node key. */
  readonly key: string;
  readonly count: number;
  /** Real coordinates of the node box's centre (the dataset's CRS). */
  readonly centre: [number, number, number];
  /** xyz Float32 relative to `centre`. */
  readonly positions: Float32Array;
  /**
   * 'rgb' (Uint8 × 3, already shifted to 8 bits), dimensions by name, layer columns as
   * '<layer>.<attr>@<layer version>' (a layer changes without a new dataset version).
   */
  readonly columns: Map<string, Column>;
  readonly colours: Map<string, Uint32Array>;
  bytes: number;
}

/** A typed array of the same type and values in a SharedArrayBuffer. */
export function shared<T extends Column>(src: T): T {
  const Ctor = src.constructor as { new (b: SharedArrayBuffer): T };
  const out = new Ctor(new SharedArrayBuffer(src.byteLength));
  (out as unknown as { set(a: ArrayLike<number>): void }).set(src as ArrayLike<number>);
  return out;
}

export function sharedOf<T extends Column>(Ctor: { new (b: SharedArrayBuffer): T; BYTES_PER_ELEMENT: number }, n: number): T {
  return new Ctor(new SharedArrayBuffer(Math.max(1, n) * Ctor.BYTES_PER_ELEMENT));
}

/** One dataset version opened for reading (renderer-owned): its source and how its colours are stored. */
export interface DatasetHandle {
  meta: DatasetMeta;
  source: DatasetSource;
  nodes: Map<string, NodeRecord>;
  /** 16-bit colours are shifted to 8 (the viewer's rule: when the dimension's max is over 255). */
  rgbShift: number;
  /** Layer versions by name (of the layers opened with the source). */
  layerVersions: Map<string, string>;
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

  constructor(readonly maxBytes: number) {}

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

  private async decode(h: DatasetHandle, rec: NodeRecord, key: string): Promise<NodeData> {
    const m = h.meta;
    const has = new Set(m.dimensions.map((d) => d.name));
    const p = await h.source.points(rec, new Set(BASE_DIMENSIONS.filter((d) => has.has(d))));
    if (p.count !== rec.numPoints) throw new Error(`node ${rec.key} of dataset ${m.id} holds ${p.count} points, the catalog says ${rec.numPoints}`);
    const n = p.count;
    const centre: [number, number, number] = [0, 1, 2].map((k) => (rec.min[k] + rec.max[k]) / 2) as [number, number, number];
    const positions = sharedOf(Float32Array, n * 3);
    const [sx, sy, sz] = m.scale;
    const ox = m.offset[0] - centre[0], oy = m.offset[1] - centre[1], oz = m.offset[2] - centre[2];
    const X = p.X, Y = p.Y, Z = p.Z;
    for (let i = 0, j = 0; i < n; i++, j += 3) {
      positions[j] = X[i] * sx + ox; // float64 first, then rounded once to float32
      positions[j + 1] = Y[i] * sy + oy;
      positions[j + 2] = Z[i] * sz + oz;
    }
    const columns = new Map<string, Column>();
    const a = p.attributes;
    if (a.red && a.green && a.blue) {
      const rgb = sharedOf(Uint8Array, n * 3), r = a.red, g = a.green, b = a.blue, s = h.rgbShift;
      for (let i = 0, j = 0; i < n; i++, j += 3) { rgb[j] = Number(r[i]) >> s; rgb[j + 1] = Number(g[i]) >> s; rgb[j + 2] = Number(b[i]) >> s; }
      columns.set('rgb', rgb);
    }
    for (const d of BASE_DIMENSIONS) if (d !== 'red' && d !== 'green' && d !== 'blue' && a[d]) columns.set(d, toColumn(a[d]));
    const d: NodeData = { key, count: n, centre, positions, columns, colours: new Map(), bytes: 0 };
    d.bytes = positions.byteLength + columnBytes(columns);
    return d;
  }

  private async addColumn(h: DatasetHandle, rec: NodeRecord, data: NodeData, id: string): Promise<void> {
    if (data.columns.has(id)) return;
    const at = id.indexOf('@');
    let col: Column;
    if (at < 0) {
      const p = await h.source.points(rec, new Set([id]));
      const v = p.attributes[id];
      if (!v) throw new Error(`node ${rec.key} of dataset ${h.meta.id} has no ${id} column`);
      col = toColumn(v);
    } else {
      const name = id.slice(0, at), dot = name.indexOf('.');
      const cols = await h.source.layerColumns(name.slice(0, dot), rec);
      const v = cols[name.slice(dot + 1)];
      if (!v) throw new Error(`layer ${name.slice(0, dot)} of dataset ${h.meta.id} has no attribute ${name.slice(dot + 1)}`);
      col = toColumn(v);
    }
    if (data.columns.has(id)) return;
    data.columns.set(id, col);
    this.grow(data, col.byteLength);
  }
}

/** A decoded column in shared memory; 64-bit integers and floats as Float64. */
function toColumn(v: TypedArray): Column {
  if (v instanceof BigInt64Array || v instanceof BigUint64Array) {
    const out = sharedOf(Float64Array, v.length);
    for (let i = 0; i < v.length; i++) out[i] = Number(v[i]);
    return out;
  }
  return shared(v);
}
