/**
 * The store's files: the one place their layout is spelled, the two writers of payload files, and the
 * decoding of a stored payload.
 *
 *   catalog.sqlite                                           the catalog (datasets, nodes, layers, jobs)
 *   datasets/<id>@<build>/nodes.bin                          node payloads (vpc2, brotli), one after the other
 *   datasets/<id>@<build>/thumbnail.webp                     top-down thumbnail rendered at ingest (DatasetMeta.thumbnail)
 *   datasets/<id>@<build>/layers/<name>@<version>/layer.bin  layer payloads (vpl1, brotli), one after the other
 *   datasets/<id>@<build>/layers/<name>@<version>/<product>  side products of the layer's plan (regions.geojson, …)
 *   datasets/<id>@<build>/rasters/index.json                 context rasters (@vantage/rasters): the current products
 *   datasets/<id>@<build>/rasters/<name>@<version>/<name>.tif  one build of a product
 *   tmp/<pid>-…                                              work folders of ingests and layer writers
 *   tmp/ingest/<id>@<job>/…, work/pipeline/<session>/…       objects only (cluster mode): a run's staged files (StoreKeys.scratch), swept a day old
 *   uploads/<id>, <id>.info, <id>.part                       objects only (cluster mode): tus uploads' bytes (@tus/s3-store), removed when the upload ends
 *   panoramas/<key>.json, <key>.<ext>                        objects only (cluster mode): rendered panoramas shared by the servers
 *
 * A payload's byte range in its file is in the catalog (`NodeRecord`, `LayerNodeRecord`). Dataset and layer
 * folder names are checked by the catalog schema (ids.ts, layers.ts), so these paths stay inside the store.
 *
 * With a storage backend (`Store.connect(root, { storage })`, cluster mode) the published files are objects
 * whose keys are the same relative paths (`StoreKeys`: `datasets/<id>@<build>/nodes.bin`, …); the store
 * folder then holds `catalog-replica.sqlite` (a PostgreSQL catalog's local copy), `tmp/` and, under
 * `datasets/`, the versions materialised on this host (the same layout, so every path below still holds).
 */
import fs from 'node:fs';
import path from 'node:path';
import { promisify } from 'node:util';
import zlib from 'node:zlib';
import { decodeLayerNode, decodeNode, encodeLayerNode } from '@vantage/codec';
import type { PointChunk, TypedArray } from '@vantage/las/types';
import { layerFolderName, type LayerNodeRecord } from './layers.ts';

const DATASETS = 'datasets';
const UPLOADS = 'uploads';
const PANORAMAS = 'panoramas';
const LAYERS = 'layers';
const NODES_FILE = 'nodes.bin';
const LAYER_FILE = 'layer.bin';
const THUMBNAIL_FILE = 'thumbnail.webp';
const RASTERS = 'rasters';
const RASTERS_INDEX = 'index.json';
/** Brotli quality of layer payloads (part of the format as written: a change changes every layer file's bytes). */
const LAYER_BROTLI_QUALITY = 4;

/** `nodes.bin` of a dataset folder (a published one, or one being built). */
export const nodesFileIn = (datasetFolder: string): string => path.join(datasetFolder, NODES_FILE);

/** `thumbnail.webp` of a dataset folder (a published one, or one being built). */
export const thumbnailFileIn = (datasetFolder: string): string => path.join(datasetFolder, THUMBNAIL_FILE);

/** `layer.bin` of a layer folder (a published one, or a writer's work folder). */
export const layerFileIn = (layerFolder: string): string => path.join(layerFolder, LAYER_FILE);

/** A side-product file (`LayerProduct.file`, checked by its pattern) of a layer folder. */
export const layerProductIn = (layerFolder: string, file: string): string => path.join(layerFolder, file);

/** Paths of one store folder. */
export class StoreLayout {
  constructor(readonly root: string) {}

  get catalog(): string {
    return path.join(this.root, 'catalog.sqlite');
  }

