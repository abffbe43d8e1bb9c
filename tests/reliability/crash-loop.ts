/**
 * `npm run crash-loop [-- --kills 120 --seed 1 --only ingest,jobs,edit --points 300000]`
 *
 * SIGKILLs (of the whole process group) at random moments of three kinds of work, each followed by checks:
 * - ingest: `vantage ingest` of a ~300 k-point file into a store, over ids that already exist. After a kill
 *   the store opens, lists only complete datasets (every dataset that was ever published is still there,
 *   with its full point count, a consistent hierarchy, and sampled node payloads that decode to their point
 *   counts), and the leftovers of the killed ingest are gone;
 * - jobs: `vantage run pipelines/outliers.json --store` (a resumable job). After a kill the job resumes (the
 *   JobManager's recover(), as a server started on the store does) and ends successful, its output complete;
 *   the output file is never half-written;
 * - edit: 4 editors writing a workspace (create, update, delete elements) through the HTTP API of a
 *   `vantage serve` process. Every write answered 2xx before the kill is there after the restart.
 * Prints a summary; exits 1 on any violation.
 */
import { spawn, spawnSync, type ChildProcess } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { pathToFileURL } from 'node:url';
import zlib from 'node:zlib';
import { decodeNode } from '@vantage/codec';
import { openPointFile } from '@vantage/las';
import { Engine, JobManager, builtinRegistry } from '@vantage/pipeline';
import { Store } from '@vantage/store';
import { REPO_ROOT } from '../data.ts';
import { rng } from '../random.ts';
import { parseArgs, table } from './args.ts';

const CLI = path.join(REPO_ROOT, 'apps/cli/bin/vantage.js');
/**
 * The launcher (bin/vantage.js) re-executes Node once to set glibc's malloc variables; with them already set it
 * runs the command itself, so the pid we kill is the one doing the work.
 */
const CLI_ENV = { ...process.env, MALLOC_MMAP_THRESHOLD_: String(32 * 2 ** 20), MALLOC_TRIM_THRESHOLD_: String(32 * 2 ** 20), MALLOC_ARENA_MAX: '2' };

export function vantage(args: string[], opts: { input?: string } = {}): ChildProcess {
  const p = spawn(process.execPath, ['--no-concurrent-recompilation', CLI, ...args], { env: CLI_ENV, detached: true, stdio: ['pipe', 'pipe', 'pipe'] });
  p.stdin!.end(opts.input ?? '');
  return p;
}

/** Runs a command to its end; throws with its stderr on failure. */
export function vantageSync(args: string[], input?: string): string {
  const r = spawnSync(process.execPath, [CLI, ...args], { env: CLI_ENV, input, encoding: 'utf8', maxBuffer: 64 * 2 ** 20 });
  if (r.status !== 0) throw new Error(`vantage ${args.join(' ')} failed (${r.status}): ${r.stderr}`);
  return r.stdout;
}

const exited = (p: ChildProcess): Promise<number | null> =>
  new Promise((resolve) => (p.exitCode !== null || p.signalCode !== null ? resolve(p.exitCode) : p.once('exit', (c) => resolve(c))));

/** SIGKILL of the process group (the command and every process it started). False when it had already ended. */
export async function killGroup(p: ChildProcess): Promise<boolean> {
  const alive = p.exitCode === null && p.signalCode === null;
  try { process.kill(-p.pid!, 'SIGKILL'); } catch { /* gone */ }
  await exited(p);
  return alive;
}

const sleep = (ms: number) => new Promise((r) => setTimeout(r, ms));

export interface Scenario { name: string; kills: number; completed: number; violations: string[]; checks: number; seconds: number; notes: Record<string, number> }

/** Inputs generated once per machine (kept in the OS temp folder between runs). */
export function demoFile(points: number): string {
  const dir = path.join(os.tmpdir(), 'vantage-reliability-inputs');
  fs.mkdirSync(dir, { recursive: true });
  const file = path.join(dir, `scene-${points}.las`);
  if (!fs.existsSync(file)) vantageSync(['generate', '--points', String(points), '--seed', '11', '--out', file, '--json']);
  return file;
}

/**
 * Checks of a store after a kill: it opens (which removes a killed ingest's leftovers), lists exactly the
 * datasets published so far, each complete, with a consistent hierarchy and decodable sampled nodes.
 */
