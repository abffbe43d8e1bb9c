/**
 * File inputs of processes run over HTTP: every execution input whose name ends with ".path" names a file on
 * the server, so it must lie inside one of the allowed data roots. A value is resolved (relative values
 * against the first root), the real path of its parent folder is taken (symbolic links followed; the file
 * itself too when it exists and is a link) and the result must be inside the real path of a root and not
 * inside a denied path (store internals). Checked values are replaced by the absolute real path.
 */
import fs from 'node:fs';
import path from 'node:path';
import type { ExceptionIssue } from './errors.ts';

export interface PathPolicy {
  /** Folders file inputs must lie in; missing folders are skipped (checked at every request). */
  roots: string[];
  /** Files or folders file inputs may never name, nor lie inside (e.g. the store's databases). */
  denied?: string[];
}

export const isPathInput = (key: string): boolean => key.endsWith('.path');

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

const within = (root: string, p: string): boolean => {
  const rel = path.relative(root, p);
  return rel === '' || (!rel.startsWith(`..${path.sep}`) && rel !== '..' && !path.isAbsolute(rel));
};

export function checkPathInputs(inputs: Record<string, unknown>, policy: PathPolicy): { inputs: Record<string, unknown>; issues: ExceptionIssue[] } {
  const out: Record<string, unknown> = { ...inputs };
  const issues: ExceptionIssue[] = [];
  const keys = Object.keys(inputs).filter(isPathInput);
  if (!keys.length) return { inputs: out, issues };
  const roots = policy.roots.map((r) => real(path.resolve(r))).filter((r): r is string => r !== null);
  const denied = (policy.denied ?? []).map(realish);
  for (const key of keys) {
    const v = inputs[key];
    const bad = (message: string) => issues.push({ path: `inputs.${key}`, input: key, message });
    if (typeof v !== 'string') { bad(`"${key}" must be a file path (a string)`); continue; }
    if (!v.length || v.length > MAX_PATH || v.includes('\0')) { bad(`"${key}" must be a file path of 1 to ${MAX_PATH} characters`); continue; }
    if (!roots.length) { bad(`"${key}": file inputs are not allowed on this server (it has no data folders)`); continue; }
    const abs = path.resolve(roots[0], v);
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
    const root = roots.find((r) => within(r, full));
    if (!root) { bad(`"${key}": ${JSON.stringify(v)} is outside the server's data folders (relative paths are relative to the data folder; ".." may not leave it)`); continue; }
    if (roots.includes(full)) { bad(`"${key}": ${JSON.stringify(v)} names a data folder, not a file`); continue; }
    if (denied.some((d) => within(d, full))) { bad(`"${key}": ${JSON.stringify(v)} is reserved by the server (store catalog, job database, datasets or process definitions)`); continue; }
    out[key] = full;
  }
  return { inputs: out, issues };
}
