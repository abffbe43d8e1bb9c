import { z } from 'zod';
import type { NodeDefinition } from './types.ts';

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
    };
  }

  list(): NodeDescription[] {
    return this.types().map((t) => this.describe(t));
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
