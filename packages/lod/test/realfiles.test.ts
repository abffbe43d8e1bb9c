/**
 * Ingest of files as they are found in the wild: stale header bounds (the cube grows, no point is dropped),
 * bounds far off or unusable, empty files, and files refused at the header (the process must end).
 */
import { spawnSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import zlib from 'node:zlib';
import { fileURLToPath } from 'node:url';
import { afterAll, describe, expect, it } from 'vitest';
import { createPointWriter, openPointFile } from '@vantage/las';
import { Store, type DatasetMeta } from '@vantage/store';
import { decodeNode, ingest, keyOrigin, type DatasetLayout } from '../src/index.ts';
import { patchF64, staleBoundsFile } from '../../las/test/fixtures.ts';
import { REPO_ROOT, sharedData } from '../../../tests/data.ts';

const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-lod-real-'));
const here = path.dirname(fileURLToPath(import.meta.url));
afterAll(() => fs.rmSync(tmp, { recursive: true, force: true }));
let seq = 0;
const fresh = (name: string): string => path.join(tmp, `${name}-${seq++}`);

/** Every stored point (as "X Y Z" on the grid), checking each lies in its node's cube. */
function storedPoints(store: Store, meta: DatasetMeta): string[] {
  const layout = { cubeMin: meta.cubeMin, cubeBits: meta.cubeBits } as DatasetLayout;
  const out: string[] = [];
  for (const n of store.nodes(meta.id)) {
    if (!n.numPoints) continue;
    const c = decodeNode(zlib.brotliDecompressSync(store.readNodePayload(meta.id, n)));
    const o = keyOrigin(layout, n.key), side = 2 ** (meta.cubeBits - n.level);
    for (let i = 0; i < c.count; i++) {
      const p = [c.X[i], c.Y[i], c.Z[i]];
      expect(p.every((v, a) => v >= o[a] && v < o[a] + side), `point ${p} in node ${n.key}`).toBe(true);
      out.push(p.join(' '));
    }
  }
  return out.sort();
}

async function sourcePoints(file: string): Promise<string[]> {
  const r = await openPointFile(file);
  const out: string[] = [];
  for await (const c of r.chunks()) for (let i = 0; i < c.count; i++) out.push(`${c.X[i]} ${c.Y[i]} ${c.Z[i]}`);
  await r.close();
  return out.sort();
}

describe('ingest: header bounds that lie', () => {
  for (const ext of ['.las', '.laz']) {
    it(`stale z minimum (${ext}): the cube grows to the real extent, every point is stored, the bounds are the true ones`, async () => {
      const f = await staleBoundsFile(path.join(tmp, `stale${ext}`), { chunk: 1000 });
      const storeDir = fresh('store');
      const seen: string[] = [];
      const res = await ingest(storeDir, [f.path], { id: 'stale', workers: 2, maxLeafPoints: 500, gridSize: 16, onWarning: (w) => seen.push(w) });
      const warning = `${f.path}: bounds: z min in header 100 is 41.2 above the lowest point (58.8): stale header bounds, the points are read all the same`;
      expect(res.warnings).toEqual([warning]);
      expect(seen).toEqual([warning]);
      const meta = res.dataset;
      expect(meta.pointCount).toBe(f.points);
      expect(meta.min[2]).toBeCloseTo(58.8, 6);
      const store = Store.open(storeDir);
      try {
        expect(storedPoints(store, meta)).toEqual(await sourcePoints(f.path));
      } finally {
        store.close();
      }
    });
  }

  it('bounds far off (a box nowhere near the points) and unusable bounds (NaN, zeros): every point is stored', async () => {
    const src = sharedData('pdal/mvk-thin.las');
    const edits: [string, (p: string) => void][] = [
      ['far', (p) => { for (const [at, v] of [[179, 1], [187, 0], [195, 1], [203, 0]] as const) patchF64(p, at, v); }],
      ['nan', (p) => { patchF64(p, 187, NaN); }],
      ['zeros', (p) => { for (let at = 179; at <= 219; at += 8) patchF64(p, at, 0); }],
    ];
    const want = await sourcePoints(src);
    for (const [name, edit] of edits) {
      const file = path.join(tmp, `mvk-${name}.las`);
      fs.copyFileSync(src, file);
      edit(file);
      const storeDir = fresh('store');
      const res = await ingest(storeDir, [file], { id: name, workers: 1, maxLeafPoints: 1000, gridSize: 16 });
      expect(res.warnings.join('\n')).toMatch(name === 'far' ? /x max in header 1 is 2049992.92 below the highest point/ : /header bounds are unusable/);
      const store = Store.open(storeDir);
      try {
        expect(res.dataset.pointCount).toBe(6280);
        expect(storedPoints(store, res.dataset)).toEqual(want);
      } finally {
        store.close();
      }
    }
  });
});

/** A valid LAS 1.2 file of 0 points. */
async function emptyLas(file: string): Promise<string> {
  const w = await createPointWriter(file, { pointFormat: 1, version: '1.2', scale: [0.01, 0.01, 0.01], offset: [0, 0, 0] });
  await w.close();
  return file;
}

describe('ingest: empty input', () => {
  it('a LAS file of 0 points is a dataset of 0 points: one empty root node (tile API: tests/realfiles.test.ts)', async () => {
    const file = await emptyLas(path.join(tmp, 'empty.las'));
    const storeDir = fresh('store');
    // In a child process: the hang this guards against spun without yielding, so no timer in this one could end it.
    const code = `const { ingest } = await import(${JSON.stringify(path.resolve(here, '../src/index.ts'))});` +
      `const r = await ingest(${JSON.stringify(storeDir)}, [${JSON.stringify(file)}], { id: 'empty', workers: 2 }); console.log(JSON.stringify(r.dataset));`;
    const r = spawnSync(process.execPath, ['--import', 'tsx', '--input-type=module', '-e', code], { encoding: 'utf8', timeout: 30_000, killSignal: 'SIGKILL' });
    expect(r.status, `ingest of an empty file: ${r.signal ? 'still running after 30 s' : r.stderr}`).toBe(0);
    expect(JSON.parse(r.stdout)).toMatchObject({ pointCount: 0, nodeCount: 1, depth: 0 });
    const store = Store.open(storeDir);
    try {
      expect(store.listDatasets().map((d) => d.id)).toEqual(['empty']);
      expect(store.nodes('empty')).toMatchObject([{ key: 'r', numPoints: 0, byteSize: 0, childMask: 0 }]);
    } finally {
      store.close();
    }
  });
});

const cli = path.join(REPO_ROOT, 'apps/cli/bin/vantage.js');
/** The CLI with a time limit, as tests/cli.test.ts runs it: a hang fails the test instead of stalling it. */
function vantage(timeoutMs: number, ...args: string[]): { code: number; stdout: string; stderr: string; ms: number } {
  const t0 = Date.now();
  const r = spawnSync(process.execPath, [cli, ...args], { encoding: 'utf8', cwd: REPO_ROOT, timeout: timeoutMs, killSignal: 'SIGKILL' });
  return { code: r.status ?? -1, stdout: r.stdout, stderr: r.stderr, ms: Date.now() - t0 };
}

describe('vantage ingest: errors end the process', () => {
  it('a header-level error (unknown PDRF, truncated header) or a bad --dataset id: non-zero exit within seconds, one line', () => {
    const src = fs.readFileSync(sharedData('pdal/mvk-thin.las'));
    const pdrf = path.join(tmp, 'BADPDRF.las');
    fs.writeFileSync(pdrf, Buffer.concat([src.subarray(0, 104), Buffer.from([11]), src.subarray(105)]));
    const trunc = path.join(tmp, 'TRUNC.las');
    fs.writeFileSync(trunc, src.subarray(0, 150));
    const store = fresh('store');
    for (const [args, names] of [[[pdrf], 'BADPDRF.las'], [[trunc], 'TRUNC.las'], [[sharedData('pdal/mvk-thin.las'), '--dataset', 'Bad Id!'], 'Bad Id!']] as const) {
      const r = vantage(20_000, 'ingest', ...args, '--into', store);
      expect(r.code, r.stderr).toBeGreaterThan(0);
      expect(r.ms).toBeLessThan(15_000);
      const lines = r.stderr.trim().split('\n');
      expect(lines, r.stderr).toHaveLength(1);
      expect(lines[0]).toContain(names);
    }
  });
});
