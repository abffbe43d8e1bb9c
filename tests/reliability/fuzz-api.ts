/**
 * The API part of `npm run fuzz`: mutated JSON bodies of the state-changing /api routes and of
 * /processes/{id}/execution against a server in a worker thread on 127.0.0.1. Type confusions, huge strings,
 * deep nesting, broken JSON, wrong encodings and content types. Every answer must be a 2xx, or a 4xx with a
 * JSON error and no stack trace; never a 5xx, never a hang (10 s), and the server must stay up (checked
 * every 50 cases, and by watching its worker).
 */
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { Worker } from 'node:worker_threads';
import { rng } from '../random.ts';
import { listFixtures, saveFixture, signature } from './fixtures.ts';
import { Tally, type CampaignOptions } from './fuzz-files.ts';
import { mutateJson, toText } from './json-mutate.ts';
import { messageProblem, type Verdict } from './verdict.ts';

interface Target { port: number; adminToken: string; userToken: string; userId: string; adminId: string; workspaceId: string; elementId: string; linkToken: string; linkId: string }

interface Template { method: string; path: string; body: unknown; auth: 'user' | 'admin' }

function templates(t: Target): Template[] {
  const w = `/api/workspaces/${t.workspaceId}`;
  return [
    { method: 'POST', path: '/api/auth/login', body: { username: 'fuzzuser', password: 'wrong password' }, auth: 'user' },
    { method: 'POST', path: '/api/workspaces', body: { name: 'w', description: 'd', datasets: ['demo'], renderConfig: { style: 'rgb', pointSize: 2 } }, auth: 'user' },
    { method: 'PATCH', path: w, body: { version: 1, name: 'renamed', renderConfig: { edl: true, hiddenClasses: [7] } }, auth: 'user' },
    { method: 'POST', path: `${w}/elements`, body: { kind: 'annotation', data: { title: 't', text: 'x', target: { type: 'point', position: [1, 2, 3] }, color: '#ff0000' } }, auth: 'user' },
    { method: 'POST', path: `${w}/elements`, body: { kind: 'measurement', data: { type: 'distance', points: [[0, 0, 0], [1, 1, 1]] } }, auth: 'user' },
    { method: 'POST', path: `${w}/elements`, body: { kind: 'measurement', data: { type: 'volume', dataset: 'demo', polygon: [[0, 0, 0], [10, 0, 0], [10, 10, 0]], base: { type: 'lowest' } } }, auth: 'user' },
    { method: 'POST', path: `${w}/elements`, body: { kind: 'selection', data: { name: 's', box: { min: [0, 0, 0], max: [1, 1, 1] }, classes: [2] } }, auth: 'user' },
    { method: 'POST', path: `${w}/elements`, body: { kind: 'view', data: { name: 'v', camera: { position: [0, 0, 10], target: [0, 0, 0], fov: 60 } } }, auth: 'user' },
    { method: 'PUT', path: `${w}/elements/${t.elementId}`, body: { version: 1, data: { title: 'b', text: '', target: { type: 'area', polygon: [[0, 0, 0], [1, 0, 0], [0, 1, 0]] } } }, auth: 'user' },
    { method: 'PUT', path: `${w}/members/${t.adminId}`, body: { level: 'view' }, auth: 'user' },
    { method: 'POST', path: `${w}/links`, body: { scope: 'view', expiresInDays: 3 }, auth: 'user' },
    { method: 'POST', path: '/api/share/open', body: { token: t.linkToken }, auth: 'user' },
    { method: 'POST', path: '/api/tokens', body: { name: 'x', expiresInDays: 1 }, auth: 'user' },
    { method: 'POST', path: '/api/users', body: { username: 'newuser', password: 'a long enough password', role: 'user', displayName: 'N' }, auth: 'admin' },
    { method: 'PATCH', path: '/api/datasets/demo/access', body: { public: true }, auth: 'admin' },
    { method: 'PUT', path: `/api/datasets/demo/grants/${t.userId}`, body: { level: 'view' }, auth: 'admin' },
    { method: 'POST', path: '/processes/outliers/execution', body: { inputs: { 'read.path': 'files/in.las', 'write.path': 'files/out.las' } }, auth: 'user' },
    { method: 'POST', path: '/processes/outliers/execution', body: { inputs: { 'read.path': 'files/in.las', 'write.path': 'files/out.las', 'outliers.k': 8 }, outputs: {}, response: 'document' }, auth: 'admin' },
  ];
}

interface Req { method: string; path: string; contentType?: string; auth: 'token' | 'session' | 'none'; body: Uint8Array; what: string }

const utf16 = (s: string, bom: boolean) => {
  const b = Buffer.from(s, 'utf16le');
  return bom ? Buffer.concat([Buffer.from([0xff, 0xfe]), b]) : b;
};

