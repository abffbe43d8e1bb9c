/**
 * A fuzz worker thread: runs one case at a time and answers with its verdicts.
 * - file cases: the bytes are written to a private temp folder, then read through the reader API (header and
 *   every point: `openPointFile` + `chunks()`) and through `vantage info --json` in process (`main` of
 *   apps/cli, stdout and stderr captured), so the user-facing message is judged too;
 * - plan cases: a JSON plan through `validatePlan` with the built-in node registry.
 * Hangs and deaths are the parent's business (it times cases out and watches for exits).
 */
import fs from 'node:fs';
import path from 'node:path';
import { parentPort, workerData } from 'node:worker_threads';
import { LasError, openPointFile } from '@vantage/las';
import { PlanError, applySettings, builtinRegistry, validatePlan } from '@vantage/pipeline';
import { main } from '../../apps/cli/src/main.ts';
import { commandVerdict, messageProblem, readerVerdict, worst, type Verdict } from './verdict.ts';

export type CaseRequest =
  | { id: number; kind: 'file'; ext: string; bytes: Uint8Array }
  | { id: number; kind: 'plan'; plan: string; settings: string[] };

export interface CaseReply {
  id: number;
  verdict: Verdict;
  /** Per part (reader, info, plan) for the report. */
  parts: Record<string, Verdict>;
  ms: number;
  /** This worker's isolate after the case: heap + external (incl. WASM memory), bytes. */
  memory: number;
  /** How much that grew during the case (bytes; negative when it shrank). */
  grew: number;
}

const dir: string = workerData.dir;
fs.mkdirSync(dir, { recursive: true });
const registry = builtinRegistry();

// Everything the code under test prints goes here, not to the campaign's terminal.
let out = '', err = '';
const capture = (which: 'out' | 'err') => (chunk: unknown, enc?: unknown, cb?: unknown): boolean => {
  const s = typeof chunk === 'string' ? chunk : Buffer.from(chunk as Uint8Array).toString('utf8');
  if (which === 'out') out += s; else err += s;
  const done = typeof enc === 'function' ? enc : cb;
  if (typeof done === 'function') (done as () => void)();
  return true;
};
process.stdout.write = capture('out') as typeof process.stdout.write;
process.stderr.write = capture('err') as typeof process.stderr.write;

/** Descriptors of this process still open on `file` (each worker has its own files, so the count is this case's). */
function openDescriptors(file: string): number {
  let n = 0;
  for (const fd of fs.readdirSync('/proc/self/fd')) {
    try { if (fs.readlinkSync(`/proc/self/fd/${fd}`) === file) n++; } catch { /* closed meanwhile */ }
  }
  return n;
}

/** Node's own warnings about handles closed by the garbage collector: reported by openDescriptors, per case. */
const gcNoise = (s: string) => s.split('\n').filter((l) => !/^\(node:\d+\) (Warning: Closing file descriptor|\[DEP0137\])|^\(Use `node --trace-warnings/.test(l)).join('\n');

async function readAll(file: string): Promise<Verdict> {
  try {
    const r = await openPointFile(file);
    try {
      let n = 0;
      for await (const c of r.chunks({ maxPoints: 1 << 16 })) n += c.count;
      return { outcome: 'ok', detail: `${n} points` };
    } finally {
      await r.close();
    }
  } catch (e) {
    return readerVerdict(e, (x) => x instanceof LasError);
  }
}

async function info(file: string): Promise<Verdict> {
  out = ''; err = '';
  let rc: number;
  try {
    rc = await main(['node', 'vantage', 'info', file, '--json']);
  } catch (e) {
    return { outcome: 'crash', detail: `main threw: ${(e as Error)?.name}: ${String((e as Error)?.message).slice(0, 300)}` };
  }
  return commandVerdict(rc, out, gcNoise(err), file);
}

/** The plan API: validatePlan (after applySettings, as `vantage run --set` does) must throw nothing but a PlanError. */
function plan(text: string, settings: string[]): Verdict {
  let parsed: unknown;
  try { parsed = JSON.parse(text); } catch { return { outcome: 'error', detail: 'not JSON' }; }
  try {
    const raw = applySettings(parsed, settings);
    validatePlan(raw, registry, 'fuzz.json');
    return { outcome: 'ok', detail: '' };
  } catch (e) {
    if (!(e instanceof PlanError)) return { outcome: 'crash', detail: `not a PlanError: ${(e as Error)?.name}: ${String((e as Error)?.message).slice(0, 300)}` };
    const unnamed = e.issues.find((i) => !i.path || !i.message);
    if (!e.issues.length || unnamed) return { outcome: 'crash', detail: `PlanError without node/field: ${e.message.slice(0, 300)}` };
    const p = messageProblem(e.message, Infinity);
    return p ? { outcome: 'crash', detail: `PlanError with ${p}` } : { outcome: 'error', detail: e.issues[0]!.path };
  }
}

/** `vantage pipeline validate <plan> [--set …]` in process: a clean listing of issues, or valid. */
async function validateCli(text: string, settings: string[]): Promise<Verdict> {
  const file = path.join(dir, 'plan.json');
  fs.writeFileSync(file, text);
  out = ''; err = '';
  try {
    const rc = await main(['node', 'vantage', 'pipeline', 'validate', file, ...settings.flatMap((s) => ['--set', s])]);
    return commandVerdict(rc, out, gcNoise(err), file, { json: false, listing: true });
  } catch (e) {
    return { outcome: 'crash', detail: `main threw: ${(e as Error)?.name}: ${String((e as Error)?.message).slice(0, 300)}` };
  } finally {
    fs.rmSync(file, { force: true });
  }
}

async function run(req: CaseRequest): Promise<Omit<CaseReply, 'id' | 'ms' | 'memory' | 'grew'>> {
  if (req.kind === 'plan') {
    const api = plan(req.plan, req.settings);
    const cli = await validateCli(req.plan, req.settings);
    return { verdict: worst(api, cli), parts: { plan: api, cli } };
  }
  const file = path.join(dir, `case${req.ext}`);
  fs.writeFileSync(file, req.bytes);
  try {
    const reader = await readAll(file);
    const cli = await info(file);
    const leaked = openDescriptors(file);
    const leak: Verdict = leaked ? { outcome: 'crash', detail: `${leaked} file descriptor(s) of the input left open after the command ended` } : { outcome: 'ok', detail: '' };
    return { verdict: worst(worst(reader, cli), leak), parts: { reader, info: cli, ...(leaked ? { leak } : {}) } };
  } finally {
    fs.rmSync(file, { force: true });
  }
}

parentPort!.on('message', async (req: CaseRequest) => {
  const t0 = performance.now();
  const m0 = process.memoryUsage();
  const r = await run(req);
  const m = process.memoryUsage();
  const memory = m.heapUsed + m.external;
  parentPort!.postMessage({ id: req.id, ...r, ms: performance.now() - t0, memory, grew: memory - m0.heapUsed - m0.external } satisfies CaseReply);
});
parentPort!.postMessage({ ready: true });
