/**
 * Resumable uploads (tus at /api/uploads) into the store's files/ (cluster mode with an s3:// storage: into the
 * shared bucket, so any replica serves any upload: shared-bytes.ts), and the ingest jobs they start:
 * verified (checksum, LAS/LAZ header), ingested one at a time, published as the uploader's private dataset.
 */
import type { Router } from 'express';
import type { RouteDef } from '@vantage/access';
import { uploadRoutes, uploadsRouter } from './routes.ts';
import { Uploads, type UploadsOptions } from './service.ts';

export { Uploads, DEFAULT_EXPIRE_AFTER_MS, DEFAULT_MAX_UPLOAD_BYTES, DEFAULT_UPLOAD_QUOTA_BYTES, UPLOADS_FOLDER, type UploadsOptions } from './service.ts';
export { UploadsDb, UPLOAD_HOST, UPLOAD_STATUSES, onThisHost, type UploadRow, type UploadStatus } from './db.ts';
export { UploadError, verifyPointFile, sha256Of, type UploadErrorCode } from './verify.ts';
export { uploadView, UploadOut, type UploadView } from './routes.ts';
export { progressWriter } from './progress.ts';

export interface UploadsService {
  uploads: Uploads;
  /** Mount before the tile router (which answers every other /api path with 404). */
  router: Router;
  /** The route table (for the OpenAPI document). */
  routes: readonly RouteDef[];
  /** Resumes the verifications and ingests a previous server left unfinished. */
  recover(): Promise<{ resumed: string[]; completed: string[] }>;
  /** Aborts the ingest in flight (resumed by the next server) and closes the database. */
  close(): Promise<void>;
}

export function createUploads(opts: UploadsOptions): UploadsService {
  const uploads = new Uploads(opts);
  const routes = uploadRoutes(uploads);
  return {
    uploads,
    router: uploadsRouter(opts.access, routes),
    routes,
    recover: () => uploads.recover(),
    close: () => uploads.close(),
  };
}
