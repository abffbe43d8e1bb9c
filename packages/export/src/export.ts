/**
 * A stored dataset (or a subset) out as LAS 1.4 / LAZ. Every point lives in exactly one LOD node, so the
 * whole tree is walked once, nodes whose bounds miss the filter are skipped, and each remaining node's points
 * are filtered, joined with the layers' columns and encoded with the dataset's scale and offset: the
 * integers written are the stored ones, coordinates are bit-exact.
 *
 * Two ways out:
 * - `writeFile`: one pass through @vantage/las's file writer, which writes the header last.
 * - `stream`: to a sink that cannot seek (an HTTP response). The header comes first, so `count` makes a
 *   first pass (positions, return numbers and classes only, nothing encoded) and `stream` a second one;
 *   the stream checks that both agree. Memory holds one node's columns and, for LAZ, one chunk of records.
 */
import { RecordStats, createPointStream, createPointWriter, encodeRecords, extraByteSize, pointFormatSize, type LasHeader, type RecordLayout, type WriterOptions } from '@vantage/las';
import type { PointChunk, TypedArray } from '@vantage/las/types';
import type { DatasetMeta, LayerMeta, NodeRecord, Store } from '@vantage/store';
import { FilterError, PointSelector, type ExportFilter, type RangeColumn } from './filter.ts';
import { exportSchema, type ExportFormat, type ExportSchema } from './schema.ts';
import type { LazCompressPool } from './laz-pool.ts';
import { DatasetSource } from './source.ts';
import { writeCopc, type NodeRecords } from './copc.ts';

/** Points per LAZ chunk (LASzip's default). */
const LAZ_CHUNK_POINTS = 50_000;

export interface ExportOptions {
  format: ExportFormat;
  filter?: ExportFilter;
  /** The dataset version to export (default: the current one). */
  meta?: DatasetMeta;
  /** Its layers to include (default: all of that version). */
  layers?: LayerMeta[];
  /** Stops the export between nodes and in the sink (a client that hung up). */
  signal?: AbortSignal;
  /** LAZ chunk size in points. Default 50,000. */
  lazChunkSize?: number;
  /**
   * Compresses LAZ chunks elsewhere (worker threads: @vantage/laz-encode's LazEncoder for the same point format,
   * record length and chunk size), as @vantage/las's WriterOptions.compressChunk. Without it, chunks are
   * compressed on the calling thread, one at a time between the node reads. COPC writes one chunk per node:
   * its encoder must be built for variable chunks (chunk size 0xffffffff).
   */
  compressChunk?: WriterOptions['compressChunk'];
  /** Worker threads that compress the LAZ chunks (unless `compressChunk` is given). */
  lazPool?: LazCompressPool;
  /** After each node read by the writing pass: the stored points read so far (of `pointsToRead`). */
  onProgress?: (pointsRead: number) => void;
}

export interface ExportResult { points: number; bytes: number }

/** Suggested file name of an export: the dataset id (lowercase letters, digits, "-") and the format. */
export const exportFileName = (datasetId: string, format: ExportFormat): string => `${datasetId}.${format}`;

/** Media type of an export. */
export const exportMediaType = (format: ExportFormat): string => (format === 'las' ? 'application/vnd.las' : format === 'laz' ? 'application/vnd.laszip' : 'application/vnd.laszip+copc');

export class DatasetExport {
  readonly schema: ExportSchema;
  private readonly selector: PointSelector;
  /** Nodes that may hold selected points; after `count`, only those that do. */
  private candidates: NodeRecord[];
  private counted: RecordStats | undefined;

  /** PDRF 0-5 stored, PDRF 6+ written (COPC): the scan angle goes from whole degrees to 0.006° units. */
  private readonly angleToUnits: boolean;

  private constructor(readonly meta: DatasetMeta, readonly layers: LayerMeta[], private readonly source: DatasetSource, private readonly opts: ExportOptions) {
    this.schema = exportSchema(meta, layers, opts.format);
    this.angleToUnits = meta.pointFormat < 6 && this.schema.pointFormat >= 6;
    this.selector = new PointSelector(meta, opts.filter ?? {});
    this.candidates = source.nodes.filter((n) => this.selector.mayMeet(n));
    this.rangeSources = (opts.filter?.ranges ?? []).map((r) => rangeSource(meta, layers, r.attribute));
  }

  /** Where each range's values come from: a stored attribute, or a layer's. */
  private readonly rangeSources: RangeSource[];

  /** The columns of the filter's ranges for one node (layer columns read once per node, kept in `layers`). */
  private async rangeColumns(node: NodeRecord, c: PointChunk, layers: Map<string, Record<string, TypedArray>>): Promise<RangeColumn[]> {
    const out: RangeColumn[] = [];
    for (const r of this.rangeSources) {
      if (r.from === 'dataset') { out.push({ values: c.attributes[r.name]!, noData: r.noData }); continue; }
      let cols = layers.get(r.layer);
      if (!cols) layers.set(r.layer, (cols = await this.source.layerColumns(r.layer, node)));
      out.push({ values: cols[r.attribute]!, noData: r.noData });
    }
    return out;
  }