/** One request: a template with its JSON body mutated, or the body broken at the byte level. */
function makeRequest(tpl: Template, r: () => number): Req {
  const auth = r() < 0.8 ? 'token' : r() < 0.5 ? 'session' : 'none';
  let contentType: string | undefined = 'application/json';
  let text: string, what: string;
  if (r() < 0.75) ({ text, what } = mutateJson(tpl.body, r));
  else { text = toText(tpl.body); what = 'template'; }
  let body = Buffer.from(text, 'utf8');
  if (r() < 0.3) {
    const c = Math.floor(r() * 12);
    const raw: [string, () => void][] = [
      ['truncated JSON', () => { body = body.subarray(0, Math.floor(r() * body.length)); }],
      ['UTF-16LE with BOM', () => { body = utf16(text, true); }],
      ['UTF-16LE without BOM', () => { body = utf16(text, false); }],
      ['charset=utf-16 declared', () => { body = utf16(text, false); contentType = 'application/json; charset=utf-16'; }],
      ['Latin-1 bytes', () => { body = Buffer.from(text.replace(/"([^"]*)"/, '"\u00e9\u00ff$1"'), 'latin1'); }],
      ['invalid UTF-8', () => { body = Buffer.concat([body.subarray(0, 1), Buffer.from([0xc3, 0x28, 0xff, 0xfe, 0xed, 0xa0, 0x80]), body.subarray(1)]); }],
      ['empty body', () => { body = Buffer.alloc(0); }],
      ['no content type', () => { contentType = undefined; }],
      ['text/plain', () => { contentType = 'text/plain'; }],
      ['form encoded', () => { contentType = 'application/x-www-form-urlencoded'; body = Buffer.from('a=1&b[c]=2'); }],
      ['2 MiB string', () => { body = Buffer.from(JSON.stringify({ name: 'x'.repeat(2 * 2 ** 20) })); }],
      ['200k nested arrays', () => { body = Buffer.from(`${'['.repeat(200_000)}${']'.repeat(200_000)}`); }],
    ];
    const [name, apply] = raw[c]!;
    apply();
    what += `; ${name}`;
  }
  return { method: tpl.method, path: tpl.path, contentType, auth, body: new Uint8Array(body), what: `${tpl.method} ${tpl.path}: ${what} (${auth})` };
}

class Session {
  cookie = ''; csrf = '';
}

async function send(t: Target, s: Session, q: Req, tpl: Template | undefined): Promise<Verdict> {
  const headers: Record<string, string> = {};
  if (q.contentType) headers['content-type'] = q.contentType;
  if (q.auth === 'token') headers.authorization = `Bearer ${tpl?.auth === 'admin' ? t.adminToken : t.userToken}`;
  if (q.auth === 'session' && s.cookie) { headers.cookie = s.cookie; headers['x-csrf-token'] = s.csrf; }
  let res: Response;
  try {
    res = await fetch(`http://127.0.0.1:${t.port}${q.path}`, { method: q.method, headers, body: q.method === "GET" ? undefined : Buffer.from(q.body), signal: AbortSignal.timeout(10_000) });
  } catch (e) {
    const err = e as Error;
    if (err.name === 'TimeoutError') return { outcome: 'hang', detail: `${q.method} ${q.path}: no answer within 10 s` };
    return { outcome: 'crash', detail: `${q.method} ${q.path}: request failed: ${err.message} ${(err.cause as Error)?.message ?? ''}` };
  }
  const text = await res.text();
  const where = `${q.method} ${q.path.replace(/[a-z0-9]{20,}/g, ':id')}`;
  if (res.status >= 500) return { outcome: 'crash', detail: `${where}: ${res.status} ${text.slice(0, 200)}` };
  const bad = messageProblem(text);
  if (bad) return { outcome: 'crash', detail: `${where}: ${res.status} answer holds ${bad}` };
  if (res.status < 400) return { outcome: 'ok', detail: String(res.status) };
  let j: { error?: { code?: unknown; message?: unknown }; type?: unknown; title?: unknown } | undefined;
  try { j = JSON.parse(text); } catch { /* judged below */ }
  const api = q.path.startsWith('/api/');
  const shaped = api ? typeof j?.error?.code === 'string' && typeof j?.error?.message === 'string' : typeof j?.type === 'string' && typeof j?.title === 'string';
  if (!shaped) return { outcome: 'crash', detail: `${where}: ${res.status} without a JSON error: ${res.headers.get('content-type')} ${text.slice(0, 120)}` };
  return { outcome: 'error', detail: `${res.status}` };
}

export async function startApiTarget(): Promise<{ target: Target; worker: Worker; log: () => string; died: () => string | undefined; close: () => Promise<void>; dir: string }> {
  const dir = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-apifuzz-'));
  const worker = new Worker(new URL('./api-server-worker.mjs', import.meta.url), { workerData: { dir }, stderr: true, stdout: true, execArgv: [] });
  let log = '';
  let death: string | undefined;
  worker.stderr.on('data', (d: Buffer) => { log = (log + d.toString()).slice(-20_000); });
  worker.stdout.on('data', () => undefined);
  worker.on('error', (e) => { death = `server worker error: ${e.message}`; });
  worker.on('exit', (c) => { death ??= `server worker exited with code ${c}`; });
  const target = await new Promise<Target>((resolve, reject) => {
    worker.once('message', resolve);
    worker.once('exit', () => reject(new Error(`the API fuzz server did not start: ${death}\n${log}`)));
  });
  return {
    target, worker, dir, log: () => log, died: () => death,
    close: async () => {
      if (!death) {
        worker.postMessage({ close: true });
        await new Promise((r) => { worker.once('message', r); setTimeout(r, 10_000).unref(); });
      }
      await worker.terminate();
      fs.rmSync(dir, { recursive: true, force: true });
    },
  };
}

async function login(t: Target, s: Session): Promise<void> {
  const res = await fetch(`http://127.0.0.1:${t.port}/api/auth/login`, {
    method: 'POST', headers: { 'content-type': 'application/json' }, body: JSON.stringify({ username: 'fuzzadmin', password: 'fuzz admin password' }),
  });
  if (res.status !== 200) throw new Error(`fuzz login failed: ${res.status} ${await res.text()}`);
  s.cookie = (res.headers.get('set-cookie') ?? '').split(';')[0]!;
  s.csrf = ((await res.json()) as { csrfToken: string }).csrfToken;
}

export async function runApiCampaign(o: CampaignOptions): Promise<Tally> {
  const srv = await startApiTarget();
  const t = new Tally();
  const s = new Session();
  try {
    await login(srv.target, s);
    const tpls = templates(srv.target);
    const judge = async (q: Req, tpl: Template | undefined, what: string) => {
      const t0 = performance.now();
      let v = await send(srv.target, s, q, tpl);
      const died = srv.died();
      if (died) v = { outcome: 'crash', detail: `${died}; after ${q.method} ${q.path}` };
      if (v.outcome === 'crash' && /\b5\d\d\b/.test(v.detail)) v = { ...v, detail: `${v.detail} | server log: ${srv.log().split('\n').slice(-6).join(' ').slice(0, 400)}` };
      t.add({ verdict: v, parts: {}, ms: performance.now() - t0, slow: false });
      if (v.outcome !== 'crash' && v.outcome !== 'hang') return;
      const sig = signature('api', { ...v, detail: v.detail.split(' | ')[0]! });
      const f = t.failures.get(sig);
      if (f) { f.count++; return; }
      const entry: { count: number; what: string; verdict: Verdict; fixture?: string } = { count: 1, what, verdict: v };
      t.failures.set(sig, entry);
      if (o.save !== false && q.body.length < 64 * 1024) {
        entry.fixture = saveFixture({ kind: 'api', what, method: q.method, path: q.path.replace(srv.target.workspaceId, ':workspace').replace(srv.target.elementId, ':element').replace(srv.target.adminId, ':admin').replace(srv.target.userId, ':user'), contentType: q.contentType, auth: q.auth, bodyHex: Buffer.from(q.body).toString('hex') }, v);
      }
    };
    let last = performance.now();
    for (let i = 0; i < o.cases && !srv.died(); i++) {
      const r = rng((Math.imul(o.seed, 0x9e3779b1) ^ Math.imul(i + 1, 0xc2b2ae35)) >>> 0);
      const tpl = tpls[Math.floor(r() * tpls.length)]!;
      const q = makeRequest(tpl, r);
      await judge(q, tpl, `${q.what} (case ${i})`);
      if (i % 50 === 49) {
        const me = await fetch(`http://127.0.0.1:${srv.target.port}/api/auth/me`, { headers: { authorization: `Bearer ${srv.target.userToken}` }, signal: AbortSignal.timeout(10_000) }).catch((e: Error) => ({ status: 0, text: e.message }));
        if (me.status !== 200) t.add({ verdict: { outcome: 'crash', detail: `server not answering /api/auth/me (${me.status}) after case ${i}` }, parts: {}, ms: 0, slow: false });
      }
      if (o.onProgress && performance.now() - last > 5_000) { last = performance.now(); o.onProgress(i + 1); }
    }
    // The API fixtures: replayed against this server.
    for (const f of listFixtures()) {
      if (f.kind !== 'api') continue;
      const p = f.path.replace(':workspace', srv.target.workspaceId).replace(':element', srv.target.elementId).replace(':admin', srv.target.adminId).replace(':user', srv.target.userId);
      const tpl = tpls.find((x) => x.method === f.method && x.path === p);
      await judge({ method: f.method, path: p, contentType: f.contentType, auth: f.auth, body: new Uint8Array(Buffer.from(f.bodyHex, 'hex')), what: f.what }, tpl, `fixture ${f.name}: ${f.what}`);
    }
  } finally {
    await srv.close();
  }
  return t;
}
