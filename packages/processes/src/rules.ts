/**
 * The rules of a caller's files and jobs: their own folder, where their file inputs may lie, their quotas
 * (jobs at once, bytes in their folder), which jobs they see, and job messages with server paths taken out.
 */
import type { Request } from 'express';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { TooManyJobsError, type JobManager, type JobRecord } from '@vantage/pipeline';
import { OgcException, clientMessage } from './errors.ts';
import { DEFAULT_MAX_JOBS_PER_USER, DEFAULT_QUOTA_BYTES, type ProcessesRouterOptions } from './options.ts';
import { folderBytes, type PathPolicy } from './paths.ts';

/**
 * Job messages come from node errors and may name files: paths inside a data root are shown relative to
 * it (the first root holding them, as relative inputs resolve: the caller's folder first), the store folder
 * as <store>, the engine's scratch folders as <tmp>.
 */
function scrubPaths(message: string, roots: string[], store?: string): string {
  const real = (p: string) => { try { return fs.realpathSync(path.resolve(p)); } catch { return path.resolve(p); } };
  const both = (p: string) => [...new Set([real(p), path.resolve(p)])];
  let m = message;
  for (const p of [...new Set(roots.flatMap(both))]) m = m.split(p + path.sep).join('');
  for (const s of store ? both(store) : []) m = m.split(s + path.sep).join('<store>/').split(s).join('<store>');
  for (const t of both(os.tmpdir())) m = m.split(t + path.sep).join('<tmp>/');
  return m;
}

export interface UserRules {
  /** The caller's own folder (per-user folders), or null. */
  homeOf(req: Request): string | null;
  /** Where the caller's file inputs may lie: their folder (administrators: every data root too). */
  policyFor(req: Request): PathPolicy;
  /** Records a job unless the caller is over a quota (413: folder bytes, 429: jobs at once). */
  /** `submit` gets the most jobs the owner may have at once (undefined: no limit) and records the job within it. */
  submitWithinQuota(req: Request, plan: unknown, submit: (maxActive?: number) => Promise<JobRecord>): Promise<JobRecord>;
  /** Jobs the request may see: all without access control; its own (administrators: all) with it. */
  jobScope(req: Request): { owner?: string };
  /** A failed job's message as the caller may read it: first lines, no stack, paths relative to their roots. */
  failure(req: Request, j: JobRecord): string;
}

export function userRules(opts: ProcessesRouterOptions, jobs: JobManager): UserRules {
  const dataRoots = opts.dataRoots ?? [];
  const store = opts.storeDir && opts.userFolders ? { dir: opts.storeDir, files: opts.userFolders } : undefined;
  const maxJobsPerUser = opts.maxJobsPerUser ?? DEFAULT_MAX_JOBS_PER_USER;
  const quotaBytes = opts.quotaBytes ?? DEFAULT_QUOTA_BYTES;

  const failure = (req: Request, j: JobRecord): string => {
    const home = homeOf(req);
    return clientMessage(scrubPaths(j.message, [...(home ? [home] : []), ...dataRoots, ...(opts.userFolders ? [opts.userFolders] : [])], opts.storeDir));
  };

  /** The caller's own folder (per-user folders), or null. */
  function homeOf(req: Request): string | null {
    const u = opts.access?.user(req);
    return u && opts.userFolders ? path.join(opts.userFolders, u.name) : null;
  }

  /** Where the caller's file inputs may lie: their folder (administrators: every data root too). */
  function policyFor(req: Request): PathPolicy {
    const denied = opts.deniedPaths ?? [];
    const u = opts.access?.user(req);
    const home = homeOf(req);
    if (!u || !home) return { roots: dataRoots, denied, store };
    fs.mkdirSync(home, { recursive: true });
    const name = `your folder (${path.basename(opts.userFolders!)}/${u.name})`;
    if (!u.admin) return { roots: [home], base: home, denied, store, rootsName: name };
    return { roots: [...dataRoots, opts.userFolders!], base: home, denied, store, rootsName: "the server's data folders" };
  }

  /**
   * Quotas of a user (not an administrator): 413 while their folder holds `quotaBytes` or more, 429 while
   * they have `maxJobsPerUser` jobs that have not finished. Checked in the same write transaction that
   * records the job, so parallel requests — to this or another server process on the store — cannot both
   * take the last place.
   */
  async function submitWithinQuota(req: Request, plan: unknown, submit: (maxActive?: number) => Promise<JobRecord>): Promise<JobRecord> {
    const u = opts.access?.user(req);
    if (!u || u.admin) return submit();
    const home = homeOf(req);
    if (home && quotaBytes < Infinity) {
      const used = folderBytes(home, quotaBytes);
      if (used >= quotaBytes) {
        throw new OgcException(413, 'disk-quota-exceeded',
          `your folder holds ${used} bytes, at or over its quota of ${quotaBytes} bytes: delete files from it before running more jobs`,
          { quotaBytes, usedBytes: used });
      }
    }
    if (maxJobsPerUser === Infinity) return submit();
    try {
      // The job manager counts and records in one transaction (see SubmitOptions.maxActive).
      return await submit(maxJobsPerUser);
    } catch (e) {
      if (!(e instanceof TooManyJobsError)) throw e;
      throw new OgcException(429, 'too-many-jobs',
        `you already have ${e.active} jobs accepted, running or paused, the most a user may have (${maxJobsPerUser}): wait for one to finish, or dismiss one with DELETE /jobs/{jobId}`,
        { limit: maxJobsPerUser, running: e.active });
    }
  }

  /** Jobs the request may see: all without access control; its own (administrators: all) with it. */
  function jobScope(req: Request): { owner?: string } {
    if (!opts.access) return {};
    const u = opts.access.user(req);
    if (!u) return { owner: '\u0000nobody' };
    return u.admin ? {} : { owner: u.id };
  }

  return { homeOf, policyFor, submitWithinQuota, jobScope, failure };
}