  /** Opens the dataset's files; `close` (in a finally) releases them. Throws when there is no such dataset. */
  static async open(store: Store, datasetId: string, opts: ExportOptions): Promise<DatasetExport> {
    const meta = opts.meta ?? store.getDataset(datasetId);
    if (!meta) throw new Error(`no dataset "${datasetId}" in store ${store.root}`);
    const layers = opts.layers ?? store.listLayers(meta.id).filter((l) => l.datasetDir === meta.dir);
    const source = await DatasetSource.open(store, meta, layers);
    try {
      return new DatasetExport(meta, layers, source, opts);
    } catch (e) {
      await source.close(); // e.g. a range over an attribute the dataset does not have
      throw e;
    }
  }

  /** Bytes per point record of the output (for a `compressChunk` that builds its own LazEncoder). */
  get recordLength(): number {
    return pointFormatSize(this.schema.pointFormat) + this.schema.extraBytes.reduce((s, d) => s + extraByteSize(d), 0);
  }

  /** Stored points of the nodes the export reads (a progress total: a filter selects some of them). */
  get pointsToRead(): number {
    return this.candidates.reduce((s, n) => s + n.numPoints, 0);
  }

  /** Nodes the export reads (all nodes whose bounds meet the filter). */
  get nodeCount(): number {
    return this.candidates.length;
  }

  private writerOptions(): WriterOptions {
    const s = this.schema;
    return {
      pointFormat: s.pointFormat, version: '1.4', scale: this.meta.scale, offset: this.meta.offset,
      extraBytes: s.extraBytes, crs: s.crs, compress: this.opts.format !== 'las', globalEncoding: s.globalEncoding,
      systemIdentifier: 'EXTRACTION', generatingSoftware: 'Vantage export', lazChunkSize: this.opts.lazChunkSize ?? LAZ_CHUNK_POINTS,
      compressChunk: this.opts.compressChunk ?? this.opts.lazPool?.compressor(s.pointFormat, this.recordLength, this.opts.lazChunkSize ?? LAZ_CHUNK_POINTS),
    };
  }

  /** The first pass: what the header will say (count, points by return, integer bounds). Drops nodes without selected points. */
  async count(): Promise<RecordStats> {
    if (this.counted) return this.counted;
    const st = new RecordStats(this.schema.pointFormat, 0);
    const keep: NodeRecord[] = [];
    // What the header counts and the filter reads: positions, return numbers, classes, the ranges' attributes.
    const only = new Set(['returnNumber', 'classification', ...this.rangeSources.flatMap((r) => (r.from === 'dataset' ? [r.name] : []))]);
    for (const node of this.candidates) {
      this.opts.signal?.throwIfAborted();
      const c = await this.source.points(node, only);
      const idx = this.selector.select(c, await this.rangeColumns(node, c, new Map()));
      const n = idx ? idx.length : c.count;
      if (!n) continue;
      keep.push(node);
      st.addColumns(c.X, c.Y, c.Z, c.attributes.returnNumber as Uint8Array | undefined, idx, n);
    }
    this.candidates = keep;
    this.counted = st;
    return st;
  }

  /**
   * The selected points of each node, as records of `layout` (for a writer); nodes without selected points
   * are skipped.
   */
  private async *records(layout: RecordLayout): AsyncGenerator<NodeRecords> {
    const s = this.schema;
    // The layout names extra-bytes dimensions its own way (sanitised): map them by position.
    const extraDims = layout.dimensions.slice(layout.dimensions.length - s.extraBytes.length).map((d) => d.name);
    let read = 0;
    for (const node of this.candidates) {
      this.opts.signal?.throwIfAborted();
      if (read) this.opts.onProgress?.(read);
      read += node.numPoints;
      const c = await this.source.points(node);
      const layerCols = new Map<string, Record<string, TypedArray>>();
      const idx = this.selector.select(c, await this.rangeColumns(node, c, layerCols));
      const n = idx ? idx.length : c.count;
      if (!n) continue;
      const attributes: Record<string, TypedArray> = {};
      for (const name of s.standard) {
        const a = c.attributes[name];
        if (a) attributes[name] = name === 'scanAngle' && this.angleToUnits ? scanAngleUnits(a, idx, n) : gather(a, idx, n);
      }
      for (let k = 0; k < s.sources.length; k++) {
        const src = s.sources[k]!;
        let a: TypedArray | undefined;
        if (src.from === 'dataset') a = c.attributes[src.name];
        else {
          let cols = layerCols.get(src.layer);
          if (!cols) layerCols.set(src.layer, (cols = await this.source.layerColumns(src.layer, node)));
          a = cols[src.attribute];
        }
        if (a) attributes[extraDims[k]!] = gather(a, idx, n);
      }
      const chunk: PointChunk = { count: n, X: gather(c.X, idx, n) as Int32Array, Y: gather(c.Y, idx, n) as Int32Array, Z: gather(c.Z, idx, n) as Int32Array, attributes };
      yield { node, data: encodeRecords(layout, chunk), count: n };
    }
  }

