import { z } from 'zod';
import { fileOptionsOf, type FileRole } from './options.ts';
import type { NodeDefinition, NodeInstance } from './types.ts';

/** A plan's node as a client sent it (unvalidated). */
type RawNode = { id?: unknown; type?: string; options?: Record<string, unknown> };

/** A right a plan needs on a dataset of the store it is bound to. */
export interface DatasetRight {
  dataset: string;
  level: 'view' | 'edit';
}

/** What `vantage pipeline nodes`, the plan validator and OGC process descriptions know about a node type. */
export interface NodeDescription {
  type: string;
  kind: NodeDefinition['kind'];
  description: string;
  inputs: Record<string, string>;
  outputs: Record<string, string>;
  requires: string[];
  produces: string[];
  /** JSON Schema of the options (defaults included), generated from the zod schema. */
  options: Record<string, unknown>;
  /** The type a node of this type becomes when its settings name the twin's options (`NodeDefinition.twin`). */
  twin?: string;
}

export class NodeRegistry {
  private defs = new Map<string, NodeDefinition>();

  register(def: NodeDefinition): this {
    if (!/^[a-z]+\.[a-z][a-z0-9_]*$/.test(def.type)) throw new Error(`node type "${def.type}" must look like "filters.name"`);
    if (this.defs.has(def.type)) throw new Error(`node type "${def.type}" is already registered`);
    if (def.derivesFrom !== undefined && !(def.derivesFrom in def.inputs)) throw new Error(`node type "${def.type}": derivesFrom "${def.derivesFrom}" is not one of its inputs`);
    this.defs.set(def.type, def);
    return this;
  }

  get(type: string): NodeDefinition | undefined {
    return this.defs.get(type);
  }

  types(): string[] {
    return [...this.defs.keys()].sort();
  }

  describe(type: string): NodeDescription {
    const d = this.defs.get(type);
    if (!d) throw new Error(`unknown node type "${type}"`);
    return {
      type: d.type,
      kind: d.kind,
      description: d.description,
      inputs: { ...d.inputs },
      outputs: { ...d.outputs },
      requires: [...d.requires],
      produces: [...d.produces],
      options: optionsJsonSchema(d.options),
      ...(d.twin ? { twin: d.twin } : {}),
    };
  }

  list(): NodeDescription[] {
    return this.types().map((t) => this.describe(t));
  }

  /** The options of a node type that name files (see `fileOption`), by option name. */
  fileOptions(type: string): Record<string, FileRole> {
    const d = this.defs.get(type);
    return d ? fileOptionsOf(d.options) : {};
  }

  /**
   * Binds a plan (raw, as a client sent it) to one store: every node that uses a store (`NodeDefinition.store`)
   * gets `storeDir` as its store option, whatever the plan said. Returns the rights the plan needs, the `view`s
   * in node order first, then the `edit`s. An edit node without a dataset option (a layer writer) edits the
   * dataset its input derives from, traced back through the connections and each node's `derivesFrom`; where
   * the plan does not tell (no connection to follow, a node of several inputs that names none), every
   * dataset viewed.
   */
  bindStore(plan: unknown, storeDir: string): DatasetRight[] {
    const raw = plan as { nodes?: RawNode[]; connections?: { from?: unknown; to?: unknown }[] };
    const nodes = raw.nodes ?? [];
    const views: DatasetRight[] = [], edits: DatasetRight[] = [];
    const traced: string[] = [];
    let editsViewed = false;
    for (const n of nodes) {
      const use = n.type === undefined ? undefined : this.defs.get(n.type)?.store;
      if (!use) continue;
      n.options = { ...n.options, [use.option]: storeDir };
      if (use.datasetOption !== undefined) {
        (use.access === 'view' ? views : edits).push({ dataset: String(n.options[use.datasetOption] ?? ''), level: use.access });
      } else if (use.access === 'edit') {
        const source = this.sourceDataset(nodes, raw.connections ?? [], n);
        if (source === undefined) editsViewed = true;
        else if (!traced.includes(source)) traced.push(source);
      }
    }
    const before = editsViewed ? views.map((v) => v.dataset) : traced;
    edits.unshift(...[...new Set(before)].map((dataset) => ({ dataset, level: 'edit' as const })));
    return [...views, ...edits];
  }