  /** Local copy of a PostgreSQL catalog (cluster mode): the same schema as `catalog`, kept by `Store.refresh`. */
  get replica(): string {
    return path.join(this.root, 'catalog-replica.sqlite');
  }

  /** Folder of all dataset version folders. */
  get datasets(): string {
    return path.join(this.root, DATASETS);
  }

  /** Folder of the work folders. */
  get tmp(): string {
    return path.join(this.root, 'tmp');
  }

  /** A dataset version's folder (`DatasetMeta.dir`). */
  dataset(dir: string): string {
    return path.join(this.datasets, dir);
  }

  nodesFile(dir: string): string {
    return nodesFileIn(this.dataset(dir));
  }

  thumbnailFile(dir: string): string {
    return thumbnailFileIn(this.dataset(dir));
  }

  /** Folder of the layers of a dataset version. */
  layers(datasetDir: string): string {
    return path.join(this.dataset(datasetDir), LAYERS);
  }

  /** Folder of one publication of a layer. */
  layer(datasetDir: string, name: string, version: string): string {
    return path.join(this.layers(datasetDir), layerFolderName(name, version));
  }

  /** Work folder of an ingest (named by `label`). */
  ingestWork(label: string): string {
    return path.join(this.tmp, `${process.pid}-${Date.now().toString(36)}-${label}`);
  }

  /** Work folder of a layer writer (`version` starts with its pid). */
  layerWork(version: string, name: string): string {
    return path.join(this.tmp, `${version}-layer-${name}`);
  }
}

/**
 * Object keys of the store's files in a storage backend (`BlobStore`): the local layout's relative paths,
 * '/'-separated. Published objects are immutable (a new dataset or layer version gets new keys).
 */
export const StoreKeys = {
  /** Prefix of a dataset version's objects (its files and its layers'), ending in '/'. */
  dataset: (dir: string): string => `${DATASETS}/${dir}/`,
  nodes: (dir: string): string => `${DATASETS}/${dir}/${NODES_FILE}`,
  thumbnail: (dir: string): string => `${DATASETS}/${dir}/${THUMBNAIL_FILE}`,
  /** Prefix of a dataset version's layers, ending in '/'. */
  layers: (datasetDir: string): string => `${DATASETS}/${datasetDir}/${LAYERS}/`,
  /** Prefix of one publication of a layer, ending in '/'. */
  layer: (datasetDir: string, name: string, version: string): string => `${DATASETS}/${datasetDir}/${LAYERS}/${layerFolderName(name, version)}/`,
  layerFile: (datasetDir: string, name: string, version: string): string => `${StoreKeys.layer(datasetDir, name, version)}${LAYER_FILE}`,
  /**
   * An unfinished tus upload's object (cluster mode, @vantage/uploads shared-bytes.ts): @tus/s3-store's multipart
   * upload completes into this key and keeps `<key>.info` (the upload's tus info) and `<key>.part` (bytes short of a
   * part) beside it; all three start with this key, which is the prefix the upload's removal deletes.
   */
  upload: (id: string): string => `${UPLOADS}/${id}`,
  /**
   * Prefixes of transient objects, each written and removed by one run: `tmp/ingest/<id>@<job>/` (a
   * distributed ingest's staged files, @vantage/lod remote.ts `ingestPrefix`) and `work/pipeline/<session>/`
   * (pipeline kernel tasks, @vantage/pipeline cluster `TASK_PREFIX`). What a dead run left there is swept
   * once it is a day old (gc.ts `ORPHAN_AGE_MS`): nothing else may be kept under them.
   */
  scratch: ['tmp/', 'work/'] as readonly string[],
  /**
   * Prefix of the rendered panoramas shared by the servers (cluster mode, @vantage/panorama shared-cache.ts):
   * not versioned objects but a cache, bounded by its own sweep.
   */
  panoramas: `${PANORAMAS}/`,
  /** A panorama file: `<key>.json` (its sidecar) or `<key>.<layer extension>` (jpg, webp, png, depth.gz, id.gz). */
  panorama: (key: string, ext: string): string => `${PANORAMAS}/${key}.${ext}`,
  /** Prefix of a dataset version's context rasters (@vantage/rasters stored.ts), ending in '/': removed with the version. */
  rasters: (datasetDir: string): string => `${DATASETS}/${datasetDir}/${RASTERS}/`,
  /** The rasters' index: the one mutable object (replaced whole by each raster build; read past any cache). */
  rastersIndex: (datasetDir: string): string => `${DATASETS}/${datasetDir}/${RASTERS}/${RASTERS_INDEX}`,
  /** A file of one build of a raster product (`<name>@<version>`, immutable). */
  rasterFile: (datasetDir: string, product: string, file: string): string => `${DATASETS}/${datasetDir}/${RASTERS}/${product}/${file}`,
} as const;

