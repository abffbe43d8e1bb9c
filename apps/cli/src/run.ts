/** `vantage run <plan.json>` and `vantage pipeline nodes`: the pipeline engine from the command line. */
import fs from 'node:fs';
import path from 'node:path';
import {
  Engine, JobManager, PlanError, applySettings, builtinRegistry, materializePlan, type NodeDescription, type RunProgress, type RunSummary,
} from '@vantage/pipeline';
import { Store } from '@vantage/store';
import type { ClusterConnection } from '@vantage/pipeline/cluster';
import { clusterSettings, redactUrl } from '@vantage/cluster/config';
import { StoppedError, onStop } from './lifecycle.ts';

const fmt = (n: number): string => Math.round(n).toLocaleString('en-US');
const secs = (ms: number): string => `${(ms / 1000).toFixed(2)} s`;

export interface RunOptions {
  set?: string[];
  workers?: number;
  memory?: number;
  packagePoints?: number;
  store?: string;
  json?: boolean;
  progress?: boolean;
  /** Cluster mode: kernel tasks as queue jobs for `vantage worker` processes (both needed; see @vantage/pipeline/cluster). */
  redis?: string;
  storage?: string;
  /**
   * Cluster mode: the shared database (catalog and jobs). The plan's stores are then the cluster's, reached
   * through this host's folder `store` (Store.connect with `storage`): every store option of the plan is bound
   * to it, as a server binds them to its own, and the datasets the plan uses are made local before it runs.
   */
  db?: string;
}

function readPlan(file: string): unknown {
  let text: string;
  try {
    text = fs.readFileSync(file, 'utf8');
  } catch (e) {
    throw new Error(`cannot read plan ${file}: ${(e as NodeJS.ErrnoException).code === 'ENOENT' ? 'no such file' : (e as Error).message}`);
  }
  try {
    return JSON.parse(text);
  } catch (e) {
    throw new Error(`plan ${file} is not valid JSON: ${(e as Error).message}`);
  }
}

function table(rows: string[][], right: Set<number>): string {
  const w = rows[0].map((_, c) => Math.max(...rows.map((r) => r[c].length)));
  return rows.map((r) => r.map((v, c) => (right.has(c) ? v.padStart(w[c]) : v.padEnd(w[c]))).join('  ')).join('\n');
}

/** One line per node: phase, packages, points/s, queue fill, workers. */
export function progressTable(p: RunProgress): string {
  const rows = [['node', 'type', 'phase', 'done', 'packages in/out', 'points in/out', 'points/s', 'queue', 'workers']];
  for (const n of p.nodes) {
    rows.push([
      n.id, n.type, n.phase, `${(n.fraction * 100).toFixed(0)}%`, `${fmt(n.packagesIn)}/${fmt(n.packagesOut)}`,
      `${fmt(n.pointsIn)}/${fmt(n.pointsOut)}`, fmt(n.pointsPerSecond), `${n.queue.size}/${n.queue.capacity}`, String(n.workers),
    ]);
  }
  return `${p.state} ${secs(p.elapsedMs)} ${(p.fraction * 100).toFixed(0)}%\n${table(rows, new Set([3, 4, 5, 6, 7, 8]))}`;
}

function summaryText(s: RunSummary): string {
  const rows = [['node', 'type', 'packages in/out', 'points in/out', 'busy', 'ms/package', 'points/s', 'max queue', 'blocked']];
  for (const n of s.nodes) {
    rows.push([n.id, n.type, `${fmt(n.packagesIn)}/${fmt(n.packagesOut)}`, `${fmt(n.pointsIn)}/${fmt(n.pointsOut)}`, secs(n.busyMs),
      n.msPerPackage.toFixed(1), fmt(n.pointsPerSecond), `${n.queue.highWater}/${n.queue.capacity}`, secs(n.blockedMs)]);
  }
  const lines = [`${s.state} in ${secs(s.elapsedMs)}`, table(rows, new Set([2, 3, 4, 5, 6, 7, 8]))];
  for (const [id, r] of Object.entries(s.results)) {
    const { warnings, ...values } = r as Record<string, unknown>;
    for (const w of Array.isArray(warnings) ? warnings : []) lines.push(`${id}: warning: ${String(w)}`);
    const show = (v: unknown): string => (typeof v === 'number' ? (Number.isInteger(v) ? fmt(v) : v.toPrecision(6)) : v !== null && typeof v === 'object' && !Array.isArray(v) ? JSON.stringify(v) : String(v));
    lines.push(`${id}: ${Object.entries(values).map(([k, v]) => `${k} ${show(v)}`).join(', ')}`);
  }
  return lines.join('\n');
}

