/**
 * The file and plan parts of `npm run fuzz`: mutated LAS/LAZ/COPC files through the reader and `vantage
 * info`, mutated pipeline plans through plan validation, both in the worker threads of a CasePool. Case i of
 * seed s is always the same input (its generator is seeded with s and i), so a run can be repeated.
 */
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { REPO_ROOT } from '../data.ts';
import { rng } from '../random.ts';
import { FIXTURE_DIR, saveFixture, signature, type StoredFixture } from './fixtures.ts';
import { mutateJson } from './json-mutate.ts';
import { applyEdits, layoutOf, mutate, type Edit, type Layout } from './mutate.ts';
import type { CaseResult, CasePool } from './pool.ts';
import { allSeeds, type Seed } from './seeds.ts';
import type { Outcome, Verdict } from './verdict.ts';

/** Tally of one campaign part. */
export class Tally {
  readonly counts: Record<Outcome, number> = { ok: 0, error: 0, crash: 0, hang: 0 };
  readonly times: number[] = [];
  slow = 0;
  /** signature → first example. */
  readonly failures = new Map<string, { count: number; what: string; verdict: Verdict; fixture?: string }>();
  /** The slowest cases and those during which a worker's memory grew most (what, ms, bytes). */
  readonly slowest: { what: string; ms: number }[] = [];
  readonly hungriest: { what: string; memory: number }[] = [];
  add(r: CaseResult, what = ''): void {
    this.counts[r.verdict.outcome]++;
    this.times.push(r.ms);
    if (r.slow) this.slow++;
    const keep = <T>(a: T[], x: T, by: (t: T) => number) => { a.push(x); a.sort((p, q) => by(q) - by(p)); a.length = Math.min(a.length, 3); };
    if (what && (this.slowest.length < 3 || r.ms > this.slowest[2]!.ms)) keep(this.slowest, { what, ms: r.ms }, (t) => t.ms);
    if (what && r.grew !== undefined && (this.hungriest.length < 3 || r.grew > this.hungriest[2]!.memory)) keep(this.hungriest, { what, memory: r.grew }, (t) => t.memory);
  }
  get total(): number { return this.times.length; }
  get failed(): number { return this.counts.crash + this.counts.hang; }
  quantile(q: number): number {
    const t = Float64Array.from(this.times).sort();
    return t.length ? t[Math.min(t.length - 1, Math.floor(q * t.length))]! : 0;
  }
}

export interface Prepared { seed: Seed; layout: Layout }

export async function prepareSeeds(opts: { real?: boolean } = {}): Promise<Prepared[]> {
  const seeds = await allSeeds(opts);
  const dir = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-layout-'));
  try {
    const out: Prepared[] = [];
    for (const s of seeds) {
      const f = path.join(dir, `seed${s.ext}`);
      fs.writeFileSync(f, s.bytes);
      out.push({ seed: s, layout: await layoutOf(f, s.bytes.length) });
    }
    return out;
  } finally {
    fs.rmSync(dir, { recursive: true, force: true });
  }
}

/** Mixes the campaign seed and the case index into the seed of that case's generator. */
const caseRng = (seed: number, i: number, salt: number) => rng((Math.imul(seed, 0x9e3779b1) ^ Math.imul(i + 1, 0x85ebca6b) ^ salt) >>> 0);

/** Which seed and edits case i uses: a quarter of the cases on real-derived seeds when there are any. */
export function fileCase(seeds: Prepared[], seed: number, i: number): { p: Prepared; what: string; edits: Edit[] } {
  const r = caseRng(seed, i, 0x1f);
  const gen = seeds.filter((s) => !s.seed.real), real = seeds.filter((s) => s.seed.real);
  const pool = real.length && r() < 0.25 ? real : gen;
  const p = pool[Math.floor(r() * pool.length)]!;
  const m = mutate(p.seed.bytes, p.layout, r);
  return { p, what: m.what, edits: m.edits };
}

/**
 * Smaller input that fails the same way: drop edits one at a time, then cut the file shorter (halving the
 * cut while it still fails). At most ~20 extra runs.
 */
async function minimise(pool: CasePool, p: Prepared, edits: Edit[], outcome: Outcome): Promise<{ edits: Edit[]; bytes: Uint8Array }> {
  const fails = async (e: Edit[]) => (await pool.run({ kind: 'file', ext: p.seed.ext, bytes: applyEdits(p.seed.bytes, e) })).verdict.outcome === outcome;
  let cur = edits;
  for (let k = cur.length - 1; k >= 0 && cur.length > 1; k--) {
    const fewer = cur.filter((_, j) => j !== k);
    if (await fails(fewer)) cur = fewer;
  }
  let len = applyEdits(p.seed.bytes, cur).length;
  for (let step = Math.floor(len / 2), tries = 0; step >= 16 && tries < 12; tries++) {
    const shorter = [...cur.filter((e) => e.op !== 'truncate'), { op: 'truncate' as const, len: len - step }];
    if (await fails(shorter)) { cur = shorter; len -= step; } else step = Math.floor(step / 2);
  }
  return { edits: cur, bytes: applyEdits(p.seed.bytes, cur) };
}