export function checkStore(dir: string, expect: { ids: Set<string>; points: number }, r: () => number): string[] {
  const bad: string[] = [];
  let store: Store;
  try {
    store = Store.open(dir, { create: false });
  } catch (e) {
    return [`store does not open: ${(e as Error).message}`];
  }
  try {
    const list = store.listDatasets();
    const ids = new Set(list.map((d) => d.id));
    for (const id of expect.ids) if (!ids.has(id)) bad.push(`dataset ${id} (published before) is missing`);
    for (const d of list) {
      // One not published before may be from an ingest killed after its commit: it must be just as complete.
      expect.ids.add(d.id);
      if (d.pointCount !== expect.points) bad.push(`dataset ${d.id} lists ${d.pointCount} points, expected ${expect.points}`);
      const nodes = store.nodes(d.id);
      if (nodes.length !== d.nodeCount) bad.push(`dataset ${d.id}: ${nodes.length} node rows, metadata says ${d.nodeCount}`);
      const byKey = new Map(nodes.map((n) => [n.key, n]));
      let sum = 0;
      for (const n of nodes) {
        sum += n.numPoints;
        if (n.key !== 'r' && !byKey.has(n.key.slice(0, -1))) bad.push(`dataset ${d.id}: node ${n.key} has no parent`);
        for (let c = 0; c < 8; c++) if ((n.childMask >> c) & 1 && !byKey.has(n.key + c)) bad.push(`dataset ${d.id}: node ${n.key} lists child ${c}, which is missing`);
      }
      if (sum !== d.pointCount) bad.push(`dataset ${d.id}: nodes hold ${sum} points, metadata says ${d.pointCount}`);
      const sample = [byKey.get('r'), ...Array.from({ length: 6 }, () => nodes[Math.floor(r() * nodes.length)])].filter(Boolean);
      for (const n of sample) {
        try {
          const c = decodeNode(new Uint8Array(zlib.brotliDecompressSync(store.readNodePayload(d.id, n!))));
          if (c.count !== n!.numPoints) bad.push(`dataset ${d.id}: node ${n!.key} decodes to ${c.count} points, expected ${n!.numPoints}`);
        } catch (e) {
          bad.push(`dataset ${d.id}: node ${n!.key} does not decode: ${(e as Error).message}`);
        }
      }
    }
    const dirs = fs.readdirSync(path.join(dir, 'datasets'));
    const listed = new Set(list.map((d) => d.dir));
    for (const name of dirs) if (!listed.has(name)) bad.push(`datasets/${name} is left over (no catalog row)`);
    const tmp = fs.readdirSync(path.join(dir, 'tmp'));
    if (tmp.length) bad.push(`tmp/ still holds ${tmp.join(', ')} after the store was opened`);
  } finally {
    store.close();
  }
  return bad;
}

/** Time of one uninterrupted run, to spread the kills over a whole run. */
async function timed(args: string[]): Promise<number> {
  const t0 = performance.now();
  const p = vantage(args);
  let err = '';
  p.stderr!.on('data', (d: Buffer) => { err += d; });
  const code = await exited(p);
  if (code !== 0) throw new Error(`vantage ${args.join(' ')} failed (${code}): ${err}`);
  return performance.now() - t0;
}

export async function ingestKills(o: { kills: number; seed: number; points: number; dir: string; log?: (s: string) => void }): Promise<Scenario> {
  const t0 = performance.now();
  const r = rng(o.seed * 7 + 1);
  const file = demoFile(o.points);
  const store = path.join(o.dir, 'ingest-store');
  const s: Scenario = { name: 'ingest', kills: 0, completed: 0, violations: [], checks: 0, seconds: 0, notes: {} };
  const ids = new Set<string>();
  const args = (id: string) => ['ingest', file, '--into', store, '--dataset', id, '--workers', '2', '--json'];
  const full = await timed(args('d0'));
  ids.add('d0');
  o.log?.(`ingest: one uninterrupted ingest of ${o.points} points takes ${(full / 1000).toFixed(1)} s`);
  for (let i = 0; s.kills < o.kills && i < o.kills * 3; i++) {
    const id = `d${i % 3}`;
    const p = vantage(args(id));
    await sleep(r() * full * 1.05);
    if (await killGroup(p)) s.kills++;
    else {
      s.completed++;
      if (p.exitCode === 0) ids.add(id);
      else s.violations.push(`ingest of ${id} failed on its own (exit ${p.exitCode})`);
    }
    const bad = checkStore(store, { ids, points: o.points }, r);
    s.notes.datasets = ids.size;
    s.checks++;
    s.violations.push(...bad.map((b) => `after kill ${s.kills} (${id}): ${b}`));
  }
  s.seconds = (performance.now() - t0) / 1000;
  return s;
}

