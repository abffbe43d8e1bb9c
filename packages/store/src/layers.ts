/**
 * Attribute layers: per-point columns computed for a stored dataset (pipeline results), kept beside its
 * nodes. A layer belongs to one dataset *version*: its files live in that version's folder
 * (`datasets/<id>@<build>/layers/<name>@<layerVersion>/layer.bin`) and its catalog rows cascade from the
 * dataset row, so a re-ingest (a new version) or a delete takes the layers with it.
 *
 * `layer.bin` is the concatenation of the brotli-compressed vpl1 payloads (`@vantage/codec`) of the nodes the
 * layer covers; `layer_nodes` rows give each node's byte range.
 */
import { z } from 'zod';
import { DATASET_DIR_RE, DATASET_ID_RE, VERSION_RE } from './ids.ts';

/** A layer's name: also a path segment and the prefix of `<layer>.<attribute>` style names, so no dot. */
export const LAYER_NAME_RE = /^[a-z][a-z0-9_-]{0,63}$/;

export const LayerAttributeSchema = z.object({
  name: z.string().min(1).max(255),
  type: z.enum(['u8', 'i8', 'u16', 'i16', 'u32', 'i32', 'f32', 'f64']),
  /** The value points without a result hold: a number, or "NaN" for float columns. */
  noData: z.union([z.number(), z.literal('NaN')]),
  /** Range of the stored values (no-data excluded); null when no point has a value. */
  min: z.number().nullable(),
  max: z.number().nullable(),
  description: z.string().optional(),
});
export type LayerAttribute = z.infer<typeof LayerAttributeSchema>;

/** A side-product file of a layer: `<name><extension>` in the layer folder (e.g. regions.geojson); the pattern keeps it there. */
export const LAYER_PRODUCT_FILE_RE = /^[a-z][a-z0-9_-]{0,63}\.[a-z0-9]{1,16}$/;
export const LayerProductSchema = z.object({
  name: z.string().regex(LAYER_NAME_RE),
  file: z.string().regex(LAYER_PRODUCT_FILE_RE),
  mediaType: z.string().min(1).max(200),
});
export type LayerProduct = z.infer<typeof LayerProductSchema>;

export const LayerMetaSchema = z.object({
  datasetId: z.string().regex(DATASET_ID_RE),
  name: z.string().regex(LAYER_NAME_RE),
  /** Build id of this publication of the layer (changes whenever the layer is rewritten). */
  version: z.string().regex(VERSION_RE),
  /** The dataset version folder (`DatasetMeta.dir`) the layer was computed on. */
  datasetDir: z.string().regex(DATASET_DIR_RE),
  attributes: z.array(LayerAttributeSchema).min(1),
  /** Points holding a value (the subset read), of the dataset's pointCount. */
  pointCount: z.number().int().nonnegative(),
  /** Nodes with stored columns. */
  nodeCount: z.number().int().nonnegative(),
  bytes: z.number().int().nonnegative(),
  /** The part of the dataset the values were computed for (readers.dataset's bbox / maxLevel). */
  selection: z.object({ bbox: z.tuple([z.number(), z.number(), z.number(), z.number()]).optional(), maxLevel: z.number().int().optional() }),
  /** What made it (plan, node options, …), as the writer was told. */
  provenance: z.record(z.string(), z.unknown()).optional(),
  runId: z.string().nullable(),
  createdAt: z.string(),
  /** Files stored with the layer besides its columns (a plan's side products, e.g. change regions), in its folder. */
  products: z.array(LayerProductSchema).optional(),
});
export type LayerMeta = z.infer<typeof LayerMetaSchema>;

export interface LayerNodeRecord {
  key: string;
  /** Points of the node (= the node's numPoints; every column has this many values). */
  numPoints: number;
  byteOffset: number;
  byteSize: number;
}

export const LAYER_MIGRATION = `
  CREATE TABLE layers (
    dataset_id TEXT NOT NULL REFERENCES datasets(id) ON DELETE CASCADE,
    name TEXT NOT NULL,
    version TEXT NOT NULL,
    dataset_dir TEXT NOT NULL,
    meta TEXT NOT NULL,
    run_id TEXT,
    created_at TEXT NOT NULL,
    PRIMARY KEY (dataset_id, name)
  );
  CREATE TABLE layer_nodes (
    dataset_id TEXT NOT NULL,
    layer TEXT NOT NULL,
    key TEXT NOT NULL,
    num_points INTEGER NOT NULL,
    byte_offset INTEGER NOT NULL,
    byte_size INTEGER NOT NULL,
    PRIMARY KEY (dataset_id, layer, key),
    FOREIGN KEY (dataset_id, layer) REFERENCES layers(dataset_id, name) ON DELETE CASCADE
  ) WITHOUT ROWID;`;

/** Folder of a layer publication inside its dataset version folder. */
export const layerFolderName = (name: string, version: string): string => `${name}@${version}`;
