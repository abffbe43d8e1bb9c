/**
 * A short run of the campaigns of tests/reliability (the full ones are `npm run fuzz`, `npm run crash-loop`,
 * `npm run bench:load`, results in docs/reliability.md): 300 mutated files and 100 mutated plans with a fixed
 * seed, every regression input under tests/fixtures/fuzz/, and 3 SIGKILLs of an ingest.
 */
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { ingestKills } from './reliability/crash-loop.ts';
import { listFixtures } from './reliability/fixtures.ts';
import { runApiCampaign } from './reliability/fuzz-api.ts';
import { prepareSeeds, replayFixtures, runFileCampaign, runPlanCampaign, type Prepared, type Tally } from './reliability/fuzz-files.ts';
import { CasePool } from './reliability/pool.ts';

const failures = (t: Tally) => [...t.failures.values()].map((f) => `${f.verdict.outcome}: ${f.verdict.detail} <- ${f.what}`);

describe('reliability smoke run', () => {
  let pool: CasePool;
  let seeds: Prepared[];
  beforeAll(async () => {
    seeds = await prepareSeeds();
    // A generous timeout: the CI machine runs other test files beside this one.
    pool = new CasePool({ workers: 2, timeoutMs: 10_000, retryTimeoutMs: 15_000 });
  });
  afterAll(async () => { await pool?.close(); });

  it('300 mutated LAS/LAZ/COPC files: the reader and `vantage info` give points or a clean error', async () => {
    const t = await runFileCampaign(pool, seeds, { cases: 300, seed: 1, save: false });
    expect(failures(t)).toEqual([]);
    expect(t.counts.ok + t.counts.error).toBe(300);
    expect(t.counts.ok).toBeGreaterThan(0);
    expect(t.counts.error).toBeGreaterThan(0);
  });

  it('100 mutated plans: validation names node and field, nothing else is thrown', async () => {
    const t = await runPlanCampaign(pool, { cases: 100, seed: 1, save: false });
    expect(failures(t)).toEqual([]);
    expect(t.counts.error).toBeGreaterThan(0);
  });

  it('every regression input of tests/fixtures/fuzz/ gives a clean outcome', async () => {
    const fixtures = listFixtures();
    const replayed = await replayFixtures(pool, fixtures, seeds);
    const bad = replayed.filter((r) => r.verdict.outcome === 'crash' || r.verdict.outcome === 'hang');
    expect(bad.map((r) => `${r.fixture.name}: ${r.verdict.outcome}: ${r.verdict.detail}`)).toEqual([]);
    if (fixtures.some((f) => f.kind === 'api')) {
      const api = await runApiCampaign({ cases: 0, seed: 1, save: false });
      expect(failures(api)).toEqual([]);
    }
  });

  it('3 SIGKILLs of `vantage ingest`: the store opens and lists only complete datasets', async () => {
    const dir = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-smoke-crash-'));
    try {
      const s = await ingestKills({ kills: 3, seed: 1, points: 100_000, dir });
      expect(s.violations).toEqual([]);
      expect(s.kills).toBe(3);
    } finally {
      fs.rmSync(dir, { recursive: true, force: true });
    }
  });
});