export async function jobKills(o: { kills: number; seed: number; dir: string; log?: (s: string) => void }): Promise<Scenario> {
  const t0 = performance.now();
  const r = rng(o.seed * 7 + 2);
  const input = demoFile(60_000);
  const store = path.join(o.dir, 'jobs-store');
  const outDir = path.join(o.dir, 'job-outputs');
  fs.mkdirSync(outDir, { recursive: true });
  fs.mkdirSync(store, { recursive: true });
  const s: Scenario = { name: 'jobs', kills: 0, completed: 0, violations: [], checks: 0, seconds: 0, notes: {} };
  const args = (out: string) => ['run', path.join(REPO_ROOT, 'pipelines/outliers.json'), '--set', `read.path=${input}`, '--set', `write.path=${out}`, '--store', store, '--no-progress', '--json', '--workers', '2'];
  const full = await timed(args(path.join(outDir, 'calibration.las')));
  o.log?.(`jobs: one uninterrupted run of outliers.json on 60,000 points takes ${(full / 1000).toFixed(1)} s`);
  // Resumes in this process, as a server on the store would (the same JobManager.recover()).
  const engine = new Engine({ registry: builtinRegistry(), threads: 2 });
  const jobs = new JobManager({ engine, dbPath: path.join(store, 'jobs.sqlite'), maxAttempts: 3 });
  try {
    for (let i = 0; s.kills < o.kills && i < o.kills * 3; i++) {
      const out = path.join(outDir, `out-${i}.las`);
      const p = vantage(args(out));
      await sleep(r() * full);
      if (!(await killGroup(p))) { s.completed++; continue; }
      s.kills++;
      const where = `after kill ${s.kills}`;
      s.checks++;
      if (fs.existsSync(out)) {
        const n = await pointsIn(out);
        if (n !== 60_000) s.violations.push(`${where}: ${out} exists before the job finished and holds ${n} points`);
      }
      const mine = (await jobs.list({ limit: 1000 })).filter((j) => (j.inputs as Record<string, string>)['write.path'] === out);
      if (!mine.length) continue; // killed before the job was recorded: nothing to resume
      const job = mine[0]!;
      if (job.state === 'successful') continue; // killed between the job's end and the process exit
      const rec = await jobs.recover();
      if (!rec.resumed.includes(job.id)) { s.violations.push(`${where}: job ${job.id} (${job.state}) was not resumed (${JSON.stringify(rec)})`); continue; }
      const done = await Promise.race([jobs.wait(job.id), sleep(120_000).then(() => undefined)]);
      if (!done) { s.violations.push(`${where}: resumed job ${job.id} did not finish within 120 s`); continue; }
      if (done.state !== 'successful') { s.violations.push(`${where}: resumed job ${job.id} ended ${done.state}: ${done.message}`); continue; }
      const n = await pointsIn(out);
      if (n !== 60_000) s.violations.push(`${where}: resumed job's output holds ${n} points, expected 60000`);
      else s.notes.resumed = (s.notes.resumed ?? 0) + 1;
      fs.rmSync(out, { force: true });
    }
  } finally {
    await jobs.close();
    await engine.close();
  }
  s.seconds = (performance.now() - t0) / 1000;
  return s;
}

async function pointsIn(file: string): Promise<number | string> {
  try {
    const rd = await openPointFile(file);
    try {
      let n = 0;
      for await (const c of rd.chunks()) n += c.count;
      return n === rd.header.pointCount ? n : `${n} of ${rd.header.pointCount} in the header`;
    } finally {
      await rd.close();
    }
  } catch (e) {
    return `an unreadable file (${(e as Error).message})`;
  }
}

/** A `vantage serve` process; resolves once it printed its URL. */
async function serve(store: string): Promise<{ p: ChildProcess; url: string; log: () => string }> {
  const p = vantage(['serve', '--store', store, '--port', '0', '--json']);
  let out = '', err = '';
  p.stderr!.on('data', (d: Buffer) => { err = (err + d).slice(-10_000); });
  const url = await new Promise<string>((resolve, reject) => {
    p.stdout!.on('data', (d: Buffer) => {
      out += d;
      const m = /"url":\s*"([^"]+)"/.exec(out);
      if (m) resolve(m[1]!.replace('//0.0.0.0:', '//127.0.0.1:'));
    });
    p.once('exit', (c) => reject(new Error(`vantage serve exited (${c}) before listening: ${err}`)));
    setTimeout(() => reject(new Error(`vantage serve did not listen within 60 s: ${err}`)), 60_000).unref();
  });
  return { p, url, log: () => err };
}

/** What the editors were told; `deleting`: a delete was sent, so the element may be gone even unacknowledged. */
interface Acked { version: number; title: string; deleted?: boolean; deleting?: boolean }