/** A payload file written front to back: each payload appended where the last ended. */
class PayloadFile {
  bytes = 0;
  private fd: number | null;

  constructor(file: string) {
    this.fd = fs.openSync(file, 'w');
  }

  /** Appends one payload; returns its byte range. */
  protected put(payload: Uint8Array): { byteOffset: number; byteSize: number } {
    fs.writeSync(this.fd!, payload, 0, payload.length, this.bytes);
    const at = this.bytes;
    this.bytes += payload.length;
    return { byteOffset: at, byteSize: payload.length };
  }

  /** Flush to disk and close. */
  finish(): void {
    fs.fsyncSync(this.fd!);
    this.close();
  }

  close(): void {
    if (this.fd !== null) fs.closeSync(this.fd);
    this.fd = null;
  }
}

/** `nodes.bin` of a dataset being built: payloads (vpc2, brotli, as the builder compressed them) in the order given. */
export class NodeFileWriter extends PayloadFile {
  constructor(datasetFolder: string) {
    fs.mkdirSync(datasetFolder, { recursive: true });
    super(nodesFileIn(datasetFolder));
  }

  append(payload: Uint8Array): { byteOffset: number; byteSize: number } {
    return this.put(payload);
  }
}

/** A layer's `layer.bin` in the writer's work folder: per node its columns (vpl1, then brotli), and where each lies. */
export class LayerFileWriter extends PayloadFile {
  readonly records: LayerNodeRecord[] = [];

  constructor(workDir: string) {
    super(layerFileIn(workDir));
  }

  /** One node's columns, one value per point of the node (`numPoints`), in the node's stored order. */
  append(node: { key: string; numPoints: number }, columns: Record<string, TypedArray>): void {
    const raw = encodeLayerNode(node.numPoints, columns);
    const br = zlib.brotliCompressSync(raw, { params: { [zlib.constants.BROTLI_PARAM_QUALITY]: LAYER_BROTLI_QUALITY, [zlib.constants.BROTLI_PARAM_SIZE_HINT]: raw.length } });
    this.records.push({ key: node.key, numPoints: node.numPoints, ...this.put(br) });
  }
}

const brotliDecompress = promisify(zlib.brotliDecompress);

/** A stored node payload (brotli of vpc2) as columns. */
export function decodeStoredNode(stored: Uint8Array): PointChunk {
  return decodeNode(new Uint8Array(zlib.brotliDecompressSync(stored)));
}

/** The same, decompressed on libuv's thread pool (a server keeps answering meanwhile). */
export async function decodeStoredNodeAsync(stored: Uint8Array): Promise<PointChunk> {
  return decodeNode(new Uint8Array(await brotliDecompress(stored)));
}

/** A stored layer payload (brotli of vpl1) as columns. */
export function decodeStoredLayer(stored: Uint8Array): ReturnType<typeof decodeLayerNode> {
  return decodeLayerNode(new Uint8Array(zlib.brotliDecompressSync(stored)));
}
