/**
 * The stored points of one dataset version and its layers, read through file descriptors opened once at the
 * start: a re-ingest or a layer replaced during a long export does not change what it reads (the unlinked
 * files stay readable), and `close` releases everything however the export ended. Payloads are read and
 * brotli-decompressed off the main thread (libuv's pool), so a server keeps answering meanwhile.
 */
import fs from 'node:fs/promises';
import type { FileHandle } from 'node:fs/promises';
import { promisify } from 'node:util';
import zlib from 'node:zlib';
import { allocLayerColumn, decodeLayerNode, decodeNode } from '@vantage/codec';
import type { PointChunk, TypedArray } from '@vantage/las/types';
import type { DatasetMeta, LayerMeta, LayerNodeRecord, NodeRecord, Store } from '@vantage/store';

const brotliDecompress = promisify(zlib.brotliDecompress);

interface OpenLayer { meta: LayerMeta; fh: FileHandle; records: Map<string, LayerNodeRecord> }

/**
 * Where one dataset version's points are, as plain data (structured-cloneable): what a worker thread needs to
 * open the same version itself (DatasetSource.openFiles), without the store's database.
 */
export interface DatasetFiles {
  meta: DatasetMeta;
  nodes: NodeRecord[];
  nodesFile: string;
  layers: { meta: LayerMeta; file: string; records: LayerNodeRecord[] }[];
}

/** `size` bytes at `offset` of an open file, however many reads it takes; a file that ends before is an error naming `what`. */
export async function readRange(fh: FileHandle, offset: number, size: number, what: string): Promise<Buffer> {
  const buf = Buffer.allocUnsafe(size);
  let done = 0;
  while (done < size) {
    const { bytesRead } = await fh.read(buf, done, size - done, offset + done);
    if (bytesRead === 0) throw new Error(`${what} is truncated on disk`);
    done += bytesRead;
  }
  return buf;
}

export class DatasetSource {
  private closed = false;
  readonly meta: DatasetMeta;
  readonly nodes: NodeRecord[];

  private constructor(readonly files: DatasetFiles, private readonly fh: FileHandle, private readonly layers: OpenLayer[]) {
    this.meta = files.meta;
    this.nodes = files.nodes;
  }

  /**
   * Opens `meta`'s version and the given layers of it. Fails when the dataset was re-ingested since `meta`
   * was read (its node rows are another version's), naming the dataset.
   */
  static async open(store: Store, meta: DatasetMeta, layers: LayerMeta[]): Promise<DatasetSource> {
    const handles: FileHandle[] = [];
    try {
      const nodesFile = store.layout.nodesFile(meta.dir);
      const fh = await fs.open(nodesFile, 'r');
      handles.push(fh);
      const nodes = store.nodes(meta.id);
      if (store.getDataset(meta.id)?.dir !== meta.dir) throw new Error(`dataset "${meta.id}" was re-ingested while the export started; try again`);
      const open: OpenLayer[] = [];
      const files: DatasetFiles = { meta, nodes, nodesFile, layers: [] };
      for (const l of layers) {
        const file = store.layerFile(l);
        const lfh = await fs.open(file, 'r');
        handles.push(lfh);
        const records = store.layerNodeRecords(l);
        files.layers.push({ meta: l, file, records });
        open.push({ meta: l, fh: lfh, records: new Map(records.map((r) => [r.key, r])) });
      }
      return new DatasetSource(files, fh, open);
    } catch (e) {
      await Promise.allSettled(handles.map((h) => h.close()));
      throw e;
    }
  }

  /**
   * Opens the files `files` names (another DatasetSource's `files`, in a worker thread). A file gone since
   * (the dataset re-ingested, a layer replaced, and the old version removed) is an error naming the dataset.
   */
  static async openFiles(files: DatasetFiles): Promise<DatasetSource> {
    const handles: FileHandle[] = [];
    try {
      const fh = await fs.open(files.nodesFile, 'r');
      handles.push(fh);
      const open: OpenLayer[] = [];
      for (const l of files.layers) {
        const lfh = await fs.open(l.file, 'r');
        handles.push(lfh);
        open.push({ meta: l.meta, fh: lfh, records: new Map(l.records.map((r) => [r.key, r])) });
      }
      return new DatasetSource(files, fh, open);
    } catch (e) {
      await Promise.allSettled(handles.map((h) => h.close()));
      if ((e as NodeJS.ErrnoException).code === 'ENOENT') throw new Error(`dataset "${files.meta.id}" was re-ingested or its layers replaced during the export; try again`);
      throw e;
    }
  }

  /** One node's points, decoded (fresh arrays); with `only`, positions and those attributes only. */
  async points(node: NodeRecord, only?: ReadonlySet<string>): Promise<PointChunk> {
    const stored = await readRange(this.fh, node.byteOffset, node.byteSize, `node ${node.key} of dataset ${this.meta.id}`);
    return decodeNode(new Uint8Array(await brotliDecompress(stored)), only);
  }

  /** A node's columns of one layer, one value per point of the node; no-data values where the layer holds none. */
  async layerColumns(layer: string, node: NodeRecord): Promise<Record<string, TypedArray>> {
    const l = this.layers.find((x) => x.meta.name === layer);
    if (!l) throw new Error(`layer "${layer}" was not opened`);
    const rec = l.records.get(node.key);
    if (rec && rec.byteSize > 0) {
      const stored = await readRange(l.fh, rec.byteOffset, rec.byteSize, `layer ${layer} node ${node.key} of dataset ${this.meta.id}`);
      const d = decodeLayerNode(new Uint8Array(await brotliDecompress(stored)));
      if (d.count !== node.numPoints) throw new Error(`layer ${layer} holds ${d.count} values for node ${node.key} of ${node.numPoints} points`);
      return d.attributes;
    }
    const out: Record<string, TypedArray> = {};
    for (const a of l.meta.attributes) out[a.name] = allocLayerColumn(a.type, node.numPoints).fill(a.noData === 'NaN' ? NaN : a.noData);
    return out;
  }

  async close(): Promise<void> {
    if (this.closed) return;
    this.closed = true;
    await Promise.allSettled([this.fh.close(), ...this.layers.map((l) => l.fh.close())]);
  }
}