export interface CampaignOptions {
  cases: number;
  seed: number;
  /** Save failing inputs as regression fixtures (default true). */
  save?: boolean;
  /** Called every few seconds with the cases done. */
  onProgress?: (done: number) => void;
}

async function drive(n: number, inflight: number, one: (i: number) => Promise<void>, onProgress?: (d: number) => void): Promise<void> {
  let next = 0, done = 0, last = performance.now();
  await Promise.all(Array.from({ length: Math.max(1, inflight) }, async () => {
    while (next < n) {
      const i = next++;
      await one(i);
      done++;
      if (onProgress && performance.now() - last > 5_000) { last = performance.now(); onProgress(done); }
    }
  }));
}

export async function runFileCampaign(pool: CasePool, seeds: Prepared[], o: CampaignOptions & { from?: number; dump?: string }): Promise<Tally> {
  const t = new Tally();
  await drive(o.cases, 6, async (j) => {
    const i = j + (o.from ?? 0);
    const c = fileCase(seeds, o.seed, i);
    if (o.dump) fs.writeFileSync(path.join(o.dump, `case-${i}${c.p.seed.ext}`), applyEdits(c.p.seed.bytes, c.edits));
    const r = await pool.run({ kind: 'file', ext: c.p.seed.ext, bytes: applyEdits(c.p.seed.bytes, c.edits) });
    t.add(r, `${c.p.seed.name}: ${c.what} (case ${i})`);
    if (r.verdict.outcome !== 'crash' && r.verdict.outcome !== 'hang') return;
    const sig = signature('file', r.verdict);
    const f = t.failures.get(sig);
    if (f) { f.count++; return; }
    const entry: { count: number; what: string; verdict: Verdict; fixture?: string } = { count: 1, what: `${c.p.seed.name}: ${c.what} (case ${i})`, verdict: r.verdict };
    t.failures.set(sig, entry);
    if (o.save === false) return;
    const small = await minimise(pool, c.p, c.edits, r.verdict.outcome);
    entry.fixture = saveFixture({ kind: 'file', seed: c.p.seed.name, what: entry.what, edits: small.edits }, r.verdict,
      c.p.seed.real ? undefined : small.bytes, c.p.seed.ext);
  }, o.onProgress);
  return t;
}

/** Plan cases: random JSON mutations of pipelines/outliers.json (and of `--set` overrides). */
export async function runPlanCampaign(pool: CasePool, o: CampaignOptions): Promise<Tally> {
  const base = JSON.parse(fs.readFileSync(path.join(REPO_ROOT, 'pipelines/outliers.json'), 'utf8'));
  const t = new Tally();
  await drive(o.cases, 6, async (i) => {
    const r0 = caseRng(o.seed, i, 0x2e);
    const m = mutateJson(base, r0);
    const settings = r0() < 0.2 ? [pickSetting(r0)] : [];
    const plan = m.text;
    const r = await pool.run({ kind: 'plan', plan, settings });
    t.add(r, `${m.what} (case ${i})`);
    if (r.verdict.outcome !== 'crash' && r.verdict.outcome !== 'hang') return;
    const sig = signature('plan', r.verdict);
    const f = t.failures.get(sig);
    if (f) { f.count++; return; }
    const entry: { count: number; what: string; verdict: Verdict; fixture?: string } = { count: 1, what: `${m.what} (case ${i})`, verdict: r.verdict };
    t.failures.set(sig, entry);
    if (o.save !== false && plan.length < 64 * 1024) entry.fixture = saveFixture({ kind: 'plan', what: entry.what, plan, settings }, r.verdict);
  }, o.onProgress);
  return t;
}

function pickSetting(r: () => number): string {
  const keys = ['read.path', 'outliers.k', 'outliers.multiplier', 'write.path', 'nope.x', 'outliers', '.k', 'outliers.k.deep', '=1', 'outliers.__proto__'];
  const vals = ['1', '-1', '1e309', '"x"', '{"a":1}', '[1,2]', 'null', 'true', '', 'x'.repeat(1000), '{', '0x10'];
  return `${keys[Math.floor(r() * keys.length)]}=${vals[Math.floor(r() * vals.length)]}`;
}

/** Replays the file and plan fixtures; those made from real samples only when the sample is there. */
export async function replayFixtures(pool: CasePool, fixtures: StoredFixture[], seeds?: Prepared[]): Promise<{ fixture: StoredFixture; verdict: Verdict }[]> {
  const out: { fixture: StoredFixture; verdict: Verdict }[] = [];
  for (const f of fixtures) {
    if (f.kind === 'plan') {
      out.push({ fixture: f, verdict: (await pool.run({ kind: 'plan', plan: f.plan, settings: f.settings })).verdict });
    } else if (f.kind === 'file') {
      let bytes: Uint8Array | undefined;
      const ext = f.file ? path.extname(f.file) : f.seed.endsWith('.laz') ? '.laz' : '.las';
      if (f.file) bytes = new Uint8Array(fs.readFileSync(path.join(FIXTURE_DIR, f.file)));
      else {
        const s = seeds?.find((x) => x.seed.name === f.seed);
        if (s) bytes = applyEdits(s.seed.bytes, f.edits);
      }
      if (bytes) out.push({ fixture: f, verdict: (await pool.run({ kind: 'file', ext, bytes })).verdict });
    }
  }
  return out;
}
