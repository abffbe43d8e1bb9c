/**
 * Pipeline plans: JSON files of nodes and the connections between them. `validatePlan` checks the shape
 * (zod), each node's options against its type's schema, the ports and their types, and that the graph is
 * acyclic, and reports every problem with the node and field it concerns.
 */
import { z } from 'zod';
import type { NodeRegistry } from './registry.ts';

const NODE_ID = /^[A-Za-z_][A-Za-z0-9_-]{0,63}$/;

export const PlanSettingsSchema = z.object({
  maxPackagePoints: z.number().int().min(1).max(1 << 24).optional().describe('largest package in points (default: chosen by the resource manager)'),
  queueCapacity: z.number().int().min(1).max(1024).optional().describe('packages each node input may hold before its producers wait (default 4)'),
  workers: z.number().int().min(1).max(256).optional().describe('most kernel worker threads this plan may use'),
}).strict();

export const PlanSchema = z.object({
  $schema: z.string().optional(),
  name: z.string().min(1).max(200).optional(),
  description: z.string().max(10_000).optional(),
  settings: PlanSettingsSchema.default({}),
  nodes: z.array(z.object({
    id: z.string().regex(NODE_ID, 'a node id is a letter or "_" followed by letters, digits, "_" or "-"'),
    type: z.string().min(1),
    description: z.string().max(10_000).optional(),
    options: z.record(z.string(), z.unknown()).default({}),
  }).strict()).min(1, 'a plan needs at least one node'),
  connections: z.array(z.object({
    from: z.string().min(1).describe('"node" or "node.port"'),
    to: z.string().min(1).describe('"node" or "node.port"'),
  }).strict()).default([]),
}).strict();

export type PlanInput = z.input<typeof PlanSchema>;
export type Plan = z.output<typeof PlanSchema>;
export type PlanSettings = z.output<typeof PlanSettingsSchema>;

export interface PlanIssue {
  /** e.g. "nodes.outliers.options.k" or "connections[1].to". */
  path: string;
  message: string;
}

export class PlanError extends Error {
  constructor(readonly issues: PlanIssue[], readonly source?: string) {
    super(`invalid pipeline plan${source ? ` ${source}` : ''}:\n${issues.map((i) => `  - ${i.path}: ${i.message}`).join('\n')}`);
    this.name = 'PlanError';
  }
}

/** A node of a validated plan, with its options parsed (defaults filled in). */
export interface ResolvedNode {
  id: string;
  type: string;
  options: Record<string, unknown>;
}

export interface Edge {
  from: { node: string; port: string };
  to: { node: string; port: string };
}

export interface ValidPlan {
  plan: Plan;
  nodes: ResolvedNode[];
  edges: Edge[];
  /** Node ids in an order where every producer comes before its consumers. */
  order: string[];
}

function zodPath(prefix: string, p: PropertyKey[]): string {
  let s = prefix;
  for (const k of p) s += typeof k === 'number' ? `[${k}]` : s ? `.${String(k)}` : String(k);
  return s || '(plan)';
}

function issuesOf(e: z.ZodError, prefix: string): PlanIssue[] {
  return e.issues.map((i) => ({ path: zodPath(prefix, i.path), message: i.message }));
}