  /**
   * Streams the output into `sink` (resolving when it can take more). Counts first unless `count` ran, then
   * calls `onStart` with the number of points and, for LAS, of bytes (a Content-Length) before the first byte.
   * On failure or abort the output is incomplete: the caller must drop it (an HTTP response is destroyed).
   */
  async stream(sink: (bytes: Uint8Array) => Promise<void>, onStart?: (o: { points: number; bytes: number | undefined }) => void): Promise<ExportResult> {
    if (this.opts.format === 'copc') throw new Error('COPC is written to a file (writeFile): its hierarchy points back into the file');
    const expected = await this.count();
    let bytes = 0;
    const out = await createPointStream(exportFileName(this.meta.id, this.opts.format), this.writerOptions(), expected, async (b) => {
      this.opts.signal?.throwIfAborted();
      bytes += b.length;
      await sink(b);
    });
    onStart?.({ points: expected.count, bytes: out.totalBytes });
    for await (const r of this.records(out.layout)) await out.writeRecords(r.data, r.count);
    await out.finish();
    return { points: expected.count, bytes };
  }

  /** Writes a file in one pass (the header is written last); appears atomically at `path`. */
  async writeFile(path: string): Promise<LasHeader> {
    if (this.opts.format === 'copc') return this.writeCopc(path);
    const w = await createPointWriter(path, this.writerOptions());
    try {
      for await (const r of this.records(w.layout)) await w.writeRecords(r.data, r.count);
      return await w.close();
    } catch (e) {
      await w.abort();
      throw e;
    }
  }

  /** COPC: one LAZ chunk per stored node (copc.ts). */
  private writeCopc(path: string): Promise<LasHeader> {
    const root = this.source.nodes.find((n) => n.key === 'r');
    const spacing = root?.spacing || (2 ** this.meta.cubeBits * this.meta.scale[0]) / this.meta.gridSize;
    const { compressChunk: _fixed, ...writer } = this.writerOptions();
    const compressChunk = this.opts.compressChunk ?? this.opts.lazPool?.compressor(this.schema.pointFormat, this.recordLength, 0xffffffff);
    return writeCopc(path, { meta: this.meta, writer, spacing, records: (layout) => this.records(layout), ...(compressChunk ? { compressChunk } : {}) });
  }

  close(): Promise<void> {
    return this.source.close();
  }
}

/** The values at `idx` (all of `a` when idx is null), as a fresh array of the same type. */
/**
 * A PDRF 0-5 scan angle rank (signed whole degrees) as PDRF 6+'s scan angle (0.006° units, i16): ±90° is
 * ±15,000. Copied as it was, laspy read Autzen's -17° as -0.102°.
 */
function scanAngleUnits(a: TypedArray, idx: Uint32Array | null, n: number): Int16Array {
  const out = new Int16Array(n), s = a as Int16Array;
  for (let j = 0; j < n; j++) out[j] = Math.round(s[idx ? idx[j]! : j]! / 0.006);
  return out;
}

function gather(a: TypedArray, idx: Uint32Array | null, n: number): TypedArray {
  if (!idx) return a;
  const out = new (a.constructor as new (n: number) => TypedArray)(n);
  if (a instanceof BigInt64Array || a instanceof BigUint64Array) {
    const o = out as BigInt64Array;
    for (let j = 0; j < n; j++) o[j] = (a as BigInt64Array)[idx[j]!]!;
  } else {
    const o = out as Float64Array, s = a as Float64Array;
    for (let j = 0; j < n; j++) o[j] = s[idx[j]!]!;
  }
  return out;
}

/** A range's attribute: a stored one by name, else `<layer>.<attribute>`; unknown names are a FilterError listing the known ones. */
type RangeSource = { from: 'dataset'; name: string; noData?: number } | { from: 'layer'; layer: string; attribute: string; noData: number };

function rangeSource(meta: DatasetMeta, layers: LayerMeta[], name: string): RangeSource {
  const d = meta.dimensions.find((x) => x.name === name);
  if (d) return { from: 'dataset', name, noData: d.noData };
  const dot = name.indexOf('.');
  const l = dot > 0 ? layers.find((x) => x.name === name.slice(0, dot)) : undefined;
  const a = l?.attributes.find((x) => x.name === name.slice(dot + 1));
  if (l && a) return { from: 'layer', layer: l.name, attribute: a.name, noData: a.noData === 'NaN' ? NaN : a.noData };
  const known = [...meta.dimensions.map((d) => d.name), ...layers.flatMap((x) => x.attributes.map((y) => `${x.name}.${y.name}`))];
  throw new FilterError('range', `dataset "${meta.id}" has no attribute "${name}" (attributes: ${known.join(', ').slice(0, 600)})`);
}
