/**
 * Regression inputs of the campaigns (tests/fixtures/fuzz/): one JSON file per input that once crashed or
 * hung, replayed by tests/reliability.smoke.test.ts. A file case made from a generated seed carries its
 * bytes next to it (`<name>.las|.laz`); one made from a real sample keeps only the recipe (seed name and
 * edits), since real data never goes into the repository, and is replayed where ../shared/data exists.
 */
import crypto from 'node:crypto';
import fs from 'node:fs';
import path from 'node:path';
import { REPO_ROOT } from '../data.ts';
import type { Edit } from './mutate.ts';
import type { Verdict } from './verdict.ts';

/** VANTAGE_FUZZ_FIXTURES points a trial run elsewhere. */
export const FIXTURE_DIR = process.env.VANTAGE_FUZZ_FIXTURES ?? path.join(REPO_ROOT, 'tests/fixtures/fuzz');

export type Fixture =
  | { kind: 'file'; seed: string; what: string; edits: Edit[]; file?: string }
  | { kind: 'plan'; what: string; plan: string; settings: string[] }
  | { kind: 'api'; what: string; method: string; path: string; contentType?: string; auth: 'token' | 'session' | 'none'; bodyHex: string };

export type StoredFixture = Fixture & { name: string; found: { date: string; verdict: Verdict } };

/** A failure's signature: its class and message with numbers and paths blanked, so one defect is saved once. */
export function signature(kind: string, v: Verdict): string {
  // The class of the failure, not its instance: what the user was shown (after "vantage:"), quoted values,
  // paths and numbers are left out, and at most three ": "-separated levels kept.
  const d = v.detail.split(/ ?vantage: /)[0]!.replace(/'[^']*'|"[^"]*"/g, 'Q').replace(/\/[^\s:'"]+/g, 'PATH')
    .replace(/-?\d+(\.\d+)?(e[+-]?\d+)?/gi, 'N').split(': ').slice(0, 3).join(': ').slice(0, 160);
  return `${kind}:${v.outcome}:${d}`;
}

export function listFixtures(): StoredFixture[] {
  if (!fs.existsSync(FIXTURE_DIR)) return [];
  return fs.readdirSync(FIXTURE_DIR).filter((f) => f.endsWith('.json')).sort()
    .map((f) => ({ ...JSON.parse(fs.readFileSync(path.join(FIXTURE_DIR, f), 'utf8')), name: f.replace(/\.json$/, '') }));
}

/** Saves a failing input; returns its name (existing names are kept: a signature is saved once). */
export function saveFixture(f: Fixture, verdict: Verdict, bytes?: Uint8Array, ext?: string): string {
  fs.mkdirSync(FIXTURE_DIR, { recursive: true });
  const sig = signature(f.kind, verdict);
  const name = `${f.kind}-${verdict.outcome}-${crypto.createHash('sha1').update(sig).digest('hex').slice(0, 10)}`;
  const json = path.join(FIXTURE_DIR, `${name}.json`);
  if (fs.existsSync(json)) return name;
  const body: Record<string, unknown> = { ...f, found: { date: new Date().toISOString(), verdict } };
  if (bytes && ext) {
    fs.writeFileSync(path.join(FIXTURE_DIR, `${name}${ext}`), bytes);
    body.file = `${name}${ext}`;
  }
  fs.writeFileSync(json, `${JSON.stringify(body, null, 2)}\n`);
  return name;
}
