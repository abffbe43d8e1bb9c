/**
 * Saved plans as processes (OGC API - Processes): each `<id>.json` in the plan folders is a process whose
 * inputs are the options of its nodes, named "node.option", described by the node types' schemas.
 */
import fs from 'node:fs';
import path from 'node:path';
import { z } from 'zod';
import { PlanError, PlanSchema, applySettings, optionsJsonSchema, type FileRole, type NodeRegistry, type PlanIssue } from '@vantage/pipeline';

export const PROCESS_ID_RE = /^[a-z0-9][a-z0-9_-]{0,63}$/;

export interface ProcessInput {
  title: string;
  description: string;
  schema: Record<string, unknown>;
  minOccurs: number;
  maxOccurs: number;
  /** The plan node the input is an option of, and the node type whose option it is (the node's or its twin's). */
  'vantage:node': string;
  'vantage:nodeType': string;
}

export interface ProcessDescription {
  id: string;
  title: string;
  description: string;
  version: string;
  jobControlOptions: string[];
  outputTransmission: string[];
  inputs: Record<string, ProcessInput>;
  outputs: Record<string, { title: string; description: string; schema: Record<string, unknown> }>;
}

export interface SavedProcess {
  id: string;
  file: string;
  plan: z.output<typeof PlanSchema>;
}

export class ProcessCatalog {
  constructor(private readonly dirs: string[], private readonly registry: NodeRegistry) {}

  /** Every valid plan file; files that do not parse are skipped (and reported by `problems`). */
  list(): SavedProcess[] {
    const out = new Map<string, SavedProcess>();
    for (const dir of this.dirs) {
      if (!fs.existsSync(dir)) continue;
      for (const f of fs.readdirSync(dir).sort()) {
        if (!f.endsWith('.json')) continue;
        const id = f.slice(0, -5);
        if (!PROCESS_ID_RE.test(id) || out.has(id)) continue;
        const p = this.load(path.join(dir, f));
        if (p) out.set(id, { id, file: path.join(dir, f), plan: p });
      }
    }
    return [...out.values()];
  }

  get(id: string): SavedProcess | undefined {
    if (!PROCESS_ID_RE.test(id)) return undefined;
    return this.list().find((p) => p.id === id);
  }

  private load(file: string): z.output<typeof PlanSchema> | null {
    try {
      const r = PlanSchema.safeParse(JSON.parse(fs.readFileSync(file, 'utf8')));
      return r.success && r.data.nodes.every((n) => this.registry.get(n.type)) ? r.data : null;
    } catch {
      return null;
    }
  }

  describe(p: SavedProcess): ProcessDescription {
    const inputs: Record<string, ProcessInput> = {};
    for (const n of p.plan.nodes) {
      // A node with a twin type (readers.las / readers.dataset, …) takes the twin's options too: the process
      // runs on a file or on a stored dataset, so neither type's required options are required of it.
      const twin = this.twinOf(n.type);
      for (const type of twin ? [n.type, twin] : [n.type]) {
        const js = optionsJsonSchema(this.registry.get(type)!.options) as { properties?: Record<string, Record<string, unknown>>; required?: string[] };
        for (const [name, schema] of Object.entries(js.properties ?? {})) {
          if (inputs[`${n.id}.${name}`]) continue;
          const preset = type === n.type ? (n.options as Record<string, unknown>)[name] : undefined;
          const required = !twin && (js.required ?? []).includes(name) && preset === undefined;
          const s = { ...schema };
          if (preset !== undefined) s.default = preset;
          const alt = twin ? (type === n.type ? `; an option of ${twin} makes it one` : ` instead of ${n.type}`) : '';
          inputs[`${n.id}.${name}`] = {
            title: `${n.id} ${name}`,
            description: `${String(schema.description ?? name)} (node "${n.id}", ${type}${alt})`,
            schema: s,
            minOccurs: required ? 1 : 0,
            maxOccurs: 1,
            'vantage:node': n.id,
            'vantage:nodeType': type,
          };
        }
      }
    }
    const outputs: ProcessDescription['outputs'] = {};
    for (const n of p.plan.nodes) {
      const def = this.registry.get(n.type)!;
      if (def.kind === 'writer' || Object.keys(def.outputs).length === 0) {
        outputs[n.id] = { title: `${n.id} result`, description: `what ${n.type} wrote (paths, counts, layers)`, schema: { type: 'object' } };
      }
    }
    outputs.summary = { title: 'run summary', description: 'per-node statistics: points, time, packages, results', schema: { type: 'object' } };
    return {
      id: p.id,
      title: p.plan.name ?? p.id,
      description: p.plan.description ?? '',
      version: '1.0.0',
      jobControlOptions: ['sync-execute', 'async-execute', 'dismiss'],
      outputTransmission: ['value'],
      inputs,
      outputs,
    };
  }

  /** The registered twin type of a node type (`NodeDefinition.twin`), if any. */
  private twinOf(type: string): string | undefined {
    const twin = this.registry.get(type)?.twin;
    return twin && this.registry.get(twin) ? twin : undefined;
  }

  /**
   * Points the plan's readers will read, as each reader node estimates it (a LAS header, the nodes a dataset
   * selection covers, …; see NodeRegistry.estimatePoints), summed: what decides whether an execution is
   * worth waiting for. Readers that cannot tell count 0 — the job itself reports why.
   */
  async inputPoints(plan: unknown): Promise<number> {
    const nodes = (plan as { nodes?: { id?: unknown; type?: unknown; options?: unknown }[] } | null)?.nodes;
    let total = 0;
    for (const n of Array.isArray(nodes) ? nodes : []) {
      if (typeof n?.type === 'string') total += await this.registry.estimatePoints(n.type, n.options, String(n.id));
    }
    return total;
  }

  /** The process's inputs that name files ("node.option": the option's role), as its node types mark them. */
  fileInputs(p: SavedProcess): Record<string, FileRole> {
    const out: Record<string, FileRole> = {};
    for (const n of p.plan.nodes) {
      // The twin's too: an input may switch the node to it (a dataset plan given a file path reads that file).
      const twin = this.twinOf(n.type);
      for (const type of twin ? [n.type, twin] : [n.type]) {
        for (const [option, role] of Object.entries(this.registry.fileOptions(type))) out[`${n.id}.${option}`] = role;
      }
    }
    return out;
  }

  /** The plan with execution inputs ("node.option": value) applied; unknown inputs are errors. */
  planWith(p: SavedProcess, inputs: Record<string, unknown>): unknown {
    const desc = this.describe(p);
    const issues: PlanIssue[] = [];
    const settings: string[] = [];
    for (const [k, v] of Object.entries(inputs)) {
      if (!desc.inputs[k]) {
        issues.push({ path: `inputs.${k}`, message: `process ${p.id} has no input "${k}" (inputs: ${Object.keys(desc.inputs).join(', ')})` });
        continue;
      }
      settings.push(`${k}=${JSON.stringify(v)}`);
    }
    if (issues.length) throw new PlanError(issues, p.id);
    return applySettings(p.plan, settings, p.id, this.registry);
  }
}
