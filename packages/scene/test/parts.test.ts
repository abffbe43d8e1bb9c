import { execFileSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { afterAll, describe, expect, it } from 'vitest';
import { SCENE_PART_POINTS, generateScene, generateScenePart, sceneParts, type SceneOptions } from '../src/index.ts';
import type { PointChunk } from '../../las/src/types.ts';
import { hashChunks } from './helpers.ts';

const repo = path.resolve(path.dirname(fileURLToPath(import.meta.url)), '../../..');
const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-scene-parts-'));
afterAll(() => fs.rmSync(tmp, { recursive: true, force: true }));

/** A chunk's arrays cut to its count (a reused chunk's may be longer). */
function* trimmed(chunks: Iterable<PointChunk>): Generator<PointChunk> {
  for (const c of chunks) {
    const cut = <T extends { subarray(a: number, b: number): T }>(a: T): T => a.subarray(0, c.count);
    yield { count: c.count, X: cut(c.X), Y: cut(c.Y), Z: cut(c.Z), attributes: Object.fromEntries(Object.entries(c.attributes).map(([k, a]) => [k, cut(a as Uint8Array)])) };
  }
}

/** All parts of a scene, generated in the given order, hashed in part order. */
function partHashes(opts: SceneOptions, partPoints: number, order: number[], chunkSize?: number, reuse?: boolean): { count: number; hash: string }[] {
  const out: { count: number; hash: string }[] = [];
  for (const i of order) {
    const { count, hash } = hashChunks(trimmed(generateScenePart(opts, i, partPoints, chunkSize, reuse)));
    out[i] = { count, hash };
  }
  return out;
}

describe('scene: generated in parts', () => {
  it('the generator before parts existed gives what generateScene gives now (vantage generate and the demo unchanged)', async () => {
    // The scene sources of the commit before the parts were added, imported beside today's: every existing caller's points.
    const before = '419c747';
    const dir = path.join(tmp, 'before');
    fs.mkdirSync(dir);
    for (const f of ['generate.ts', 'index.ts', 'model.ts', 'noise.ts', 'rng.ts']) {
      fs.writeFileSync(path.join(dir, f), execFileSync('git', ['show', `${before}:packages/scene/src/${f}`], { cwd: repo, encoding: 'utf8' }));
    }
    const old = await import(path.join(dir, 'index.ts')) as typeof import('../src/index.ts');
    for (const opts of [
      { points: 1 }, { points: 1_000, seed: 3 }, { points: 150_000, seed: 7, epoch: 2 as const },
      // the demo (scripts/start.sh): 2 M points, both epochs
      { points: 2_000_000 }, { points: 2_000_000, epoch: 2 as const },
    ]) {
      expect(hashChunks(generateScene(opts)), JSON.stringify(opts)).toEqual(hashChunks(old.generateScene(opts)));
    }
  }, 120_000);

  it('a scene of at most one part is one part: the same points as generateScene', () => {
    const opts = { points: 120_000, seed: 4 };
    expect(sceneParts(opts, 120_000)).toEqual([{ index: 0, first: 0, points: 120_000 }]);
    expect(sceneParts({ points: 1_000 })).toHaveLength(1);
    expect(hashChunks(generateScenePart(opts, 0, 120_000))).toEqual(hashChunks(generateScene(opts)));
  });

  it('parts add up to the exact count and are the same in any order, chunk size and thread', () => {
    const opts = { points: 400_000, seed: 5 };
    const parts = sceneParts(opts, 100_000);
    expect(parts.length).toBe(4);
    expect(parts.reduce((s, p) => s + p.points, 0)).toBe(400_000);
    for (let i = 1; i < parts.length; i++) expect(parts[i]!.first).toBe(parts[i - 1]!.first + parts[i - 1]!.points);
    // each part near its share: a part's sampling adapts to its own count
    for (const p of parts) expect(Math.abs(p.points - 100_000)).toBeLessThan(20_000);
    const inOrder = partHashes(opts, 100_000, [0, 1, 2, 3]);
    expect(inOrder.map((h) => h.count)).toEqual(parts.map((p) => p.points));
    expect(new Set(inOrder.map((h) => h.hash)).size).toBe(4);
    // another order and chunk size; a part generated after another scene's parts (the per-thread plan is rebuilt)
    hashChunks(generateScenePart({ points: 300_000, seed: 9 }, 1, 100_000));
    expect(partHashes(opts, 100_000, [3, 1, 0, 2], 7_777)).toEqual(inOrder);
    // reused chunks give the same points
    expect(partHashes(opts, 100_000, [2, 0, 3, 1], 50_000, true)).toEqual(inOrder);
    // other seeds and epochs differ
    expect(hashChunks(generateScenePart({ ...opts, epoch: 2 }, 0, 100_000)).hash).not.toBe(inOrder[0]!.hash);
  });

  it('the parts of a large scene are planned without generating it, about SCENE_PART_POINTS each', () => {
    const parts = sceneParts({ points: 1_000_000_000 });
    expect(parts.length).toBe(Math.ceil(1e9 / SCENE_PART_POINTS));
    expect(parts.reduce((s, p) => s + p.points, 0)).toBe(1_000_000_000);
    for (const p of parts) expect(Math.abs(p.points / SCENE_PART_POINTS - 1)).toBeLessThan(0.1);
  }, 60_000);

  it('bad part arguments are refused, naming them', () => {
    expect(() => sceneParts({ points: 10 }, 0)).toThrow(/partPoints/);
    expect(() => [...generateScenePart({ points: 1000 }, 3, 500)]).toThrow(/part must be 0…1, got 3/);
    expect(() => [...generateScenePart({ points: 1000 }, 0, 500, 0)]).toThrow(/chunkSize/);
  });
});
