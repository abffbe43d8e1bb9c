/**
 * What `Store.connect` opens besides the store folder: the storage backend of the payload files and, for a
 * `postgres://` catalog, the shared catalog (migrated here, by every process that connects: `@vantage/sql`'s
 * `migrate` takes an advisory lock, so several may start at once).
 */
import path from 'node:path';
import { pathToFileURL } from 'node:url';
import type { BlobStore } from '@vantage/storage';
import { StoreLayout } from './files.ts';
import { RemoteCatalog } from './remote.ts';
import { CATALOG_MIGRATIONS } from './schema.ts';

export interface ConnectOptions {
  create?: boolean;
  /** `s3://bucket[/prefix]?endpoint=…`, a folder or `file:///abs`, or an opened BlobStore (used as given, not closed by the store). Default: the store folder. */
  storage?: string | BlobStore;
  /** `postgres://…` (the shared catalog, schema `catalog`), or a sqlite file. Default: `<root>/catalog.sqlite`. */
  db?: string;
  /** Bytes of S3 objects kept in memory when `storage` is an `s3://` URL (0: none). Default 256 MiB. */
  cacheBytes?: number;
  /**
   * With a storage backend: seconds a replaced or deleted version's (or layer's) objects stay readable after
   * the commit, for hosts that have not refreshed yet and clients holding its URLs (gc.ts). Default
   * `VANTAGE_GC_GRACE_S`, else 600; 0: deleted at the commit.
   */
  gcGraceS?: number;
  /** With a storage backend: seconds between this process's sweeps of due garbage (gc.ts). Default 60; 0: none (call `store.sweep()`). */
  sweepEveryS?: number;
}

const DEFAULT_CACHE_BYTES = 256 * 2 ** 20;

export interface Backends {
  storage: BlobStore | null;
  ownsStorage: boolean;
  remote: RemoteCatalog | null;
  /** The sqlite catalog when `remote` is null. */
  catalogFile: string;
  close(): Promise<void>;
}

/** `postgres://` or `postgresql://` (as @vantage/sql's isPostgresUrl, without loading pg for the embedded default). */
const POSTGRES_URL = /^postgres(ql)?:\/\//i;

/**
 * The engines' clients are imported here, when asked for: the AWS SDK and pg cost a process that uses neither
 * (the embedded default: the CLI, ingest workers, the tests) a few hundred ms of start-up.
 */
export async function openBackends(root: string, opts: ConnectOptions): Promise<Backends> {
  const layout = new StoreLayout(root);
  let storage: BlobStore | null = null;
  let ownsStorage = false;
  if (typeof opts.storage === 'string' && opts.storage !== '') {
    const { cachedBlobStore, openBlobStore } = await import('@vantage/storage');
    const blob = openBlobStore(opts.storage);
    if (blob.kind === 'file' && blob.url === pathToFileURL(path.resolve(root)).href) {
      await blob.close(); // the store folder itself: the embedded layout, files read in place
    } else {
      const bytes = opts.cacheBytes ?? DEFAULT_CACHE_BYTES;
      storage = blob.kind === 's3' && bytes > 0 ? cachedBlobStore(blob, { maxBytes: bytes }) : blob;
      ownsStorage = true;
    }
  } else if (opts.storage && typeof opts.storage === 'object') {
    storage = opts.storage;
  }
  const closeStorage = async (): Promise<void> => { if (ownsStorage) await storage?.close(); };
  const db = opts.db ?? '';
  if (!POSTGRES_URL.test(db)) {
    return { storage, ownsStorage, remote: null, catalogFile: db ? path.resolve(db) : layout.catalog, close: closeStorage };
  }
  if (!storage) {
    await closeStorage();
    throw new Error('db: a PostgreSQL catalog is shared by hosts, so the payload files must be too: give storage (an s3:// URL or a shared folder), not the store folder');
  }
  const { migrate, openSql } = await import('@vantage/sql');
  const sql = await openSql(db, { schema: 'catalog' });
  try {
    await migrate(sql, 'catalog', CATALOG_MIGRATIONS);
  } catch (e) {
    await sql.close();
    await closeStorage();
    throw e;
  }
  const remote = new RemoteCatalog(sql);
  return { storage, ownsStorage, remote, catalogFile: layout.replica, close: async () => { await sql.close(); await closeStorage(); } };
}
