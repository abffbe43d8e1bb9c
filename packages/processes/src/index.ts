/** OGC API - Processes 1.0 for Vantage: saved pipeline plans as processes, pipeline jobs as OGC jobs. */
export { ProcessCatalog, PROCESS_ID_RE, type ProcessDescription, type ProcessInput, type SavedProcess } from './catalog.ts';
export {
  createProcessesRouter, ogcStatus, CONFORMANCE, DEFAULT_BODY_LIMIT, DEFAULT_MAX_JOBS_PER_USER, DEFAULT_QUOTA_BYTES,
  DEFAULT_SYNC_LIMIT_POINTS, DEFAULT_SYNC_TIMEOUT_MS, type ProcessesRouter, type ProcessesRouterOptions,
} from './router.ts';
export { INPUT_NAME_RE, UUID_RE } from './schemas.ts';
export { OPENAPI_MEDIA_TYPE, openapiDocument } from './openapi.ts';
export { OgcException, EXCEPTION_BASE, sendException, type ExceptionIssue, type ExceptionName } from './errors.ts';
export { checkPathInputs, folderBytes, type PathPolicy } from './paths.ts';
