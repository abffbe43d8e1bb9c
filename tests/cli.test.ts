import { spawn, spawnSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { afterAll, describe, expect, it } from 'vitest';
import { REPO_ROOT, sharedData } from './data.ts';

const cli = path.join(REPO_ROOT, 'apps/cli/bin/vantage.js');
const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-cli-'));
afterAll(() => fs.rmSync(tmp, { recursive: true, force: true }));

function vantage(...args: string[]): { code: number; stdout: string; stderr: string } {
  const r = spawnSync(process.execPath, [cli, ...args], { encoding: 'utf8', cwd: REPO_ROOT, maxBuffer: 1 << 26 });
  return { code: r.status ?? -1, stdout: r.stdout, stderr: r.stderr };
}

function json(...args: string[]): any {
  const r = vantage(...args, '--json');
  expect(r.stderr, r.stderr).not.toMatch(/Error|vantage:/);
  expect(r.code).toBe(0);
  return JSON.parse(r.stdout);
}

describe('vantage CLI', () => {
  it('--help lists the commands; serve starts the tile service on a store', async () => {
    const r = vantage('--help');
    expect(r.code).toBe(0);
    for (const c of ['info', 'generate', 'ingest', 'datasets', 'serve']) expect(r.stdout).toContain(c);
    const noStore = vantage('serve');
    expect(noStore.code).not.toBe(0);
    expect(noStore.stderr).toMatch(/--store/);
    const store = path.join(tmp, 'serve-store');
    json('ingest', sharedData('pdal/mvk-thin.las'), '--into', store, '--public');
    // Secure by default: a dataset ingested without --public is hidden until someone gets rights on it.
    json('ingest', sharedData('pdal/autzen-thin.las'), '--into', store);
    const add = spawnSync(process.execPath, [cli, 'user', 'add', 'ana', '--store', store, '--password-stdin', '--json'], { input: 'correct horse battery\n', encoding: 'utf8' });
    expect(add.status, add.stderr).toBe(0);
    expect(JSON.parse(add.stdout)).toMatchObject({ username: 'ana', role: 'user' });
    expect(json('access', 'autzen-thin', '--store', store, '--grant', 'ana=view')).toMatchObject({ public: false, grants: [{ level: 'view' }] });
    const token = json('token', 'create', 'ana', '--store', store).token as string;
    expect(token).toMatch(/^vt_/);
    const child = spawn(process.execPath, [cli, 'serve', '--store', store, '--port', '0', '--json'], { stdio: ['ignore', 'pipe', 'inherit'] });
    try {
      const url = await new Promise<string>((resolve, reject) => {
        let buf = '';
        child.stdout!.on('data', (d) => { buf += d; const m = /"url":\s*"([^"]+)"/.exec(buf); if (m) resolve(m[1]); });
        child.once('exit', (code) => reject(new Error(`serve exited with ${code}`)));
      });
      const res = await fetch(`${url}/api/datasets`);
      expect(res.status).toBe(200);
      const body = await res.json() as { datasets: { id: string; pointCount: number }[] };
      expect(body.datasets.map((d) => [d.id, d.pointCount])).toEqual([['mvk-thin', 6_280]]);
      expect((await fetch(`${url}/api/datasets/autzen-thin`)).status).toBe(404);
      const mine = await (await fetch(`${url}/api/datasets`, { headers: { authorization: `Bearer ${token}` } })).json() as { datasets: { id: string }[] };
      expect(mine.datasets.map((d) => d.id).sort()).toEqual(['autzen-thin', 'mvk-thin']);
    } finally {
      child.kill('SIGTERM');
      await new Promise((r) => child.once('exit', r));
    }
  });

  it('info prints header facts, CRS and class counts, as text and JSON', () => {
    const j = json('info', sharedData('pdal/autzen_trim.laz'));
    expect(j.pointCount).toBe(110_000);
    expect(j.pointFormat).toBe(3);
    expect(j.compressed).toBe(true);
    expect(j.classCounts).toEqual({ 1: 83_893, 2: 26_107 });
    expect(j.crs.source).toBe('wkt');
    const t = vantage('info', sharedData('pdal/las_with_several_extra_byte_bloc.laz'));
    expect(t.code).toBe(0);
    expect(t.stdout).toMatch(/points\s+697,721/);
    expect(t.stdout).toMatch(/EPSG:2154/);
    expect(t.stdout).toMatch(/Deviation\*/);
    const lone = json('info', sharedData('pdal/lone-star.laz'), '--no-counts');
    expect(lone.crs.epsg).toBe(4326);
    expect(lone.crs.warning).toMatch(/outside/);
    expect(lone.classCounts).toBeUndefined();
  });

  it('fails with a clear message and a non-zero code on bad input', () => {
    const bad = path.join(tmp, 'broken.las');
    fs.writeFileSync(bad, Buffer.alloc(100, 7));
    const r = vantage('info', bad);
    expect(r.code).toBe(1);
    expect(r.stderr).toMatch(/broken\.las/);
    expect(r.stderr).toMatch(/signature/i);
    expect(r.stderr).not.toMatch(/\n\s+at /); // no stack trace
    const missing = vantage('ingest', path.join(tmp, 'nope.laz'), '--into', path.join(tmp, 's'));
    expect(missing.code).toBe(1);
    expect(missing.stderr).toMatch(/nope\.laz: no such file/);
    expect(vantage('generate', '--points', 'lots').code).not.toBe(0);
    expect(vantage('ingest', sharedData('pdal/mvk-thin.las'), '--into', path.join(tmp, 's'), '--memory', 'huge').stderr).toMatch(/not a size/);
    expect(vantage('datasets', path.join(tmp, 'no-store')).stderr).toMatch(/No Vantage store/);
  });

  it('a file whose points contradict its header fails the ingest clearly, also when the workers read it', () => {
    // Max X at min X + 1 m: the decoded points lie outside the header bounds. A small --memory makes the
    // ingest use its worker pool, so the error crosses a thread.
    const bad = path.join(tmp, 'bad-bounds.laz');
    const b = fs.readFileSync(sharedData('pdal/las_with_several_extra_byte_bloc.laz'));
    b.writeDoubleLE(b.readDoubleLE(187) + 1, 179);
    fs.writeFileSync(bad, b);
    const store = path.join(tmp, 'bad-bounds-store');
    const r = vantage('ingest', bad, '--into', store, '--memory', '24M');
    expect(r.code).toBe(1);
    expect(r.stderr).toMatch(/bad-bounds\.laz: laz chunk \d+: corrupt LAZ chunk: .* outside the header bounds/);
    expect(r.stderr).not.toMatch(/\n\s+at /); // no stack trace
    expect(JSON.parse(vantage('datasets', store, '--json').stdout).datasets).toEqual([]);
  });

  it('generate → info → ingest → datasets, with two epochs and the change list', () => {
    const out = path.join(tmp, 'scene.laz');
    const g = json('generate', '--points', '1M', '--epochs', '2', '--seed', '7', '--out', out);
    expect(g.files).toHaveLength(2);
    const changes = JSON.parse(fs.readFileSync(g.changes, 'utf8'));
    expect(changes.map((c: { kind: string }) => c.kind).sort()).toEqual(['building-demolished', 'building-new', 'stockpile', 'trees-felled']);
    const i1 = json('info', g.files[0]);
    expect(i1.pointCount).toBe(1_000_000);
    expect(i1.pointFormat).toBe(7);
    expect(i1.crs.epsg).toBe(32632);
    for (const c of [2, 6, 5, 9]) expect(i1.classCounts[c]).toBeGreaterThan(0);
    const store = path.join(tmp, 'store');
    const ing = json('ingest', ...g.files, '--into', store, '--memory', '256M');
    expect(ing.datasets.map((d: { id: string }) => d.id)).toEqual(['scene-epoch1', 'scene-epoch2']);
    for (const d of ing.datasets) {
      expect(d.points).toBe(1_000_000);
      expect(d.bytesPerPoint).toBeGreaterThan(1);
      expect(d.bytesPerPoint).toBeLessThan(12);
    }
    const ds = json('datasets', store);
    expect(ds.datasets.map((d: { id: string; points: number }) => [d.id, d.points])).toEqual([['scene-epoch1', 1_000_000], ['scene-epoch2', 1_000_000]]);
    expect(ds.datasets[0].crs).toBe('EPSG:32632');
    const text = vantage('datasets', store);
    expect(text.stdout).toMatch(/scene-epoch1\s+1,000,000/);
    // --dataset joins files into one dataset.
    const joined = json('ingest', ...g.files, '--into', store, '--dataset', 'both-epochs');
    expect(joined.datasets[0].points).toBe(2_000_000);
  });

  it('a killed ingest (SIGKILL) leaves the store consistent and can be rerun', async () => {
    const file = path.join(tmp, 'kill.las');
    json('generate', '--points', '2M', '--out', file);
    const store = path.join(tmp, 'kill-store');
    json('ingest', sharedData('pdal/mvk-thin.las'), '--into', store);
    const child = spawn(process.execPath, [cli, 'ingest', file, '--into', store, '--json'], { stdio: 'ignore' });
    // Kill it once it has started writing its work folder.
    const t0 = Date.now();
    while (Date.now() - t0 < 20_000) {
      const work = fs.existsSync(path.join(store, 'tmp')) ? fs.readdirSync(path.join(store, 'tmp')) : [];
      if (work.some((w) => fs.existsSync(path.join(store, 'tmp', w, 'spill')))) break;
      await new Promise((r) => setTimeout(r, 20));
    }
    child.kill('SIGKILL');
    await new Promise((r) => child.once('exit', r));
    // The ingest process under the launcher notices within a second and ends too.
    const pids = () => fs.readdirSync(path.join(store, 'tmp')).map((w) => Number(w.split('-')[0]));
    const alive = (pid: number) => { try { process.kill(pid, 0); return true; } catch { return false; } };
    for (let i = 0; i < 100 && pids().some(alive); i++) await new Promise((r) => setTimeout(r, 50));
    const after = json('datasets', store);
    expect(after.datasets.map((d: { id: string }) => d.id)).toEqual(['mvk-thin']);
    expect(fs.readdirSync(path.join(store, 'tmp'))).toEqual([]); // leftovers of the dead process are gone
    const again = json('ingest', file, '--into', store);
    expect(again.datasets[0].points).toBe(2_000_000);
    expect(json('datasets', store).datasets.map((d: { id: string }) => d.id).sort()).toEqual(['kill', 'mvk-thin']);
  });

  it('keeps memory bounded: a 4x larger input than the --memory budget needs about the same memory', () => {
    const budget = 256 * 2 ** 20;
    const peak = (points: string): { points: number; peakRss: number; size: number } => {
      const file = path.join(tmp, `mem-${points}.las`);
      json('generate', '--points', points, '--out', file);
      const d = json('ingest', file, '--into', path.join(tmp, `mem-${points}`), '--memory', '256M').datasets[0];
      const size = fs.statSync(file).size;
      fs.rmSync(file);
      return { points: d.points, peakRss: d.peakRss, size };
    };
    const small = peak('3M');
    const big = peak('12M');
    expect(big.points).toBe(12_000_000);
    expect(big.size).toBeGreaterThan(1.5 * budget);
    // Baseline: the same command on a tiny file (runtime, modules, catalog).
    const base = json('ingest', sharedData('pdal/mvk-thin.las'), '--into', path.join(tmp, 'mem-base'), '--memory', '256M').datasets[0].peakRss;
    // Four times the points, not four times the memory; and the whole process (runtime included) within the budget.
    expect(big.peakRss).toBeLessThan(small.peakRss * 1.35);
    expect(big.peakRss).toBeLessThan(budget);
    expect(big.peakRss - base).toBeLessThan(big.size);
  });

  it('warns when --memory is below what an ingest needs, and still ingests', () => {
    const d = json('ingest', sharedData('pdal/mvk-thin.las'), '--into', path.join(tmp, 'mem-tiny'), '--memory', '64M').datasets[0];
    expect(d.points).toBe(6280);
    expect(d.warnings).toEqual([expect.stringMatching(/^--memory 64 MiB is below the \d+ MiB an ingest with \d+ workers? needs/)]);
  });
});
