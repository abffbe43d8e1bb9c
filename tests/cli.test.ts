import { spawn, spawnSync, type ChildProcess } from 'node:child_process';
import fs from 'node:fs';
import http from 'node:http';
import os from 'node:os';
import path from 'node:path';
import { afterAll, describe, expect, it } from 'vitest';
import { REPO_ROOT, sharedData } from './data.ts';

const cli = path.join(REPO_ROOT, 'apps/cli/bin/vantage.js');
const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-cli-'));
afterAll(() => fs.rmSync(tmp, { recursive: true, force: true }));

function vantage(...args: string[]): { code: number; stdout: string; stderr: string } {
  return vantageWith({}, ...args);
}

/** The CLI with extra environment variables and a time limit (a hang fails the test instead of stalling it). */
function vantageWith(o: { env?: Record<string, string>; timeoutMs?: number }, ...args: string[]): { code: number; stdout: string; stderr: string; ms: number } {
  const t0 = Date.now();
  const r = spawnSync(process.execPath, [cli, ...args], {
    encoding: 'utf8', cwd: REPO_ROOT, maxBuffer: 1 << 26, env: { ...process.env, ...o.env }, timeout: o.timeoutMs, killSignal: 'SIGKILL',
  });
  return { code: r.status ?? -1, stdout: r.stdout, stderr: r.stderr, ms: Date.now() - t0 };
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

  it('a file whose points lie outside its header bounds is ingested whole with a warning, also when the workers read it', () => {
    // Max X at min X + 1 m: the decoded points lie outside the header bounds (stale bounds are read, not
    // taken for corruption). A small --memory makes the ingest use its worker pool.
    const bad = path.join(tmp, 'bad-bounds.laz');
    const b = fs.readFileSync(sharedData('pdal/las_with_several_extra_byte_bloc.laz'));
    b.writeDoubleLE(b.readDoubleLE(187) + 1, 179);
    fs.writeFileSync(bad, b);
    const store = path.join(tmp, 'bad-bounds-store');
    const r = vantage('ingest', bad, '--into', store, '--memory', '24M');
    expect(r.code, r.stderr).toBe(0);
    expect(r.stderr).toMatch(/warning: .*bad-bounds\.laz: bounds: x max in header \S+ is \S+ below the highest point/);
    expect(JSON.parse(vantage('datasets', store, '--json').stdout).datasets).toMatchObject([{ points: 697721 }]);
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

/** A LAZ file whose first chunk holds fewer points than its chunk table says (generated, then patched). */
function corruptLaz(name: string): string {
  const file = path.join(tmp, name);
  json('generate', '--points', '120k', '--out', file);
  const b = fs.readFileSync(file);
  // Layered LAZ (PDRF 7): each chunk starts with its first point raw, then its U32 point count.
  const at = b.readUInt32LE(96) + 8 + b.readUInt16LE(105);
  b.writeUInt32LE(b.readUInt32LE(at) - 1000, at);
  fs.writeFileSync(file, b);
  return file;
}

/**
 * What a user must see when a command fails: a short message naming the file, never a stack or library
 * source. The error is one line, the last; `vantage run` may print progress lines before it.
 */
function expectOneLineError(r: { code: number; stderr: string }, names: string, o: { progress?: boolean } = {}): void {
  expect(r.code, r.stderr.slice(0, 2000)).not.toBe(0);
  expect(r.code).toBeGreaterThan(0);
  expect(r.stderr.length, r.stderr.slice(0, 2000)).toBeLessThan(500);
  expect(r.stderr).not.toMatch(/^\s+at /m);
  expect(r.stderr).not.toMatch(/function\s*\(/);
  const lines = r.stderr.trim().split('\n');
  if (!o.progress) expect(lines, r.stderr).toHaveLength(1);
  expect(lines.filter((l) => l.startsWith('vantage: ')), r.stderr).toHaveLength(1);
  expect(lines.at(-1)).toContain(names);
}

interface Exit { code: number | null; signal: NodeJS.Signals | null; ms: number }
function exitOf(child: ChildProcess, limitMs: number, from = Date.now()): Promise<Exit> {
  return new Promise((resolve, reject) => {
    const t = setTimeout(() => { child.kill('SIGKILL'); reject(new Error(`still running ${limitMs} ms after the signal`)); }, limitMs);
    child.once('exit', (code, signal) => { clearTimeout(t); resolve({ code, signal, ms: Date.now() - from }); });
  });
}

/** `vantage serve … --json` on a free port; resolves once it printed its URL. */
async function serve(...args: string[]): Promise<{ child: ChildProcess; url: string; out: { url: string; created?: boolean }; stderr: () => string }> {
  const child = spawn(process.execPath, [cli, 'serve', '--port', '0', '--json', ...args], { stdio: ['ignore', 'pipe', 'pipe'] });
  let err = '';
  child.stderr!.on('data', (d) => { err += d; });
  const out = await new Promise<{ url: string; created?: boolean }>((resolve, reject) => {
    let buf = '';
    child.stdout!.on('data', (d) => { buf += d; try { resolve(JSON.parse(buf)); } catch { /* not complete yet */ } });
    child.once('exit', (code) => reject(new Error(`serve exited with ${code}: ${err}`)));
  });
  return { child, url: out.url, out, stderr: () => err };
}

/** Wait until `cond` holds (polling), at most `ms`. */
async function until(cond: () => boolean, ms: number): Promise<void> {
  const t0 = Date.now();
  while (!cond()) {
    if (Date.now() - t0 > ms) throw new Error('timed out waiting');
    await new Promise((r) => setTimeout(r, 10));
  }
}

describe('vantage CLI lifecycle: errors, signals, stores', () => {
  it('a corrupt LAZ file fails run, info and ingest with one line naming the file (no stack, no library source)', () => {
    const bad = corruptLaz('BAD.laz');
    const run = vantageWith({ timeoutMs: 60_000 }, 'run', 'pipelines/outliers.json', '--workers', '2', '--set', `read.path=${bad}`, '--set', `write.path=${path.join(tmp, 'x.las')}`);
    expectOneLineError(run, 'BAD.laz', { progress: true });
    expect(fs.readdirSync(tmp).filter((f) => f.startsWith('x.las'))).toEqual([]); // no output, no temporary
    expectOneLineError(vantageWith({ timeoutMs: 30_000 }, 'info', bad), 'BAD.laz');
    const store = path.join(tmp, 'bad-laz-store');
    expectOneLineError(vantageWith({ timeoutMs: 30_000 }, 'ingest', bad, '--into', store), 'BAD.laz');
    expect(json('datasets', store).datasets).toEqual([]);
    // VANTAGE_DEBUG=1 is for developers: the stack comes too.
    const debug = vantageWith({ env: { VANTAGE_DEBUG: '1' }, timeoutMs: 30_000 }, 'info', bad);
    expect(debug.code).toBe(1);
    expect(debug.stderr).toMatch(/^\s+at /m);
    // It also names rejections nobody handled: the decodes still in flight when one failed must not be any.
    const debugRun = vantageWith({ env: { VANTAGE_DEBUG: '1' }, timeoutMs: 60_000 }, 'run', 'pipelines/outliers.json', '--workers', '2', '--no-progress', '--set', `read.path=${bad}`, '--set', `write.path=${path.join(tmp, 'x.las')}`);
    expect(debugRun.code).toBe(1);
    expect(debugRun.stderr).toMatch(/BAD\.laz: laz chunk 0: /);
    expect(debugRun.stderr).not.toMatch(/unhandled rejection/);
  });

  it('an uncaught exception or unhandled rejection is one line, even with a library handler that rethrows', () => {
    // What laz-perf's emscripten glue does: handlers that rethrow, which makes Node print source and exit 7.
    const script = (fail: string) => `
      import { installFatalHandlers } from './apps/cli/src/lifecycle.ts';
      installFatalHandlers();
      process.on('uncaughtException', (e) => { throw e; });
      process.on('unhandledRejection', (r) => { throw r; });
      setTimeout(() => { ${fail} }, 10);
      setTimeout(() => {}, 5000);`;
    for (const fail of ["throw new Error('boom in a timer')", "Promise.reject(new Error('boom in a promise'))"]) {
      const r = spawnSync(process.execPath, ['--import', 'tsx', '--input-type=module', '-e', script(fail)], { cwd: REPO_ROOT, encoding: 'utf8', timeout: 20_000 });
      expectOneLineError({ code: r.status ?? -1, stderr: r.stderr }, 'boom in a');
      expect(r.stderr).toMatch(/^vantage: /);
      expect(r.status).toBe(1);
    }
  });

  it('every command given a bad argument exits non-zero within seconds with a one-line message', async () => {
    const store = path.join(tmp, 'args-store');
    json('ingest', sharedData('pdal/mvk-thin.las'), '--into', store);
    const badJson = path.join(tmp, 'bad-plan.json');
    fs.writeFileSync(badJson, '{ "nodes": [ ');
    const truncated = path.join(tmp, 'truncated.las');
    fs.writeFileSync(truncated, fs.readFileSync(sharedData('pdal/mvk-thin.las')).subarray(0, 150));
    const notAFolder = path.join(tmp, 'plain-file');
    fs.writeFileSync(notAFolder, 'x');
    const missing = path.join(tmp, 'missing.laz');
    const cases: [string[], string][] = [
      [['info', missing], 'missing.laz'],
      [['info', truncated], 'truncated.las'],
      [['ingest', missing, '--into', store], 'missing.laz'],
      [['ingest', truncated, '--into', store], 'truncated.las'],
      [['ingest', sharedData('pdal/mvk-thin.las'), '--into', store, '--dataset', 'Not An Id!'], 'Not An Id!'],
      [['ingest', sharedData('pdal/mvk-thin.las'), '--into', store, '--owner', 'nobody'], 'nobody'],
      [['run', path.join(tmp, 'no-plan.json')], 'no-plan.json'],
      [['run', badJson], 'bad-plan.json'],
      [['run', 'pipelines/outliers.json', '--set', 'read.path'], 'read.path'],
      [['run', 'pipelines/outliers.json', '--set', `read.path=${missing}`, '--set', `write.path=${path.join(tmp, 'o.las')}`], 'missing.laz'],
      [['run', 'pipelines/outliers.json', '--set', 'nosuch.path=x'], 'nosuch'],
      [['run', 'pipelines/outliers.json', '--set', `read.path=${truncated}`, '--set', `write.path=${path.join(tmp, 'o.las')}`, '--store', notAFolder], 'plain-file'],
      [['pipeline', 'validate', badJson], 'bad-plan.json'],
      [['datasets', path.join(tmp, 'no-store')], 'no-store'],
      [['serve', '--store', notAFolder], 'plain-file'],
      [['access', 'nosuch', '--store', store], 'nosuch'],
      [['token', 'create', 'nobody', '--store', path.join(tmp, 'no-users-1')], 'nobody'],
      [['ingest', sharedData('pdal/mvk-thin.las'), '--into', path.join(tmp, 'no-users-2'), '--owner', 'nobody'], 'nobody'],
      [['user', 'add', 'ana', '--store', notAFolder], 'plain-file'],
      [['generate', '--points', '10', '--out', path.join(tmp, 'scene.txt')], 'scene.txt'],
    ];
    // Two at a time (two cores): each must end on its own, within seconds.
    const results: { args: string[]; names: string; r: { code: number; stderr: string; ms: number } }[] = [];
    const queue = [...cases];
    await Promise.all([0, 1].map(async () => {
      for (let c = queue.shift(); c; c = queue.shift()) {
        const [args, names] = c;
        const t0 = Date.now();
        const child = spawn(process.execPath, [cli, ...args], { cwd: REPO_ROOT, stdio: ['ignore', 'ignore', 'pipe'] });
        let stderr = '';
        child.stderr!.on('data', (d) => { stderr += d; });
        const e = await exitOf(child, 15_000, t0).catch((err: Error) => ({ code: -1, signal: null, ms: 15_000, err }));
        results.push({ args, names, r: { code: e.code ?? -1, stderr, ms: e.ms } });
      }
    }));
    for (const { args, names, r } of results) {
      expect(r.ms, `vantage ${args.join(' ')}`).toBeLessThan(10_000);
      expect(r.stderr, `vantage ${args.join(' ')}`).toMatch(/^vantage: /);
      expectOneLineError(r, names);
    }
    // A failed lookup leaves nothing behind (no access database in a folder that had none).
    for (const d of ['no-users-1', 'no-users-2']) expect(fs.existsSync(path.join(tmp, d, 'access.sqlite')), d).toBe(false);
  });

  // One store with a user for both server tests.
  let termStore: { store: string; token: string } | undefined;
  const storeWithUser = (): { store: string; token: string } => {
    if (termStore) return termStore;
    const store = path.join(tmp, 'term-store');
    json('ingest', sharedData('pdal/mvk-thin.las'), '--into', store, '--public');
    const add = spawnSync(process.execPath, [cli, 'user', 'add', 'ana', '--store', store, '--password-stdin'], { input: 'correct horse battery\n', encoding: 'utf8' });
    expect(add.status, add.stderr).toBe(0);
    return (termStore = { store, token: json('token', 'create', 'ana', '--store', store).token as string });
  };
  for (const workers of [1, 2]) {
    it(`serve --workers ${workers}: SIGTERM drains the in-flight request, ends change streams and exits 0 within seconds`, async () => {
      const { store, token } = storeWithUser();
      const auth = { authorization: `Bearer ${token}`, 'content-type': 'application/json' };
      const { child, url } = await serve('--store', store, '--workers', String(workers));
      try {
        const ws = await (await fetch(`${url}/api/workspaces`, { method: 'POST', headers: auth, body: JSON.stringify({ name: 'before' }) })).json() as { id: string };
        const events = await fetch(`${url}/api/workspaces/${ws.id}/events`, { headers: auth });
        expect(events.status).toBe(200);
        let streamEnded = -1, streamText = '';
        const streamDone = (async () => {
          const r = events.body!.getReader();
          try {
            for (let c = await r.read(); !c.done; c = await r.read()) streamText += Buffer.from(c.value).toString();
          } catch { /* reset */ }
          streamEnded = Date.now();
        })();
        // An in-flight request: half of its body is sent before the signal, the rest after.
        const body = JSON.stringify({ name: 'in flight' });
        const req = http.request(`${url}/api/workspaces`, { method: 'POST', headers: { ...auth, 'content-length': Buffer.byteLength(body) } });
        const answer = new Promise<{ status: number; text: string }>((resolve, reject) => {
          req.on('response', (res) => { let t = ''; res.on('data', (d) => { t += d; }); res.on('end', () => resolve({ status: res.statusCode!, text: t })); });
          req.on('error', reject);
        });
        req.write(body.slice(0, 10));
        await new Promise((r) => setTimeout(r, 300)); // the request reached the server
        const t0 = Date.now();
        child.kill('SIGTERM');
        const exit = exitOf(child, 10_000, t0);
        await new Promise((r) => setTimeout(r, 500));
        req.end(body.slice(10));
        const a = await answer;
        expect(a.status, a.text).toBe(201);
        await streamDone;
        expect(streamEnded - t0).toBeLessThan(3000);
        expect(streamText).toMatch(/event: access\.ended\ndata: .*"server_stopping"/); // the client learns why
        const e = await exit;
        expect(e).toMatchObject({ code: 0, signal: null });
        expect(e.ms).toBeLessThan(6000);
        await expect(fetch(`${url}/api/datasets`)).rejects.toThrow(); // nothing listens any more
      } finally {
        child.kill('SIGKILL');
      }
    });
  }

  it('SIGTERM during an ingest: exits promptly (143), the store lists no partial dataset, a later ingest works', async () => {
    const file = path.join(tmp, 'term-ingest.las');
    json('generate', '--points', '300k', '--out', file);
    const store = path.join(tmp, 'term-ingest-store');
    json('ingest', sharedData('pdal/mvk-thin.las'), '--into', store);
    // A small budget makes the ingest use its worker threads; brotli's slowest quality keeps it busy.
    const child = spawn(process.execPath, [cli, 'ingest', file, '--into', store, '--memory', '24M', '--compression', '11', '--json'], { stdio: ['ignore', 'pipe', 'pipe'] });
    let stderr = '';
    child.stderr!.on('data', (d) => { stderr += d; });
    const work = () => (fs.existsSync(path.join(store, 'tmp')) ? fs.readdirSync(path.join(store, 'tmp')) : []);
    await until(() => work().some((w) => fs.existsSync(path.join(store, 'tmp', w, 'spill'))), 30_000);
    const t0 = Date.now();
    child.kill('SIGTERM');
    const e = await exitOf(child, 10_000, t0);
    expect(e.ms).toBeLessThan(5000);
    expect(e).toMatchObject({ code: 143, signal: null });
    // One line says so (besides the warning that the budget is small).
    expect(stderr.trim().split('\n').filter((l) => !l.startsWith('warning: ')), stderr).toEqual([expect.stringMatching(/^vantage: ingest of term-ingest stopped by SIGTERM/)]);
    expect(json('datasets', store).datasets.map((d: { id: string }) => d.id)).toEqual(['mvk-thin']);
    expect(fs.readdirSync(path.join(store, 'tmp'))).toEqual([]);
    expect(json('ingest', file, '--into', store).datasets[0].points).toBe(300_000);
    expect(json('datasets', store).datasets.map((d: { id: string }) => d.id).sort()).toEqual(['mvk-thin', 'term-ingest']);
  });

  it('SIGTERM during a pipeline run: exits promptly (143) and writes no output', async () => {
    const file = path.join(tmp, 'term-run.las');
    json('generate', '--points', '300k', '--out', file);
    const outDir = path.join(tmp, 'term-run-out');
    fs.mkdirSync(outDir);
    const child = spawn(process.execPath, [cli, 'run', 'pipelines/outliers.json', '--set', `read.path=${file}`, '--set', `write.path=${path.join(outDir, 'o.las')}`, '--json'], { cwd: REPO_ROOT, stdio: ['ignore', 'pipe', 'pipe'] });
    let stderr = '';
    child.stderr!.on('data', (d) => { stderr += d; });
    await until(() => fs.readdirSync(outDir).length > 0, 30_000); // the writer's temporary file
    const t0 = Date.now();
    child.kill('SIGTERM');
    const e = await exitOf(child, 10_000, t0);
    expect(e.ms).toBeLessThan(5000);
    expect(e).toMatchObject({ code: 143, signal: null });
    expect(stderr).toMatch(/^vantage: .*SIGTERM/m);
    expect(fs.readdirSync(outDir)).toEqual([]);
  });

  it('serve --store creates a store in a new or empty folder, and refuses a file or a folder of other things', async () => {
    const fresh = path.join(tmp, 'new-store', 'nested');
    const s = await serve('--store', fresh, '--workers', '1');
    try {
      expect(s.out.created).toBe(true);
      expect(s.stderr()).toContain(`created an empty store at ${fresh}`);
      const body = await (await fetch(`${s.url}/api/datasets`)).json() as { datasets: unknown[] };
      expect(body.datasets).toEqual([]);
    } finally {
      s.child.kill('SIGTERM');
      await exitOf(s.child, 10_000);
    }
    // It is a store now: serving it again creates nothing.
    const again = await serve('--store', fresh, '--workers', '1');
    expect(again.out.created).toBeUndefined();
    again.child.kill('SIGTERM');
    await exitOf(again.child, 10_000);
    expect(json('datasets', fresh).datasets).toEqual([]);
    // Users may come first (vantage user add): a folder holding only the store's own files becomes a store.
    const usersFirst = path.join(tmp, 'users-first');
    const add = spawnSync(process.execPath, [cli, 'user', 'add', 'ana', '--store', usersFirst, '--password-stdin'], { input: 'correct horse battery\n', encoding: 'utf8' });
    expect(add.status, add.stderr).toBe(0);
    const uf = await serve('--store', usersFirst, '--workers', '1');
    expect(uf.out.created).toBe(true);
    uf.child.kill('SIGTERM');
    await exitOf(uf.child, 10_000);
    const file = path.join(tmp, 'a-file');
    fs.writeFileSync(file, 'x');
    const f = vantageWith({ timeoutMs: 20_000 }, 'serve', '--store', file, '--port', '0');
    expectOneLineError(f, 'a-file');
    expect(f.stderr).toMatch(/not a folder/);
    const other = path.join(tmp, 'other-things');
    fs.mkdirSync(other);
    fs.writeFileSync(path.join(other, 'notes.txt'), 'mine');
    const o = vantageWith({ timeoutMs: 20_000 }, 'serve', '--store', other, '--port', '0');
    expectOneLineError(o, 'other-things');
    expect(o.stderr).toMatch(/not a Vantage store/);
    expect(fs.readdirSync(other)).toEqual(['notes.txt']); // untouched
  });
});
