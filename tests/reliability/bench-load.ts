/**
 * `npm run bench:load [-- --duration 60 --clients 200 --editors 10 --points 1000000 --out .tmp/reliability/bench-load.json]`
 *
 * A `vantage serve` process on 127.0.0.1 with a public demo dataset, under 200 tile clients (each fetches the
 * dataset list and metadata, the hierarchy root page, then node payloads with Accept-Encoding: br and now and
 * then a deeper hierarchy page, as the viewer does; keep-alive connections) and 10 editors (each logged in
 * with a session and its CSRF token, creating and updating annotations in a shared workspace) for the whole
 * duration. Records p50/p99 latency per request class and the server's RSS (all its processes) every 5 s;
 * prints a table, writes a JSON result, and exits 1 on any error (any answer but 2xx/304, any failed request).
 */
import fs from 'node:fs';
import http from 'node:http';
import os from 'node:os';
import path from 'node:path';
import { REPO_ROOT } from '../data.ts';
import { rng } from '../random.ts';
import { mib, parseArgs, table } from './args.ts';
import { demoFile, killGroup, vantage, vantageSync } from './crash-loop.ts';

const o = parseArgs(process.argv.slice(2), { duration: 60, clients: 200, editors: 10, points: 1_000_000, out: path.join(REPO_ROOT, '.tmp/reliability/bench-load.json'), workers: 0 });
const log = (s: string) => process.stderr.write(`${s}\n`);

/** RSS of a process and all its descendants (from /proc), bytes. */
function treeRss(root: number): { total: number; processes: number } {
  const children = new Map<number, number[]>();
  for (const d of fs.readdirSync('/proc')) {
    if (!/^\d+$/.test(d)) continue;
    try {
      const ppid = Number(fs.readFileSync(`/proc/${d}/stat`, 'utf8').replace(/^.*\) /s, '').split(' ')[1]);
      children.set(ppid, [...(children.get(ppid) ?? []), Number(d)]);
    } catch { /* gone */ }
  }
  let total = 0, processes = 0;
  const walk = (pid: number) => {
    try {
      const m = /VmRSS:\s+(\d+) kB/.exec(fs.readFileSync(`/proc/${pid}/status`, 'utf8'));
      if (m) { total += Number(m[1]) * 1024; processes++; }
    } catch { /* gone */ }
    for (const c of children.get(pid) ?? []) walk(c);
  };
  walk(root);
  return { total, processes };
}

class Stats {
  readonly ms: number[] = [];
  errors = 0;
  readonly examples: string[] = [];
  bytes = 0;
  error(what: string): void { this.errors++; if (this.examples.length < 5) this.examples.push(what); }
  q(p: number): number { const t = Float64Array.from(this.ms).sort(); return t.length ? t[Math.min(t.length - 1, Math.floor(p * t.length))]! : 0; }
}
const stats: Record<string, Stats> = { metadata: new Stats(), hierarchy: new Stats(), node: new Stats(), 'edit-create': new Stats(), 'edit-update': new Stats(), login: new Stats() };

const agent = new http.Agent({ keepAlive: true, maxSockets: (o.clients as number) + (o.editors as number) + 10 });
let port = 0;

function request(cls: string, method: string, p: string, headers: Record<string, string> = {}, body?: unknown): Promise<{ status: number; text: string; headers: http.IncomingHttpHeaders } | undefined> {
  const t0 = performance.now();
  const data = body === undefined ? undefined : Buffer.from(JSON.stringify(body));
  if (data) { headers['content-type'] = 'application/json'; headers['content-length'] = String(data.length); }
  return new Promise((resolve) => {
    const req = http.request({ host: '127.0.0.1', port, path: p, method, headers, agent }, (res) => {
      const chunks: Buffer[] = [];
      res.on('data', (c: Buffer) => chunks.push(c));
      res.on('end', () => {
        const s = stats[cls]!;
        s.ms.push(performance.now() - t0);
        const buf = Buffer.concat(chunks);
        s.bytes += buf.length;
        const ok = res.statusCode! < 300 || res.statusCode === 304;
        if (!ok) s.error(`${method} ${p}: ${res.statusCode} ${buf.toString('utf8').slice(0, 200)}`);
        resolve(ok ? { status: res.statusCode!, text: cls === 'node' ? '' : buf.toString('utf8'), headers: res.headers } : undefined);
      });
      res.on('error', (e) => { stats[cls]!.error(`${method} ${p}: ${e.message}`); resolve(undefined); });
    });
    req.on('error', (e) => { stats[cls]!.error(`${method} ${p}: ${e.message}`); resolve(undefined); });
    req.end(data);
  });
}

