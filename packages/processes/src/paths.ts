/**
 * File inputs of processes run over HTTP: every execution input whose node option is marked as a file
 * (`fileOption` of @vantage/pipeline) names a file on the server, so it must lie inside one of the allowed
 * data roots. A value is resolved (relative values
 * against `base`, default the first root), the real path of its parent folder is taken (symbolic links
 * followed; the file itself too when it exists and is a link) and the result must be inside the real path of
 * a root, not inside a denied path, and not inside the store folder other than its files area (the store's
 * own files — datasets, catalog, jobs and access databases — are the server's alone, whatever the roots).
 * Checked values are replaced by the absolute real path.
 *
 * Per-user folders: a user's policy has their own folder as its only root and base, so another user's files
 * are as unreachable as any file outside the roots — and refused before the file system is asked about
 * them, so the answer does not tell whether they exist.
 */
import fs from 'node:fs';
import path from 'node:path';
import type { ExceptionIssue } from './errors.ts';

export interface PathPolicy {
  /** Folders file inputs must lie in; missing folders are skipped (checked at every request). */
  roots: string[];
  /** Folder relative values resolve against. Default: the first root. */
  base?: string;
  /** Files or folders file inputs may never name, nor lie inside (e.g. the plan folders). */
  denied?: string[];
  /** The store folder: nothing inside it may be named except what lies in its `files` area (the users' folders). */
  store?: { dir: string; files: string };
  /** How the roots are named in messages, e.g. "your folder (files/alice)". Default "the server's data folders". */
  rootsName?: string;
}

const MAX_PATH = 4096;

function real(p: string): string | null {
  try {
    return fs.realpathSync(p);
  } catch {
    return null;
  }
}

/** Real path of p when it exists, else its parent's real path joined with its name, else p resolved. */
function realish(p: string): string {
  const abs = path.resolve(p);
  return real(abs) ?? (real(path.dirname(abs)) ? path.join(real(path.dirname(abs))!, path.basename(abs)) : abs);
}

export const within = (root: string, p: string): boolean => {
  const rel = path.relative(root, p);
  return rel === '' || (!rel.startsWith(`..${path.sep}`) && rel !== '..' && !path.isAbsolute(rel));
};

/** Checks the inputs named in `files` (the process's file inputs, e.g. ProcessCatalog.fileInputs) against the policy. */
export function checkPathInputs(
  inputs: Record<string, unknown>, files: Record<string, unknown>, policy: PathPolicy,
): { inputs: Record<string, unknown>; issues: ExceptionIssue[] } {
  const out: Record<string, unknown> = { ...inputs };
  const issues: ExceptionIssue[] = [];
  const keys = Object.keys(inputs).filter((k) => Object.hasOwn(files, k));
  if (!keys.length) return { inputs: out, issues };
  const roots = policy.roots.map((r) => real(path.resolve(r))).filter((r): r is string => r !== null);
  // As written and as real paths: a value is compared with both before the file system is asked about it.
  const named = [...new Set([...policy.roots.map((r) => path.resolve(r)), ...roots])];
  const denied = (policy.denied ?? []).map(realish);
  const both = (p: string) => [...new Set([path.resolve(p), realish(p)])];
  const store = policy.store ? both(policy.store.dir) : [];
  const open = policy.store ? both(policy.store.files) : [];
  const rootsName = policy.rootsName ?? "the server's data folders";
  const inStore = (p: string) => store.some((s) => within(s, p)) && !open.some((f) => within(f, p) && f !== p);
  for (const key of keys) {
    const v = inputs[key];
    const bad = (message: string) => issues.push({ path: `inputs.${key}`, input: key, message });
    if (typeof v !== 'string') { bad(`"${key}" must be a file path (a string)`); continue; }
    if (!v.length || v.length > MAX_PATH || v.includes('\0')) { bad(`"${key}" must be a file path of 1 to ${MAX_PATH} characters`); continue; }
    if (!roots.length) { bad(`"${key}": file inputs are not allowed on this server (it has no data folders)`); continue; }
    const storeRefusal = `"${key}": ${JSON.stringify(v)} is inside the store folder, whose datasets, catalog and databases only the server itself writes; name a file in ${rootsName}`;
    const outside = `"${key}": ${JSON.stringify(v)} is outside ${rootsName} (relative paths resolve in it; ".." may not leave it)`;
    const abs = path.resolve(policy.base ?? roots[0], v);
    if (inStore(abs)) { bad(storeRefusal); continue; }
    if (!named.some((r) => within(r, abs))) { bad(outside); continue; }
    const parent = real(path.dirname(abs));
    if (!parent) { bad(`"${key}": the folder of ${JSON.stringify(v)} does not exist on the server`); continue; }
    let full = path.join(parent, path.basename(abs));
    let isLink = false;
    try { isLink = fs.lstatSync(full).isSymbolicLink(); } catch { /* does not exist yet (an output) */ }
    if (isLink) {
      const target = real(full);
      if (!target) { bad(`"${key}": ${JSON.stringify(v)} is a dangling link`); continue; }
      full = target;
    }
    if (inStore(full)) { bad(storeRefusal); continue; }
    if (!roots.some((r) => within(r, full))) { bad(outside); continue; }
    if (roots.includes(full)) { bad(`"${key}": ${JSON.stringify(v)} is a folder, not a file`); continue; }
    if (denied.some((d) => within(d, full))) { bad(`"${key}": ${JSON.stringify(v)} is reserved by the server (process definitions)`); continue; }
    out[key] = full;
  }
  return { inputs: out, issues };
}

/**
 * Bytes of the files under a folder (their sizes; links are not followed): what a user's disk quota counts.
 * Stops counting once `stopAt` is passed (enough to refuse).
 */
export function folderBytes(dir: string, stopAt = Infinity): number {
  let total = 0;
  const stack = [dir];
  while (stack.length && total <= stopAt) {
    const d = stack.pop()!;
    let entries: fs.Dirent[];
    try { entries = fs.readdirSync(d, { withFileTypes: true }); } catch { continue; }
    for (const e of entries) {
      const p = path.join(d, e.name);
      if (e.isDirectory()) stack.push(p);
      else if (e.isFile()) { try { total += fs.statSync(p).size; } catch { /* removed meanwhile */ } }
    }
  }
  return total;
}
