/**
 * The pipeline engine: runs validated plans as a graph of concurrently running nodes joined by bounded
 * queues. Packages flow on as soon as a node emits them; a full queue makes its producer wait. Several
 * runs share one ResourceManager (kernel workers, memory budget). Each run can be paused, resumed and
 * stopped; writers make their outputs visible only in `commit`, after every node finished.
 */
import { EventEmitter } from 'node:events';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { BoundedQueue } from './queue.ts';
import { validatePlan, type ValidPlan } from './plan.ts';
import type { NodeRegistry } from './registry.ts';
import { ResourceManager, type NodeShare, type ResourceOptions } from './resources.ts';
import type { NodeDefinition, NodeInstance, NodeIO, PointPackage, StreamInfo } from './types.ts';

export type RunState = 'running' | 'paused' | 'stopping' | 'stopped' | 'succeeded' | 'failed';

export interface NodeProgress {
  id: string;
  type: string;
  phase: string;
  /** 0..1 when the node knows, else derived from points seen / expected. */
  fraction: number;
  packagesIn: number;
  packagesOut: number;
  pointsIn: number;
  pointsOut: number;
  /** Points per second through the node (in for consumers, out for readers) over its active time. */
  pointsPerSecond: number;
  /** Time spent working (not waiting for input or on full queues), ms. */
  busyMs: number;
  msPerPackage: number;
  /** Fill of this node's input queues (packages) and their capacity. */
  queue: { size: number; capacity: number; highWater: number };
  /** Time this node's emits waited on full downstream queues, ms. */
  blockedMs: number;
  workers: number;
  done: boolean;
}

export interface RunProgress {
  id: string;
  state: RunState;
  /** 0..1 over all nodes. */
  fraction: number;
  elapsedMs: number;
  nodes: NodeProgress[];
}

export interface RunSummary extends RunProgress {
  error?: string;
  /** What nodes reported with `io.result`, by node id. */
  results: Record<string, Record<string, unknown>>;
}

export class RunStoppedError extends Error {
  constructor() {
    super('the run was stopped');
    this.name = 'RunStoppedError';
  }
}

export interface EngineOptions extends ResourceOptions {
  registry: NodeRegistry;
  /** Where runs make their scratch folders (default: the OS temp dir). */
  tmpRoot?: string;
}

export interface StartOptions {
  id?: string;
  /** Validation error messages name this (e.g. the plan file). */
  source?: string;
}

let runCounter = 0;

export class Engine {
  readonly resources: ResourceManager;
  readonly registry: NodeRegistry;
  private readonly tmpRoot: string;
  private runs = new Set<PipelineRun>();

  constructor(opts: EngineOptions) {
    this.registry = opts.registry;
    this.resources = new ResourceManager(opts);
    this.tmpRoot = opts.tmpRoot ?? os.tmpdir();
  }

  validate(raw: unknown, source?: string): ValidPlan {
    return validatePlan(raw, this.registry, source);
  }

  /** Validate and start a plan; throws PlanError before anything runs. */
  start(raw: unknown | ValidPlan, opts: StartOptions = {}): PipelineRun {
    const valid = isValid(raw) ? raw : this.validate(raw, opts.source);
    const id = opts.id ?? `run-${process.pid}-${++runCounter}`;
    // Worker threads take ~0.1 s to boot and load their kernels: start them while the nodes open.
    this.resources.warm();
    const run = new PipelineRun(id, valid, this.registry, this.resources, this.tmpRoot, this.activeRuns() + 1);
    this.runs.add(run);
    void run.done.catch(() => undefined).finally(() => this.runs.delete(run));
    return run;
  }

  activeRuns(): number {
    return this.runs.size;
  }

  /** Stop every run and the workers. */
  async close(): Promise<void> {
    await Promise.all([...this.runs].map((r) => { r.stop(); return r.done.catch(() => undefined); }));
    await this.resources.close();
  }
}

function isValid(x: unknown): x is ValidPlan {
  return !!x && typeof x === 'object' && 'order' in x && 'edges' in x && 'plan' in x;
}

interface NodeState {
  id: string;
  def: NodeDefinition;
  inst: NodeInstance;
  inQueues: Map<string, BoundedQueue<PointPackage>>;
  /** port → consumer queues */
  outQueues: Map<string, BoundedQueue<PointPackage>[]>;
  inputs: Record<string, StreamInfo>;
  outputs: Record<string, StreamInfo>;
  share: NodeShare | null;
  phase: string;
  fraction: number | null;
  packagesIn: number;
  packagesOut: number;
  pointsIn: number;
  pointsOut: number;
  waitMs: number;
  blockedMs: number;
  startedAt: number;
  endedAt: number | null;
  results: Record<string, unknown>;
}