/** A live view on stderr: redrawn in place on a terminal, a line every few seconds otherwise. */
class LiveView {
  private lines = 0;
  private last = 0;
  constructor(private readonly tty: boolean) {}
  draw(p: RunProgress): void {
    if (this.tty) {
      const text = progressTable(p);
      if (this.lines) process.stderr.write(`\x1b[${this.lines}F\x1b[J`);
      process.stderr.write(`${text}\n`);
      this.lines = text.split('\n').length;
    } else if (performance.now() - this.last > 2000) {
      this.last = performance.now();
      process.stderr.write(`${p.state} ${secs(p.elapsedMs)} ${p.nodes.map((n) => `${n.id} ${n.phase} ${(n.fraction * 100).toFixed(0)}% ${fmt(n.pointsPerSecond)} pts/s q${n.queue.size}/${n.queue.capacity}`).join(' | ')}\n`);
    }
  }
  clear(): void {
    if (this.tty && this.lines) process.stderr.write(`\x1b[${this.lines}F\x1b[J`);
    this.lines = 0;
  }
}

export async function runCmd(planFile: string, o: RunOptions): Promise<void> {
  const raw = applySettings(readPlan(planFile), o.set ?? [], planFile, builtinRegistry());
  if (o.packagePoints) (raw as { settings?: Record<string, unknown> }).settings = { ...(raw as { settings?: Record<string, unknown> }).settings, maxPackagePoints: o.packagePoints };
  const view = new LiveView(!!process.stderr.isTTY);
  const showProgress = !o.json && o.progress !== false;
  // Everything made here is closed in `finally`, whatever fails first.
  let engine: Engine | undefined, jobs: JobManager | null = null;
  let remote: ClusterConnection | null = null;
  let store: Store | null = null;
  let offStop = () => {};
  try {
    const shared = await clusterSettings({ redis: o.redis, storage: o.storage, db: o.db });
    // Embedded, the store is the folder the jobs database lives in; with --db, this host's folder is made.
    if (!shared.db && o.store && !(fs.existsSync(o.store) && fs.statSync(o.store).isDirectory())) throw new Error(`--store ${o.store}: no such folder`);
    // A plan on files needs no store (VANTAGE_DB set for a cluster's processes does not make it one); with
    // --store, the cluster's store through this host's folder.
    if (shared.db && o.store) {
      if (!shared.storage) throw new Error('--db: the cluster\'s catalog is opened with the storage of its payloads: give --storage (or VANTAGE_STORAGE) too');
      store = await Store.connect(o.store, { create: true, storage: shared.storage, db: shared.db });
      // The plan's stores are the cluster's: its nodes' store options name this host's folder, which the
      // stages' Store.open resolves to the connected store.
      builtinRegistry().bindStore(raw, o.store);
    }
    // Loaded only in cluster mode: the embedded default does not pay for BullMQ and the AWS SDK.
    remote = shared.redis ? await (await import('@vantage/pipeline/cluster')).clusterKernelsFor(shared) : null;
    if (remote && (await remote.workers()) === 0) process.stderr.write(`vantage: no \`vantage worker\` is connected to ${redactUrl(shared.redis!)} yet; the plan's kernel tasks wait for one\n`);
    engine = new Engine({ registry: builtinRegistry(), threads: o.workers, memoryBudget: o.memory, remote: remote ?? undefined });
    const prepare = store ? (plan: unknown) => materializePlan(store!, builtinRegistry(), o.store!, plan) : undefined;
    jobs = o.store ? await JobManager.open({ engine, ...(shared.db ? { db: shared.db } : { dbPath: path.join(o.store, 'jobs.sqlite') }), prepare }) : null;
    const valid = engine.validate(raw, planFile);
    let summary: RunSummary;
    let jobId: string | undefined;
    if (jobs) {
      const job = await jobs.submit(raw, { processId: path.basename(planFile, '.json'), inputs: Object.fromEntries((o.set ?? []).map((s) => s.split(/=(.*)/s).slice(0, 2))) });
      jobId = job.id;
      // Stopped, the job stays "running" in the jobs database, as when a server stops: the next server
      // on the store resumes it.
      const stopped = new Promise<never>((_, reject) => {
        offStop = onStop((sig) => reject(new StoppedError(sig, `job ${job.id}`, `a server on ${o.store} resumes it`)));
      });
      const timer = showProgress ? setInterval(() => void jobs!.get(job.id).then((j) => { if (j?.detail) view.draw(j.detail); }, () => undefined), 250) : null;
      try {
        const done = await Promise.race([jobs.wait(job.id), stopped]);
        if (done.state !== 'successful') throw new Error(done.message);
        summary = { ...(done.detail as RunProgress), results: done.results ?? {} };
      } finally {
        if (timer) clearInterval(timer);
        view.clear();
      }
    } else {
      const run = engine.start(valid, { source: planFile });
      let stopSignal: NodeJS.Signals | undefined;
      offStop = onStop((sig) => { stopSignal = sig; run.stop(); });
      const timer = showProgress ? setInterval(() => view.draw(run.progress()), 250) : null;
      try {
        summary = await run.done;
      } catch (e) {
        // Stopped, the writers discard what they wrote: outputs appear only when a whole run succeeds.
        if (stopSignal && run.state === 'stopped') throw new StoppedError(stopSignal, `run of ${planFile}`, 'no output written');
        throw e;
      } finally {
        if (timer) clearInterval(timer);
        view.clear();
      }
    }
    if (remote) summary.results.cluster = { kernelTasks: remote.stats.tasks, workers: Object.keys(remote.stats.byWorker).length };
    if (o.json) process.stdout.write(`${JSON.stringify({ ...(jobId ? { job: jobId } : {}), ...summary }, null, 2)}\n`);
    else process.stdout.write(`${summaryText(summary)}\n`);
  } catch (e) {
    if (e instanceof PlanError) throw new Error(e.message);
    throw e;
  } finally {
    offStop();
    await jobs?.close();
    await engine?.close();
    await remote?.close();
    await store?.close();
  }
}