async function tileClient(seed: number, until: number): Promise<void> {
  const r = rng(seed);
  const list = await request('metadata', 'GET', '/api/datasets');
  const meta = await request('metadata', 'GET', '/api/datasets/demo');
  if (!list || !meta) return;
  const m = JSON.parse(meta.text) as { urls: { hierarchy: string; node: string } };
  const page = await request('hierarchy', 'GET', m.urls.hierarchy);
  if (!page) return;
  const h = JSON.parse(page.text) as { nodes: { key: string }[]; more: string[] };
  const keys = h.nodes.map((n) => n.key);
  const more = [...h.more];
  while (performance.now() < until) {
    const x = r();
    if (x < 0.05 && more.length) {
      const root = more.splice(Math.floor(r() * more.length), 1)[0]!;
      const sub = await request('hierarchy', 'GET', `${m.urls.hierarchy}?root=${root}`);
      if (sub) { const s = JSON.parse(sub.text) as { nodes: { key: string }[]; more: string[] }; keys.push(...s.nodes.map((n) => n.key)); more.push(...s.more); }
    } else if (x < 0.07) {
      await request('metadata', 'GET', '/api/datasets/demo');
    } else {
      // Coarse nodes are asked for far more often (every view needs them), as in the viewer.
      const k = keys[Math.floor(keys.length * r() ** 2)]!;
      await request('node', 'GET', m.urls.node.replace('{key}', k), { 'accept-encoding': 'br' });
    }
  }
}

async function editor(e: number, wsId: string, until: number): Promise<void> {
  const l = await request('login', 'POST', '/api/auth/login', {}, { username: `editor${e}`, password: `editor password ${e}` });
  if (!l) return;
  const cookie = String(l.headers['set-cookie']?.[0] ?? '').split(';')[0]!;
  const auth = () => ({ cookie, 'x-csrf-token': (JSON.parse(l.text) as { csrfToken: string }).csrfToken });
  const mine: { id: string; version: number }[] = [];
  for (let i = 0; performance.now() < until; i++) {
    if (i % 2 === 0 || !mine.length) {
      const c = await request('edit-create', 'POST', `/api/workspaces/${wsId}/elements`, auth(), { kind: 'annotation', data: { title: `e${e} ${i}`, text: '', target: { type: 'point', position: [e, i, 0] } } });
      if (c) { const j = JSON.parse(c.text) as { id: string; version: number }; mine.push({ id: j.id, version: j.version }); }
    } else {
      const el = mine[i % mine.length]!;
      const u = await request('edit-update', 'PUT', `/api/workspaces/${wsId}/elements/${el.id}`, auth(), { version: el.version, data: { title: `e${e} ${i} updated`, text: 'x', target: { type: 'point', position: [e, i, 1] } } });
      if (u) el.version = (JSON.parse(u.text) as { version: number }).version;
    }
  }
}

const dir = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-bench-load-'));
const store = path.join(dir, 'store');
log(`bench:load: ${o.clients} tile clients, ${o.editors} editors, ${o.duration} s; ${os.cpus().length} CPUs, load ${os.loadavg().map((x) => x.toFixed(2)).join(' ')}`);
vantageSync(['ingest', demoFile(o.points as number), '--into', store, '--dataset', 'demo', '--public', '--json']);
vantageSync(['user', 'add', 'owner', '--store', store, '--admin', '--password-stdin'], 'owner password 123\n');
for (let e = 0; e < (o.editors as number); e++) vantageSync(['user', 'add', `editor${e}`, '--store', store, '--password-stdin'], `editor password ${e}\n`);
const token = JSON.parse(vantageSync(['token', 'create', 'owner', '--store', store, '--json'])).token as string;
const users = JSON.parse(vantageSync(['user', 'list', '--store', store, '--json'])).users as { id: string; username: string }[];