  /**
   * The dataset whose points reach node `n`: back through the input each node derives from to a store reader
   * with a dataset option. Undefined where that input is not connected, a node has several inputs and no
   * `derivesFrom`, a type is unknown, or the connections loop.
   */
  private sourceDataset(nodes: RawNode[], connections: { from?: unknown; to?: unknown }[], n: RawNode): string | undefined {
    const byId = new Map(nodes.filter((x) => typeof x.id === 'string').map((x) => [x.id as string, x]));
    // "node" or "node.port" (as the plan validator reads them); a bare node id means its one input.
    const end = (s: unknown): { node: string; port?: string } | undefined => {
      if (typeof s !== 'string') return undefined;
      if (byId.has(s)) return { node: s };
      const dot = s.lastIndexOf('.');
      return dot > 0 ? { node: s.slice(0, dot), port: s.slice(dot + 1) } : undefined;
    };
    const inputOf = (def: NodeDefinition): string | undefined => {
      const ins = Object.keys(def.inputs);
      return def.derivesFrom ?? (ins.length === 1 ? ins[0] : undefined);
    };
    const seen = new Set<RawNode>();
    for (let cur: RawNode | undefined = n; cur && !seen.has(cur);) {
      seen.add(cur);
      const node: RawNode = cur;
      const def: NodeDefinition | undefined = node.type === undefined ? undefined : this.defs.get(node.type);
      if (!def) return undefined;
      if (node !== n && def.store?.datasetOption !== undefined) return def.store.access === 'view' ? String(node.options?.[def.store.datasetOption] ?? '') : undefined;
      const port = inputOf(def);
      if (port === undefined) return undefined;
      const ins = Object.keys(def.inputs);
      const c = connections.find((k) => {
        const to = end(k.to);
        return !!to && to.node === node.id && (to.port ?? (ins.length === 1 ? ins[0] : undefined)) === port;
      });
      const from = c ? end(c.from) : undefined;
      cur = from ? byId.get(from.node) : undefined;
    }
    return undefined;
  }

  /**
   * Points a reader node of this type will read with these options (raw, as in a plan): its own
   * `estimatePoints`, else what its output streams announce when it is opened. Anything that cannot be
   * answered (not a reader, options that do not parse, a node that does not open) counts 0: the run itself
   * reports why.
   */
  async estimatePoints(type: string, options: unknown, nodeId = type): Promise<number> {
    const def = this.defs.get(type);
    if (!def || def.kind !== 'reader') return 0;
    const parsed = def.options.safeParse(options ?? {});
    if (!parsed.success) return 0;
    const finite = (n: number): number => (Number.isFinite(n) ? n : 0);
    if (def.estimatePoints) {
      try {
        return finite(await def.estimatePoints(parsed.data as never));
      } catch {
        return 0;
      }
    }
    let inst: NodeInstance | undefined;
    let total = 0;
    try {
      inst = def.create(parsed.data as never, { nodeId });
      for (const s of Object.values(await inst.open({}))) total += finite(s.pointCount);
    } catch {
      // counted as 0
    } finally {
      await inst?.abort?.().catch(() => undefined);
    }
    return total;
  }
}

/** JSON Schema of an options object as clients see it (input side: defaults are optional). */
export function optionsJsonSchema(schema: z.ZodType): Record<string, unknown> {
  const js = z.toJSONSchema(schema, { io: 'input', unrepresentable: 'any' }) as Record<string, unknown>;
  delete js.$schema;
  return js;
}

/** Identity helper that keeps the options type of a node definition. */
export function defineNode<S extends z.ZodType>(def: NodeDefinition<S>): NodeDefinition<S> {
  return def;
}
