/**
 * The commands on files as they are found in the wild (stale header bounds): `vantage info` reports the
 * true bounds and warns, `vantage run` reads every point; and empty files, a dataset of 0 points.
 * Ingest itself: packages/lod/test/realfiles.test.ts.
 */
import { spawnSync } from 'node:child_process';
import fs from 'node:fs';
import http from 'node:http';
import os from 'node:os';
import path from 'node:path';
import express from 'express';
import { afterAll, describe, expect, it } from 'vitest';
import { createPointWriter, openPointFile } from '@vantage/las';
import { Store } from '@vantage/store';
import { createTileRouter } from '@vantage/tiles';
import { staleBoundsFile } from '../packages/las/test/fixtures.ts';
import { REPO_ROOT } from './data.ts';

const cli = path.join(REPO_ROOT, 'apps/cli/bin/vantage.js');
const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-realfiles-'));
afterAll(() => fs.rmSync(tmp, { recursive: true, force: true }));

function vantage(timeoutMs: number, ...args: string[]): { code: number; stdout: string; stderr: string } {
  const r = spawnSync(process.execPath, [cli, ...args], { encoding: 'utf8', cwd: REPO_ROOT, timeout: timeoutMs, killSignal: 'SIGKILL', maxBuffer: 1 << 26 });
  return { code: r.status ?? -1, stdout: r.stdout, stderr: r.stderr };
}

describe('stale header bounds (low noise below the header z minimum, LAS 1.2)', () => {
  for (const ext of ['.las', '.laz']) {
    it(`vantage info (${ext}) reports the true bounds and a warning naming the file, axis and amount`, async () => {
      const f = await staleBoundsFile(path.join(tmp, `stale${ext}`), { chunk: 1000 });
      const r = vantage(30_000, 'info', f.path, '--json');
      expect(r.code, r.stderr).toBe(0);
      const d = JSON.parse(r.stdout);
      expect(d.pointCount).toBe(f.points);
      expect(d.min[2]).toBe(100); // the header's own
      expect(d.bounds.min[2]).toBeCloseTo(58.8, 6);
      expect(d.warnings).toEqual([`${f.path}: bounds: z min in header 100 is 41.2 above the lowest point (58.8): stale header bounds, the points are read all the same`]);
      const text = vantage(30_000, 'info', f.path);
      expect(text.code).toBe(0);
      expect(text.stdout).toMatch(/z 58\.80 … 109\.99/);
      expect(text.stdout).toContain('z min in header 100 is 41.2 above the lowest point');
    });
  }

  it('vantage run pipelines/outliers.json reads and writes every point of a stale-bounds LAZ file', async () => {
    const f = await staleBoundsFile(path.join(tmp, 'stale-run.laz'), { chunk: 1000 });
    const out = path.join(tmp, 'stale-run-out.las');
    const r = vantage(120_000, 'run', 'pipelines/outliers.json', '--workers', '2', '--set', `read.path=${f.path}`, '--set', `write.path=${out}`, '--json');
    expect(r.code, r.stderr).toBe(0);
    const o = await openPointFile(out);
    let n = 0, low = Infinity;
    for await (const c of o.chunks()) for (let i = 0; i < c.count; i++, n++) low = Math.min(low, c.Z[i] * o.header.scale[2] + o.header.offset[2]);
    await o.close();
    expect(n).toBe(f.points);
    expect(low).toBeCloseTo(58.8, 6);
    // The run says what it read past: the warning names the file, the axis and by how much.
    const warning = `${f.path}: bounds: z min in header 100 is 41.2 above the lowest point (58.8): stale header bounds, the points are read all the same`;
    expect(JSON.parse(r.stdout).results.read.warnings).toEqual([warning]);
    const text = vantage(120_000, 'run', 'pipelines/outliers.json', '--workers', '1', '--set', `read.path=${f.path}`, '--set', `write.path=${out}`);
    expect(text.code, text.stderr).toBe(0);
    expect(text.stdout).toContain(`read: warning: ${warning}`);
  });
});

describe('empty input', () => {
  it('vantage ingest of a LAS file of 0 points exits with a dataset of 0 points, which the tile API serves', async () => {
    const file = path.join(tmp, 'empty.las');
    const w = await createPointWriter(file, { pointFormat: 1, version: '1.2', scale: [0.01, 0.01, 0.01], offset: [0, 0, 0] });
    await w.close();
    const storeDir = path.join(tmp, 'empty-store');
    const r = vantage(30_000, 'ingest', file, '--into', storeDir, '--json');
    expect(r.code, r.stderr || 'still running after 30 s').toBe(0);
    expect(JSON.parse(r.stdout)).toMatchObject({ datasets: [{ id: 'empty', points: 0, nodes: 1 }] });
    const store = Store.open(storeDir);
    const server = http.createServer(express().use(createTileRouter(store)));
    try {
      await new Promise<void>((ok) => server.listen(0, '127.0.0.1', ok));
      const base = `http://127.0.0.1:${(server.address() as { port: number }).port}/api/datasets`;
      expect((await (await fetch(base)).json()).datasets).toMatchObject([{ id: 'empty' }]);
      expect((await fetch(`${base}/empty`)).status).toBe(200);
      const h = await fetch(`${base}/empty/hierarchy`);
      expect(h.status).toBe(200);
      const hier = await h.json();
      expect(hier.nodes).toMatchObject([{ key: 'r' }]);
      expect((await fetch(`${base}/empty/v/${hier.version}/nodes/r`)).status).toBe(204);
    } finally {
      await new Promise((ok) => server.close(ok));
      store.close();
    }
  });
});