async function api(url: string, method: string, p: string, o: { body?: unknown; cookie?: string; csrf?: string; token?: string } = {}): Promise<{ status: number; json: any; headers: Headers }> {
  const headers: Record<string, string> = {};
  if (o.body !== undefined) headers['content-type'] = 'application/json';
  if (o.cookie) { headers.cookie = o.cookie; headers['x-csrf-token'] = o.csrf ?? ''; }
  if (o.token) headers.authorization = `Bearer ${o.token}`;
  const res = await fetch(url + p, { method, headers, body: o.body === undefined ? undefined : JSON.stringify(o.body), signal: AbortSignal.timeout(20_000) });
  const text = await res.text();
  let json: unknown;
  try { json = JSON.parse(text); } catch { json = text; }
  return { status: res.status, json, headers: res.headers };
}

async function login(url: string, username: string, password: string): Promise<{ cookie: string; csrf: string }> {
  const r = await api(url, 'POST', '/api/auth/login', { body: { username, password } });
  if (r.status !== 200) throw new Error(`login of ${username} failed: ${r.status} ${JSON.stringify(r.json)}`);
  return { cookie: (r.headers.get('set-cookie') ?? '').split(';')[0]!, csrf: r.json.csrfToken };
}

export async function editKills(o: { kills: number; seed: number; dir: string; editors?: number; log?: (s: string) => void }): Promise<Scenario> {
  const t0 = performance.now();
  const r = rng(o.seed * 7 + 3);
  const store = path.join(o.dir, 'edit-store');
  const s: Scenario = { name: 'edit', kills: 0, completed: 0, violations: [], checks: 0, seconds: 0, notes: {} };
  const editors = o.editors ?? 4;
  vantageSync(['ingest', demoFile(20_000), '--into', store, '--dataset', 'base', '--workers', '1', '--public', '--json']);
  vantageSync(['user', 'add', 'owner', '--store', store, '--admin', '--password-stdin'], 'owner password 123\n');
  for (let e = 0; e < editors; e++) vantageSync(['user', 'add', `editor${e}`, '--store', store, '--password-stdin'], `editor password ${e}\n`);
  const token = JSON.parse(vantageSync(['token', 'create', 'owner', '--store', store, '--json'])).token as string;
  const users = JSON.parse(vantageSync(['user', 'list', '--store', store, '--json'])).users as { id: string; username: string }[];
  let srv = await serve(store);
  const ws = await api(srv.url, 'POST', '/api/workspaces', { token, body: { name: 'crash loop', datasets: ['base'] } });
  if (ws.status !== 201) throw new Error(`workspace: ${ws.status} ${JSON.stringify(ws.json)}`);
  const wsId = ws.json.id as string;
  for (const u of users.filter((x) => x.username.startsWith('editor'))) {
    const m = await api(srv.url, 'PUT', `/api/workspaces/${wsId}/members/${u.id}`, { token, body: { level: 'edit' } });
    if (m.status !== 200) throw new Error(`member: ${m.status} ${JSON.stringify(m.json)}`);
  }
  const acked = new Map<string, Acked>();
  let serial = 0;
  try {
    for (let i = 0; s.kills < o.kills && i < o.kills * 3; i++) {
      const sessions = await Promise.all(Array.from({ length: editors }, (_, e) => login(srv.url, `editor${e}`, `editor password ${e}`)));
      let stop = false;
      const work = sessions.map(async (sess, e) => {
        const mine: string[] = [];
        while (!stop) {
          try {
            const x = r();
            if (x < 0.55 || !mine.length) {
              const title = `e${e}-${serial++}`;
              const c = await api(srv.url, 'POST', `/api/workspaces/${wsId}/elements`, { ...sess, body: { kind: 'annotation', data: { title, text: '', target: { type: 'point', position: [e, serial, 0] } } } });
              if (c.status === 201) { acked.set(c.json.id, { version: c.json.version, title }); mine.push(c.json.id); }
              else if (c.status < 500) s.violations.push(`create answered ${c.status}: ${JSON.stringify(c.json).slice(0, 200)}`);
            } else if (x < 0.9) {
              const id = mine[Math.floor(r() * mine.length)]!;
              const cur = acked.get(id)!;
              const title = `e${e}-${serial++}`;
              const u = await api(srv.url, 'PUT', `/api/workspaces/${wsId}/elements/${id}`, { ...sess, body: { version: cur.version, data: { title, text: 'updated', target: { type: 'point', position: [e, serial, 1] } } } });
              if (u.status === 200) acked.set(id, { version: u.json.version, title });
              else if (u.status < 500) s.violations.push(`update answered ${u.status}: ${JSON.stringify(u.json).slice(0, 200)}`);
            } else {
              const k = Math.floor(r() * mine.length);
              const id = mine[k]!;
              acked.set(id, { ...acked.get(id)!, deleting: true });
              const d = await api(srv.url, 'DELETE', `/api/workspaces/${wsId}/elements/${id}?version=${acked.get(id)!.version}`, sess);
              if (d.status === 200) { acked.set(id, { ...acked.get(id)!, deleted: true }); mine.splice(k, 1); }
              else acked.set(id, { ...acked.get(id)!, deleting: false }); // answered, and refused: it must stay
            }
          } catch {
            return; // the server is gone: this request was not acknowledged
          }
        }
      });
      await sleep(300 + r() * 2_200);
      stop = true;
      if (await killGroup(srv.p)) s.kills++;
      else { s.completed++; s.violations.push(`vantage serve had exited before the kill: ${srv.log().slice(-300)}`); }
      await Promise.all(work);
      srv = await serve(store);
      s.checks++;
      const els = await api(srv.url, 'GET', `/api/workspaces/${wsId}/elements`, { token });
      if (els.status !== 200) { s.violations.push(`after kill ${s.kills}: elements answered ${els.status}`); continue; }
      s.notes.acknowledged = acked.size;
      const have = new Map<string, { version: number; data: { title: string } }>((els.json.elements as { id: string; version: number; data: { title: string } }[]).map((x) => [x.id, x]));
      for (const [id, a] of acked) {
        const h = have.get(id);
        if (a.deleted) { if (h) s.violations.push(`after kill ${s.kills}: element ${id} was deleted (acknowledged) but is back`); continue; }
        if (!h) { if (!a.deleting) s.violations.push(`after kill ${s.kills}: acknowledged element ${id} (version ${a.version}) is lost`); }
        else if (h.version < a.version) s.violations.push(`after kill ${s.kills}: element ${id} is at version ${h.version}, version ${a.version} was acknowledged`);
        else if (h.version === a.version && h.data.title !== a.title) s.violations.push(`after kill ${s.kills}: element ${id} version ${a.version} holds "${h.data.title}", "${a.title}" was acknowledged`);
      }
    }
  } finally {
    await killGroup(srv.p);
  }
  s.seconds = (performance.now() - t0) / 1000;
  return s;
}

