/**
 * The names the store gives things, one rule each: they become folder names (`datasets/<id>@<version>`) and
 * URL path segments, so every package that accepts one (ingest, the pipeline's dataset stages, the tile and
 * access APIs) checks it against these. No Node APIs here: the access package imports this file alone.
 */

/** A dataset id: a lowercase letter or digit, then up to 63 lowercase letters, digits or "-". */
export const DATASET_ID_RE = /^[a-z0-9][a-z0-9-]{0,63}$/;

/** A build id (the version part of a dataset folder `<id>@<version>`, a layer's version). */
export const VERSION_RE = /^[a-z0-9-]{1,128}$/;

/** A dataset version's folder under `datasets/`: `<id>@<version>` (what keeps a catalog path inside the store). */
export const DATASET_DIR_RE = /^[a-z0-9-]+@[a-z0-9-]+$/;