const srv = vantage(['serve', '--store', store, '--port', '0', '--json', ...(o.workers ? ['--workers', String(o.workers)] : [])]);
let serverLog = '';
srv.stderr!.on('data', (d: Buffer) => { serverLog = (serverLog + d).slice(-10_000); });
const url = await new Promise<string>((resolve, reject) => {
  let out = '';
  srv.stdout!.on('data', (d: Buffer) => { out += d; const m = /"url":\s*"([^"]+)"/.exec(out); if (m) resolve(m[1]!); });
  srv.once('exit', (c) => reject(new Error(`vantage serve exited (${c}): ${serverLog}`)));
});
port = Number(new URL(url).port);
const rssSeries: { t: number; rss: number; processes: number }[] = [];
let result: Record<string, unknown> | undefined;
try {
  const ws = await request('metadata', 'POST', '/api/workspaces', { authorization: `Bearer ${token}` }, { name: 'bench', datasets: ['demo'] });
  if (!ws) throw new Error(`workspace creation failed: ${stats.metadata.examples.join('; ')}`);
  const wsId = (JSON.parse(ws.text) as { id: string }).id;
  for (const u of users.filter((x) => x.username.startsWith('editor'))) {
    await request('metadata', 'PUT', `/api/workspaces/${wsId}/members/${u.id}`, { authorization: `Bearer ${token}` }, { level: 'edit' });
  }
  for (const s of Object.values(stats)) { s.ms.length = 0; s.bytes = 0; }
  const t0 = performance.now();
  const until = t0 + (o.duration as number) * 1000;
  const cpu0 = process.cpuUsage();
  const sample = () => { const x = treeRss(srv.pid!); rssSeries.push({ t: Math.round((performance.now() - t0) / 1000), rss: x.total, processes: x.processes }); };
  sample();
  const timer = setInterval(sample, 5_000);
  await Promise.all([
    ...Array.from({ length: o.clients as number }, (_, i) => tileClient(1000 + i, until)),
    ...Array.from({ length: o.editors as number }, (_, e) => editor(e, wsId, until)),
  ]);
  clearInterval(timer);
  sample();
  const seconds = (performance.now() - t0) / 1000;
  const cpu = process.cpuUsage(cpu0);
  const rows: (string | number)[][] = [['class', 'requests', 'errors', 'req/s', 'p50 ms', 'p99 ms', 'max ms', 'MiB']];
  for (const [k, s] of Object.entries(stats)) rows.push([k, s.ms.length, s.errors, (s.ms.length / seconds).toFixed(0), s.q(0.5).toFixed(1), s.q(0.99).toFixed(1), s.q(1).toFixed(0), (s.bytes / 2 ** 20).toFixed(0)]);
  process.stdout.write(`${table(rows)}\n`);
  process.stdout.write(`server RSS (all processes) every 5 s: ${rssSeries.map((x) => `${x.t}s ${mib(x.rss)}`).join(', ')}\n`);
  process.stdout.write(`load generator CPU: ${((cpu.user + cpu.system) / 1e6 / seconds * 100).toFixed(0)} % of one core\n`);
  for (const [k, s] of Object.entries(stats)) for (const x of s.examples) process.stdout.write(`ERROR ${k}: ${x}\n`);
  result = {
    date: new Date().toISOString(), options: o, cpus: os.cpus().length, load: os.loadavg(), seconds,
    classes: Object.fromEntries(Object.entries(stats).map(([k, s]) => [k, { requests: s.ms.length, errors: s.errors, p50: s.q(0.5), p99: s.q(0.99), max: s.q(1), bytes: s.bytes, examples: s.examples }])),
    serverRss: rssSeries, clientCpuPercent: (cpu.user + cpu.system) / 1e6 / seconds * 100,
  };
} finally {
  await killGroup(srv);
  agent.destroy();
  fs.rmSync(dir, { recursive: true, force: true });
}
if (result) {
  fs.mkdirSync(path.dirname(path.resolve(o.out as string)), { recursive: true });
  fs.writeFileSync(o.out as string, `${JSON.stringify(result, null, 2)}\n`);
  process.stdout.write(`wrote ${o.out}\n`);
}
process.exitCode = Object.values(stats).some((s) => s.errors) ? 1 : 0;