async function cli(): Promise<void> {
  const o = parseArgs(process.argv.slice(2), { kills: 120, seed: 1, only: 'ingest,jobs,edit', points: 300_000, keep: false });
  const only = String(o.only).split(',');
  const log = (x: string) => process.stderr.write(`${x}\n`);
  const dir = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-crash-loop-'));
  log(`crash-loop: ${o.kills} kills over ${only.join(', ')}, seed ${o.seed}, in ${dir}; ${os.cpus().length} CPUs, load ${os.loadavg().map((l) => l.toFixed(2)).join(' ')}`);
  const each = Math.ceil((o.kills as number) / only.length);
  const results: Scenario[] = [];
  // A scenario that cannot go on (its setup failed, a server would not start) is a violation; the others still run.
  const scenario = async (name: string, run: () => Promise<Scenario>) => {
    if (!only.includes(name)) return;
    try {
      results.push(await run());
    } catch (e) {
      results.push({ name, kills: 0, completed: 0, violations: [`aborted: ${(e as Error).message.slice(0, 2000)}`], checks: 0, seconds: 0, notes: {} });
    }
    log(`${name}: done`);
  };
  try {
    await scenario('ingest', () => ingestKills({ kills: each, seed: o.seed as number, points: o.points as number, dir, log }));
    await scenario('jobs', () => jobKills({ kills: each, seed: o.seed as number, dir, log }));
    await scenario('edit', () => editKills({ kills: each, seed: o.seed as number, dir, log }));
  } finally {
    if (!o.keep) fs.rmSync(dir, { recursive: true, force: true });
  }
  const rows: (string | number)[][] = [['scenario', 'kills', 'ended before kill', 'checks', 'violations', 'seconds', 'notes']];
  for (const s of results) rows.push([s.name, s.kills, s.completed, s.checks, s.violations.length, s.seconds.toFixed(0), Object.entries(s.notes).map(([k, v]) => `${k} ${v}`).join(', ')]);
  process.stdout.write(`${table(rows)}\n`);
  for (const s of results) for (const v of s.violations) process.stdout.write(`VIOLATION ${s.name}: ${v}\n`);
  process.exitCode = results.some((s) => s.violations.length) ? 1 : 0;
}

if (import.meta.url === pathToFileURL(process.argv[1] ?? '').href) await cli();