/** Parse a `--set node.option=value` override: JSON when it parses as JSON, else the plain string. */
export function parseSetting(s: string): { node: string; option: string[]; value: unknown } {
  // Issues name the setting as written: a malformed one may have no node or option to name.
  const eq = s.indexOf('=');
  if (eq < 0) throw new PlanError([{ path: `--set ${s}`, message: 'a setting is node.option=value' }]);
  const key = s.slice(0, eq).trim();
  const raw = s.slice(eq + 1);
  const parts = key.split('.');
  if (parts.length < 2 || parts.some((p) => !p)) throw new PlanError([{ path: `--set ${s}`, message: 'a setting names node.option (e.g. read.path=in.laz)' }]);
  let value: unknown = raw;
  const t = raw.trim();
  if (t !== '' && /^(-?\d|\[|\{|"|true$|false$|null$)/.test(t)) {
    try { value = JSON.parse(t); } catch { value = raw; }
  }
  return { node: parts[0], option: parts.slice(1), value };
}

const isObject = (v: unknown): v is Record<string, unknown> => typeof v === 'object' && v !== null && !Array.isArray(v);

/**
 * Apply `node.option=value` settings to a raw plan (a copy is returned). Runs before validation, so the plan
 * may be anything a file holds: what the settings cannot be applied to is a PlanError (naming `source`),
 * like unknown nodes.
 *
 * With a registry, a node whose settings name options that only its type's twin has (`NodeDefinition.twin`)
 * becomes a node of the twin type: `--set read.dataset=ID --set read.store=DIR` turns a `readers.las` into a
 * `readers.dataset`, so one plan runs on files and on stored datasets. The plan's own options for the old
 * type that the twin does not know are dropped; settings for both types at once are an error.
 */
export function applySettings(raw: unknown, settings: string[], source?: string, registry?: NodeRegistry): unknown {
  if (!settings.length) return raw;
  const fail = (issues: PlanIssue[]): never => { throw new PlanError(issues, source); };
  if (!isObject(raw) || !Array.isArray(raw.nodes)) fail([{ path: 'nodes', message: 'the plan has no "nodes" array for --set to change' }]);
  let plan: { nodes: unknown[] };
  try {
    plan = structuredClone(raw) as { nodes: unknown[] };
  } catch (e) {
    return fail([{ path: '(plan)', message: `the plan cannot be copied (${(e as Error).message}): is it nested too deeply?` }]);
  }
  const issues: PlanIssue[] = [];
  // The top-level options each node's settings name, for the twin switch.
  const named = new Map<Record<string, unknown>, Set<string>>();
  for (const s of settings) {
    let parsed: ReturnType<typeof parseSetting>;
    try {
      parsed = parseSetting(s);
    } catch (e) {
      issues.push(...(e as PlanError).issues);
      continue;
    }
    const { node, option, value } = parsed;
    const n = plan.nodes.find((x) => isObject(x) && x.id === node) as Record<string, unknown> | undefined;
    if (!n) {
      issues.push({ path: `nodes.${node}`, message: `no node "${node}" in this plan (nodes: ${plan.nodes.map((x) => (isObject(x) ? String(x.id) : '?')).join(', ')})` });
      continue;
    }
    n.options ??= {};
    if (!isObject(n.options)) {
      issues.push({ path: `nodes.${node}.options`, message: `is not an object (${JSON.stringify(n.options)?.slice(0, 40)}), so --set ${node}.${option.join('.')} cannot go into it` });
      continue;
    }
    let o = n.options;
    for (const k of option.slice(0, -1)) {
      if (!isObject(o[k])) o[k] = {};
      o = o[k] as Record<string, unknown>;
    }
    o[option[option.length - 1]] = value;
    if (!named.has(n)) named.set(n, new Set());
    named.get(n)!.add(option[0]);
  }
  if (registry) for (const [n, keys] of named) switchTwin(n, [...keys], registry, issues);
  if (issues.length) fail(issues);
  return plan;
}

/** Option names of a node type (its options schema is an object), for the twin switch. */
function optionNames(registry: NodeRegistry, type: string): Set<string> {
  const s = registry.get(type)?.options;
  return new Set(s instanceof z.ZodObject ? Object.keys(s.shape as object) : []);
}

/** Turns node `n` into its type's twin when `keys` (the options its settings name) are the twin's alone. */
function switchTwin(n: Record<string, unknown>, keys: string[], registry: NodeRegistry, issues: PlanIssue[]): void {
  const type = typeof n.type === 'string' ? n.type : '';
  const twin = registry.get(type)?.twin;
  if (!twin || !registry.get(twin)) return;
  const own = optionNames(registry, type), theirs = optionNames(registry, twin);
  const twinOnly = keys.filter((k) => theirs.has(k) && !own.has(k));
  if (!twinOnly.length) return;
  const ownOnly = keys.filter((k) => own.has(k) && !theirs.has(k));
  const id = String(n.id);
  const list = (ks: string[]) => ks.map((k) => `${id}.${k}`).join(', ');
  if (ownOnly.length) {
    issues.push({
      path: `nodes.${id}.options`,
      message: `${list(ownOnly)} (${type}) and ${list(twinOnly)} (${twin}) are options of two different node types: set the one or the other`,
    });
    return;
  }
  n.type = twin;
  // The plan's options were written for the old type: those the twin has no use for do not apply.
  n.options = Object.fromEntries(Object.entries(n.options as Record<string, unknown>).filter(([k]) => theirs.has(k)));
}

function splitEnd(s: string): { node: string; port?: string } {
  const dot = s.lastIndexOf('.');
  return dot < 0 ? { node: s } : { node: s.slice(0, dot), port: s.slice(dot + 1) };
}

/** Validate a raw plan against the registry; throws PlanError listing every problem. */
export function validatePlan(raw: unknown, registry: NodeRegistry, source?: string): ValidPlan {
  const parsed = PlanSchema.safeParse(raw);
  if (!parsed.success) throw new PlanError(issuesOf(parsed.error, ''), source);
  const plan = parsed.data;
  const issues: PlanIssue[] = [];
  const nodes: ResolvedNode[] = [];
  const byId = new Map<string, ResolvedNode>();
  plan.nodes.forEach((n, i) => {
    if (byId.has(n.id)) issues.push({ path: `nodes[${i}].id`, message: `duplicate node id "${n.id}"` });
    const def = registry.get(n.type);
    if (!def) {
      issues.push({ path: `nodes.${n.id}.type`, message: `unknown node type "${n.type}" (known: ${registry.types().join(', ')})` });
      return;
    }
    const o = def.options.safeParse(n.options);
    if (!o.success) issues.push(...issuesOf(o.error, `nodes.${n.id}.options`));
    const r = { id: n.id, type: n.type, options: (o.success ? o.data : n.options) as Record<string, unknown> };
    nodes.push(r);
    byId.set(n.id, r);
  });
  const known = new Set(plan.nodes.map((n) => n.id));
  const edges: Edge[] = [];
  const inputTaken = new Set<string>();
  plan.connections.forEach((c, i) => {
    const f = splitEnd(c.from), t = splitEnd(c.to);
    const fromNode = known.has(c.from) ? { node: c.from } : f;
    const toNode = known.has(c.to) ? { node: c.to } : t;
    const fd = byId.get(fromNode.node), td = byId.get(toNode.node);
    if (!known.has(fromNode.node)) issues.push({ path: `connections[${i}].from`, message: `no node "${fromNode.node}"` });
    if (!known.has(toNode.node)) issues.push({ path: `connections[${i}].to`, message: `no node "${toNode.node}"` });
    if (!fd || !td) return;
    const fdef = registry.get(fd.type)!, tdef = registry.get(td.type)!;
    const outs = Object.keys(fdef.outputs), ins = Object.keys(tdef.inputs);
    const fromPort = fromNode.port ?? (outs.length === 1 ? outs[0] : undefined);
    const toPort = toNode.port ?? (ins.length === 1 ? ins[0] : undefined);
    if (!fromPort || !fdef.outputs[fromPort]) {
      issues.push({ path: `connections[${i}].from`, message: outs.length ? `node "${fd.id}" (${fd.type}) has outputs ${outs.join(', ')}; name one as "${fd.id}.<port>"` : `node "${fd.id}" (${fd.type}) has no outputs` });
      return;
    }
    if (!toPort || !tdef.inputs[toPort]) {
      issues.push({ path: `connections[${i}].to`, message: ins.length ? `node "${td.id}" (${td.type}) has inputs ${ins.join(', ')}; name one as "${td.id}.<port>"` : `node "${td.id}" (${td.type}) has no inputs` });
      return;
    }
    if (fdef.outputs[fromPort] !== tdef.inputs[toPort]) {
      issues.push({ path: `connections[${i}]`, message: `type mismatch: ${fd.id}.${fromPort} carries ${fdef.outputs[fromPort]}, ${td.id}.${toPort} takes ${tdef.inputs[toPort]}` });
      return;
    }
    const key = `${td.id}.${toPort}`;
    if (inputTaken.has(key)) issues.push({ path: `connections[${i}].to`, message: `input ${key} is already connected (one producer per input)` });
    inputTaken.add(key);
    edges.push({ from: { node: fd.id, port: fromPort }, to: { node: td.id, port: toPort } });
  });
  for (const n of nodes) {
    const def = registry.get(n.type)!;
    for (const port of Object.keys(def.inputs)) {
      if (!inputTaken.has(`${n.id}.${port}`)) issues.push({ path: `nodes.${n.id}`, message: `input "${port}" of ${n.type} is not connected` });
    }
  }
  // Kahn's algorithm: what is left over sits on a cycle.
  const indeg = new Map(nodes.map((n) => [n.id, 0]));
  for (const e of edges) indeg.set(e.to.node, (indeg.get(e.to.node) ?? 0) + 1);
  const ready = nodes.filter((n) => indeg.get(n.id) === 0).map((n) => n.id);
  const order: string[] = [];
  while (ready.length) {
    const id = ready.shift()!;
    order.push(id);
    for (const e of edges) if (e.from.node === id) {
      const d = indeg.get(e.to.node)! - 1;
      indeg.set(e.to.node, d);
      if (d === 0) ready.push(e.to.node);
    }
  }
  if (order.length < nodes.length && !issues.length) {
    issues.push({ path: 'connections', message: `the connections form a cycle through ${nodes.filter((n) => !order.includes(n.id)).map((n) => n.id).join(', ')}` });
  }
  if (issues.length) throw new PlanError(issues, source);
  return { plan, nodes, edges, order };
}