export class PipelineRun extends EventEmitter {
  state: RunState = 'running';
  readonly done: Promise<RunSummary>;
  private readonly nodes = new Map<string, NodeState>();
  private readonly abort = new AbortController();
  private gate: Promise<void> | null = null;
  private openGate: (() => void) | null = null;
  private readonly t0 = performance.now();
  private pausedAt = 0;
  private pausedMs = 0;
  private error: Error | null = null;
  private readonly tmpDir: string;
  readonly maxPackagePoints: number;

  constructor(
    readonly id: string,
    readonly plan: ValidPlan,
    registry: NodeRegistry,
    private readonly rm: ResourceManager,
    tmpRoot: string,
    concurrentRuns: number,
  ) {
    super();
    const s = plan.plan.settings;
    const capacity = s.queueCapacity ?? 4;
    const nodeCount = plan.nodes.length;
    // Budget per run: an equal part of the manager's memory; packages default to what lets every queue be
    // full at ~64 bytes per point (real packages are smaller), capped at 256 Ki points.
    const runBudget = Math.floor(rm.memoryBudget / Math.max(1, concurrentRuns));
    this.maxPackagePoints = s.maxPackagePoints ?? Math.max(1024, Math.min(1 << 18, Math.floor(runBudget / (64 * (capacity + 2) * nodeCount))));
    this.tmpDir = fs.mkdtempSync(path.join(tmpRoot, `vantage-${id.replace(/[^A-Za-z0-9_-]/g, '_')}-`));
    for (const n of plan.nodes) {
      const def = registry.get(n.type)!;
      const inQueues = new Map(Object.keys(def.inputs).map((p) => [p, new BoundedQueue<PointPackage>(capacity)]));
      this.nodes.set(n.id, {
        id: n.id, def, inst: def.create(n.options as never, { nodeId: n.id }), inQueues, outQueues: new Map(Object.keys(def.outputs).map((p) => [p, []])),
        inputs: {}, outputs: {}, share: null, phase: 'waiting', fraction: null,
        packagesIn: 0, packagesOut: 0, pointsIn: 0, pointsOut: 0, waitMs: 0, blockedMs: 0, startedAt: 0, endedAt: null, results: {},
      });
    }
    for (const e of plan.edges) this.nodes.get(e.from.node)!.outQueues.get(e.from.port)!.push(this.nodes.get(e.to.node)!.inQueues.get(e.to.port)!);
    const budgetPerNode = Math.floor(runBudget / Math.max(1, nodeCount));
    this.done = this.execute(budgetPerNode, s.workers);
    this.done.catch(() => undefined);
  }

  pause(): void {
    if (this.state !== 'running') return;
    this.state = 'paused';
    this.pausedAt = performance.now();
    this.gate = new Promise((r) => { this.openGate = r; });
    this.emit('state', this.state);
  }

  resume(): void {
    if (this.state !== 'paused') return;
    this.state = 'running';
    this.pausedMs += performance.now() - this.pausedAt;
    this.openGate?.();
    this.gate = null;
    this.emit('state', this.state);
  }

  /** Stop: nodes are interrupted at their next package or checkpoint; writers discard their outputs. */
  stop(): void {
    if (this.state === 'stopped' || this.state === 'succeeded' || this.state === 'failed' || this.state === 'stopping') return;
    if (this.state === 'paused') this.pausedMs += performance.now() - this.pausedAt;
    this.state = 'stopping';
    this.abort.abort(new RunStoppedError());
    this.openGate?.();
    this.gate = null;
    for (const n of this.nodes.values()) for (const q of n.inQueues.values()) q.fail(new RunStoppedError());
    this.emit('state', this.state);
  }

  private async waitGate(): Promise<void> {
    while (this.gate) await this.gate;
    if (this.abort.signal.aborted) throw new RunStoppedError();
  }

