/**
 * Building blocks of node option schemas that carry more than validation: which options name files (what a
 * server must confine to its data folders), and the shapes several node types share.
 */
import { z } from 'zod';

/** What a file option does with its file: reads it, or writes it. */
export type FileRole = 'input' | 'output';

// A registry of its own, not zod's global one: the marks stay out of the options' JSON Schema (what
// `vantage pipeline nodes` and OGC process descriptions show is unchanged by them).
const FILE_OPTIONS = z.registry<{ role: FileRole }>();

/**
 * Marks an option as a file path the node reads (`input`) or writes (`output`). Servers check every marked
 * option against their data folders before a plan runs, so an option naming a file must be marked (an
 * unmarked one is passed on as any other value).
 */
export function fileOption<T extends z.ZodType>(role: FileRole, schema: T): T {
  FILE_OPTIONS.add(schema, { role });
  return schema;
}

/** The marked file options of an options schema (an object schema), by option name. */
export function fileOptionsOf(schema: z.ZodType): Record<string, FileRole> {
  const out: Record<string, FileRole> = {};
  if (!(schema instanceof z.ZodObject)) return out;
  for (const [name, field] of Object.entries(schema.shape as Record<string, z.ZodType>)) {
    // .optional() / .default() / .nullable() wrap the marked schema in a new one.
    let s: z.ZodType = field;
    while (!FILE_OPTIONS.has(s) && (s instanceof z.ZodOptional || s instanceof z.ZodDefault || s instanceof z.ZodNullable)) s = s.unwrap() as z.ZodType;
    const mark = FILE_OPTIONS.get(s);
    if (mark) out[name] = mark.role;
  }
  return out;
}

/** A point or vector in real coordinates: [x, y, z]. */
export const Vec3Schema = z.tuple([z.number(), z.number(), z.number()]);
