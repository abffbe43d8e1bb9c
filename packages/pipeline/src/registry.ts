import { z } from 'zod';
import { fileOptionsOf, type FileRole } from './options.ts';
import type { NodeDefinition, NodeInstance } from './types.ts';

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
   * in node order first, then the `edit`s (an edit node without a dataset option edits every dataset viewed).
   */
  bindStore(plan: unknown, storeDir: string): DatasetRight[] {
    const nodes = (plan as { nodes?: { type?: string; options?: Record<string, unknown> }[] }).nodes ?? [];
    const views: DatasetRight[] = [], edits: DatasetRight[] = [];
    let editsViewed = false;
    for (const n of nodes) {
      const use = n.type === undefined ? undefined : this.defs.get(n.type)?.store;
      if (!use) continue;
      n.options = { ...n.options, [use.option]: storeDir };
      if (use.datasetOption !== undefined) {
        (use.access === 'view' ? views : edits).push({ dataset: String(n.options[use.datasetOption] ?? ''), level: use.access });
      } else if (use.access === 'edit') {
        editsViewed = true;
      }
    }
    if (editsViewed) edits.unshift(...views.map((v) => ({ dataset: v.dataset, level: 'edit' as const })));
    return [...views, ...edits];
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