  progress(): RunProgress {
    const now = performance.now();
    const active = this.state === 'paused' ? this.pausedAt : now;
    const nodes: NodeProgress[] = [];
    for (const id of this.plan.order) {
      const n = this.nodes.get(id)!;
      const end = n.endedAt ?? active;
      const busyMs = n.startedAt ? Math.max(0, end - n.startedAt - n.waitMs - n.blockedMs) : 0;
      const queues = [...n.inQueues.values()];
      const expected = Object.values(n.inputs)[0]?.pointCount ?? Object.values(n.outputs)[0]?.pointCount ?? 0;
      const seen = n.def.kind === 'reader' ? n.pointsOut : n.pointsIn;
      const fraction = n.endedAt ? 1 : n.fraction ?? (expected ? Math.min(0.99, seen / expected) : 0);
      nodes.push({
        id, type: n.def.type, phase: n.phase, fraction,
        packagesIn: n.packagesIn, packagesOut: n.packagesOut, pointsIn: n.pointsIn, pointsOut: n.pointsOut,
        pointsPerSecond: busyMs > 0 ? (seen / busyMs) * 1000 : 0,
        busyMs, msPerPackage: busyMs / Math.max(1, n.def.kind === 'reader' ? n.packagesOut : n.packagesIn),
        queue: { size: queues.reduce((a, q) => a + q.size, 0), capacity: queues.reduce((a, q) => a + q.capacity, 0), highWater: Math.max(0, ...queues.map((q) => q.highWater)) },
        blockedMs: n.blockedMs, workers: n.share?.workers ?? 0, done: n.endedAt !== null,
      });
    }
    return {
      id: this.id, state: this.state,
      fraction: nodes.reduce((a, n) => a + n.fraction, 0) / Math.max(1, nodes.length),
      elapsedMs: active - this.t0 - this.pausedMs,
      nodes,
    };
  }

  private io(n: NodeState, budget: number, workerCap?: number): NodeIO {
    const run = this;
    const share = this.rm.share(`${this.id}/${n.id}`, () => this.waitGate(), workerCap);
    n.share = share;
    return {
      inputs: n.inputs,
      maxPackagePoints: this.maxPackagePoints,
      memoryBudget: budget,
      tmpDir: path.join(this.tmpDir, n.id),
      run: {
        id: this.id,
        plan: { ...this.plan.plan, nodes: this.plan.nodes.map((x) => ({ id: x.id, type: x.type, options: x.options })) },
      },
      signal: this.abort.signal,
      kernels: share,
      checkpoint: () => this.waitGate(),
      report(phase, fraction) {
        n.phase = phase;
        if (fraction !== undefined) n.fraction = Math.max(0, Math.min(1, fraction));
      },
      result(values) {
        Object.assign(n.results, values);
      },
      input(port?: string) {
        const names = [...n.inQueues.keys()];
        const p = port ?? (names.length === 1 ? names[0] : undefined);
        const q = p === undefined ? undefined : n.inQueues.get(p);
        if (!q) throw new Error(`node ${n.id} has no input "${port}" (inputs: ${names.join(', ')})`);
        return {
          [Symbol.asyncIterator]() {
            return {
              async next(): Promise<IteratorResult<PointPackage>> {
                await run.waitGate();
                const t0 = performance.now();
                const pkg = await q.pop();
                n.waitMs += performance.now() - t0;
                if (!pkg) return { done: true, value: undefined };
                await run.waitGate();
                n.packagesIn++;
                n.pointsIn += pkg.count;
                return { done: false, value: pkg };
              },
            };
          },
        };
      },
      async emit(pkg, port?: string) {
        const names = [...n.outQueues.keys()];
        const p = port ?? (names.length === 1 ? names[0] : undefined);
        const qs = p === undefined ? undefined : n.outQueues.get(p);
        if (!qs) throw new Error(`node ${n.id} has no output "${port}" (outputs: ${names.join(', ')})`);
        if (pkg.count > run.maxPackagePoints) throw new Error(`node ${n.id} emitted ${pkg.count} points, more than the package limit of ${run.maxPackagePoints}`);
        await run.waitGate();
        const t0 = performance.now();
        // Fan-out: the first consumer gets the package, the others a copy (nodes may change packages in place).
        await Promise.all(qs.map((q, i) => q.push(i === 0 ? pkg : clonePackage(pkg))));
        n.blockedMs += performance.now() - t0;
        n.packagesOut++;
        n.pointsOut += pkg.count;
      },
    };
  }

