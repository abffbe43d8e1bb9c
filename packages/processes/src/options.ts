/** What the OGC API router is configured with, and its defaults. */
import type { Request, Router } from 'express';
import type { JobManager } from '@vantage/pipeline';
import type { ProcessCatalog } from './catalog.ts';

export const DEFAULT_SYNC_LIMIT_POINTS = 2_000_000;
export const DEFAULT_SYNC_TIMEOUT_MS = 30_000;
export const DEFAULT_BODY_LIMIT = 1024 * 1024;
/** Jobs a user may have accepted, running or paused at once. */
export const DEFAULT_MAX_JOBS_PER_USER = 2;
/** Bytes a user's folder may hold before their executions are refused: 10 GiB. */
export const DEFAULT_QUOTA_BYTES = 10 * 2 ** 30;

export interface ProcessesRouterOptions {
  catalog: ProcessCatalog;
  jobs: JobManager;
  /** Executions whose readers announce more points than this run asynchronously. Default 2 000 000. */
  syncLimitPoints?: number;
  /** A synchronous execution still running after this long turns asynchronous (201). Default 30 000 ms. */
  syncTimeoutMs?: number;
  /**
   * Folders that file inputs (node options marked with `fileOption`) must lie in (relative values resolve
   * against the first). Default none: every file input is refused. With `userFolders`, only administrators
   * may name files anywhere in them.
   */
  dataRoots?: string[];
  /** Files or folders inside the data roots that file inputs may never name (e.g. the plan folders). */
  deniedPaths?: string[];
  /**
   * The store folder: file inputs inside it are refused, except in `userFolders` (its files area): its
   * datasets, catalog and databases are written by the server alone.
   */
  storeDir?: string;
  /**
   * Per-user folders (needs `access`): a user's file inputs resolve in and must lie in `<userFolders>/<name>`
   * (created on first use); administrators' resolve in theirs too but may name files in every data root.
   */
  userFolders?: string;
  /** Jobs a user (not an administrator) may have accepted, running or paused at once; more: 429. Default 2. */
  maxJobsPerUser?: number;
  /** Bytes a user's folder (not an administrator's jobs) may hold; at or over it executions get 413. Default 10 GiB. */
  quotaBytes?: number;
  /** The landing page's title and description, and links to add to it (e.g. another API's definition). */
  landing?: { title?: string; description?: string; links?: { href: string; rel: string; type: string; title?: string }[] };
  /** Largest execution request body in bytes (larger: 413). Default 1 MiB. */
  bodyLimit?: number;
  /** How long DELETE /jobs/{id} waits for a running job to stop before it answers. Default 5 000 ms. */
  dismissWaitMs?: number;
  /** The user a job is recorded for (JobRecord.owner). Default: none. */
  owner?: (req: Request) => string | null;
  /**
   * Rights. With it, executing needs a user (401 otherwise), a plan is checked before it runs (throw an
   * OgcException to refuse it: e.g. a dataset the user may not read), and jobs are seen only by their owner
   * and administrators (others get 404, as for a job that does not exist).
   */
  access?: {
    user(req: Request): { id: string; name: string; admin: boolean } | null;
    authorizePlan(req: Request, plan: unknown): void | Promise<void>;
  };
}

export type ProcessesRouter = Router & {
  /** New requests get 503; synchronous executions still waiting answer 201 (their jobs carry on). */
  close(): void;
};