function describeNode(d: NodeDescription): string {
  const props = (d.options as { properties?: Record<string, { type?: string; default?: unknown; description?: string; enum?: unknown[] }>; required?: string[] }).properties ?? {};
  const req = new Set((d.options as { required?: string[] }).required ?? []);
  const ports = (p: Record<string, string>) => Object.entries(p).map(([k, v]) => `${k}: ${v}`).join(', ') || '-';
  const lines = [`${d.type}  (${d.kind})`, `  ${d.description}`, `  inputs: ${ports(d.inputs)}; outputs: ${ports(d.outputs)}`];
  if (d.requires.length) lines.push(`  requires: ${d.requires.join(', ')}`);
  if (d.produces.length) lines.push(`  produces: ${d.produces.join(', ')}`);
  if (d.twin) lines.push(`  twin: ${d.twin} (setting one of its options switches a node to it)`);
  for (const [k, v] of Object.entries(props)) {
    const type = v.enum ? v.enum.map(String).join('|') : v.type ?? 'any';
    const def = v.default !== undefined ? ` = ${JSON.stringify(v.default)}` : req.has(k) ? ' (required)' : '';
    lines.push(`    ${k}: ${type}${def}${v.description ? `  - ${v.description}` : ''}`);
  }
  return lines.join('\n');
}

export function nodesCmd(o: { json?: boolean }): void {
  const list = builtinRegistry().list();
  process.stdout.write(o.json ? `${JSON.stringify(list, null, 2)}\n` : `${list.map(describeNode).join('\n\n')}\n`);
}

export function validateCmd(planFile: string, o: { set?: string[]; json?: boolean }): void {
  const raw = applySettings(readPlan(planFile), o.set ?? [], planFile, builtinRegistry());
  const v = new Engine({ registry: builtinRegistry(), threads: 1 });
  try {
    const p = v.validate(raw, planFile);
    process.stdout.write(o.json ? `${JSON.stringify({ valid: true, order: p.order }, null, 2)}\n` : `${planFile}: valid (${p.order.join(' -> ')})\n`);
  } finally {
    void v.close();
  }
}
