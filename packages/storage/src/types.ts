/**
 * Where payload files live: a local folder (the embedded default) or an S3-compatible bucket. Keys are
 * store-relative paths with '/' (`datasets/<id>@<build>/nodes.bin`); published objects are immutable (a new
 * version gets a new key), which is what lets every reader cache them.
 */
export interface BlobStore {
  /** `file:///abs/folder` or `s3://bucket[/prefix]` (no credentials). */
  readonly url: string;
  readonly kind: 'file' | 's3';
  /** The whole object; a missing key is a BlobNotFoundError. */
  get(key: string): Promise<Buffer>;
  /** `length` bytes from `offset` (a range GET); fewer bytes than asked is an error naming the key. */
  getRange(key: string, offset: number, length: number): Promise<Buffer>;
  put(key: string, body: Uint8Array): Promise<void>;
  /** Uploads a local file (multipart for large ones); the object appears whole or not at all. */
  putFile(key: string, file: string): Promise<void>;
  /** Downloads to a local file, atomically (a temporary name, then rename). */
  getFile(key: string, file: string): Promise<void>;
  head(key: string): Promise<{ size: number } | null>;
  /**
   * Keys under `prefix`, sorted, with their size and when they were last written (ms since the epoch: S3's
   * LastModified, whole seconds on some servers; a file's mtime). S3 keeps no access time.
   */
  list(prefix: string): AsyncIterable<BlobListing>;
  delete(key: string): Promise<void>;
  /** Deletes every key under `prefix`; returns how many. */
  deletePrefix(prefix: string): Promise<number>;
  close(): Promise<void>;
}

/** One object of a listing. */
export interface BlobListing {
  key: string;
  size: number;
  /** Last write, ms since the epoch (absent when the backend does not say). */
  modified?: number;
}

export class BlobNotFoundError extends Error {
  constructor(readonly key: string, where: string) {
    super(`no object "${key}" in ${where}`);
    this.name = 'BlobNotFoundError';
  }
}
