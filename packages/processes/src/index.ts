/** OGC API - Processes 1.0 for Vantage: saved pipeline plans as processes, pipeline jobs as OGC jobs. */
export {
  createProcessesRouter, ogcStatus, CONFORMANCE, DEFAULT_BODY_LIMIT, DEFAULT_SYNC_LIMIT_POINTS, DEFAULT_SYNC_TIMEOUT_MS,
  INPUT_NAME_RE, UUID_RE, type ProcessesRouter, type ProcessesRouterOptions,
} from './router.ts';
export { OgcException, EXCEPTION_BASE, sendException, type ExceptionIssue, type ExceptionName } from './errors.ts';
export { checkPathInputs, isPathInput, type PathPolicy } from './paths.ts';