  private async execute(budget: number, workerCap?: number): Promise<RunSummary> {
    await new Promise((r) => setImmediate(r)); // let the caller attach listeners
    try {
      // Open in dependency order: each node sees its producers' stream infos.
      for (const id of this.plan.order) {
        const n = this.nodes.get(id)!;
        for (const e of this.plan.edges) if (e.to.node === id) n.inputs[e.to.port] = this.nodes.get(e.from.node)!.outputs[e.from.port];
        checkRequired(n);
        n.outputs = await n.inst.open(n.inputs);
        for (const port of Object.keys(n.def.outputs)) {
          if (!n.outputs[port]) throw new Error(`node ${id} (${n.def.type}) did not describe its output "${port}"`);
          if (n.def.kind === 'filter' && n.outputs[port].rewritten === undefined) n.outputs[port] = { ...n.outputs[port], rewritten: rewrittenBy(n.def, n.inputs) };
        }
      }
      const tasks = this.plan.order.map(async (id) => {
        const n = this.nodes.get(id)!;
        const io = this.io(n, budget, workerCap);
        fs.mkdirSync(io.tmpDir, { recursive: true });
        n.startedAt = performance.now();
        n.phase = 'running';
        try {
          await n.inst.run(io);
          // Drain inputs the node did not read (e.g. a writer that stopped early) so producers finish.
          for (const q of n.inQueues.values()) while (await q.pop());
          n.endedAt = performance.now();
          n.phase = 'done';
          for (const qs of n.outQueues.values()) for (const q of qs) q.close();
        } catch (e) {
          n.phase = 'failed';
          const err = this.abort.signal.aborted ? new RunStoppedError() : withNode(e as Error, n);
          if (!this.error) this.error = err;
          // Fail the whole graph: everyone blocked on a queue wakes up with the error.
          for (const m of this.nodes.values()) {
            for (const q of m.inQueues.values()) q.fail(err);
          }
          if (!this.abort.signal.aborted) this.abort.abort(err);
          throw err;
        } finally {
          n.share?.close(this.error ?? undefined);
        }
      });
      const settled = await Promise.allSettled(tasks);
      const failed = settled.find((s) => s.status === 'rejected');
      if (failed) throw this.error ?? (failed as PromiseRejectedResult).reason;
      for (const id of this.plan.order) await this.nodes.get(id)!.inst.commit?.();
      this.state = 'succeeded';
      return this.summary();
    } catch (e) {
      const err = this.error ?? (e as Error);
      await Promise.allSettled([...this.nodes.values()].map((n) => n.inst.abort?.()));
      this.state = err instanceof RunStoppedError || this.abort.signal.reason instanceof RunStoppedError ? 'stopped' : 'failed';
      this.error = err;
      const s = this.summary();
      throw Object.assign(err, { summary: s });
    } finally {
      fs.rmSync(this.tmpDir, { recursive: true, force: true });
      this.emit('state', this.state);
    }
  }

  private summary(): RunSummary {
    const results: Record<string, Record<string, unknown>> = {};
    for (const [id, n] of this.nodes) if (Object.keys(n.results).length) results[id] = n.results;
    return { ...this.progress(), error: this.error?.message, results };
  }
}

function withNode(e: Error, n: NodeState): Error {
  if (e.message.startsWith(`node ${n.id}`)) return e;
  const err = new Error(`node ${n.id} (${n.def.type}): ${e.message}`);
  err.stack = e.stack;
  return err;
}

function checkRequired(n: NodeState): void {
  for (const [port, info] of Object.entries(n.inputs)) {
    const have = new Set(['X', 'Y', 'Z', ...info.dimensions.map((d) => d.name)]);
    const missing = n.def.requires.filter((a) => !have.has(a));
    if (missing.length) throw new Error(`node ${n.id} (${n.def.type}) needs attribute${missing.length > 1 ? 's' : ''} ${missing.join(', ')} on input "${port}", which carries ${[...have].join(', ')}`);
  }
}

/** A filter's `StreamInfo.rewritten` by default: its inputs' list, plus what it produces that an input already carried. */
function rewrittenBy(def: NodeDefinition, inputs: Record<string, StreamInfo>): string[] {
  const out = new Set<string>();
  for (const info of Object.values(inputs)) {
    for (const a of info.rewritten ?? []) out.add(a);
    for (const a of def.produces) if (info.dimensions.some((d) => d.name === a)) out.add(a);
  }
  return [...out];
}

export function clonePackage(p: PointPackage): PointPackage {
  const attributes: PointPackage['attributes'] = {};
  for (const [k, v] of Object.entries(p.attributes)) attributes[k] = v.slice() as typeof v;
  return { seq: p.seq, start: p.start, count: p.count, X: p.X.slice(), Y: p.Y.slice(), Z: p.Z.slice(), attributes };
}
