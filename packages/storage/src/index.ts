export { BlobNotFoundError, type BlobListing, type BlobStore } from './types.ts';
export { checkKey, checkPrefix } from './keys.ts';
export { LocalBlobStore } from './local.ts';
export { S3BlobStore, listBuckets, type S3BlobStoreOptions, type S3Credentials } from './s3.ts';
/** The S3 client settings of every S3BlobStore (path-style, checksums, retries), for S3 clients made by libraries (@tus/s3-store). */
export { clientConfig as s3ClientConfig, credentialsFromEnv } from './s3-client.ts';
export { cachedBlobStore, type BlobCacheStats, type CachedBlobStore } from './cache.ts';
export { openBlobStore, parseStorageUrl, type StorageTarget } from './url.ts';
