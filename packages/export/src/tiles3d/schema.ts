/**
 * The 3D Tiles 1.1 tileset.json rules a reader relies on (required fields and types of the spec's
 * tileset/tile/boundingVolume/content schemas), as zod: CesiumGS's 3d-tiles-validator is not on the
 * registry here. `checkTileset` returns the problems as "path: message" lines (empty when valid).
 */
import { z } from 'zod';

const num = z.number().finite();
const BoundingVolume = z.object({
  box: z.array(num).length(12).optional(),
  region: z.array(num).length(6).optional(),
  sphere: z.array(num).length(4).optional(),
}).refine((b) => b.box || b.region || b.sphere, 'needs one of box, region, sphere');

const Content = z.object({ uri: z.string().min(1), boundingVolume: BoundingVolume.optional() });

interface Tile { boundingVolume: unknown; geometricError: number; refine?: string; transform?: number[]; content?: unknown; contents?: unknown[]; children?: Tile[] }
const Tile: z.ZodType<Tile> = z.lazy(() => z.object({
  boundingVolume: BoundingVolume,
  viewerRequestVolume: BoundingVolume.optional(),
  geometricError: num.min(0),
  refine: z.enum(['ADD', 'REPLACE']).optional(),
  transform: z.array(num).length(16).optional(),
  content: Content.optional(),
  contents: z.array(Content).optional(),
  children: z.array(Tile).min(1).optional(),
}));

export const TilesetSchema = z.object({
  asset: z.object({ version: z.enum(['1.0', '1.1']), tilesetVersion: z.string().optional() }),
  geometricError: num.min(0),
  root: Tile.refine((t) => t.refine !== undefined, 'the root tile needs refine'),
  extensionsUsed: z.array(z.string()).optional(),
  extensionsRequired: z.array(z.string()).optional(),
});

export function checkTileset(json: unknown): string[] {
  const r = TilesetSchema.safeParse(json);
  return r.success ? [] : r.error.issues.map((i) => `${i.path.join('.') || '(tileset)'}: ${i.message}`);
}

/**
 * EXT_structural_metadata of a point tile, as the extension's schema requires it (gltf-validator 2.0.0-dev.3.10
 * does not know the extension and skips it): identifiers, property types, property attributes naming a class
 * of the schema, its properties, and attributes the primitives have; primitives naming property attributes
 * that exist. Returns "path: message" lines.
 */
const ID = z.string().regex(/^[a-zA-Z_][a-zA-Z0-9_]*$/);
const ClassProperty = z.object({
  type: z.enum(['SCALAR', 'VEC2', 'VEC3', 'VEC4', 'MAT2', 'MAT3', 'MAT4', 'STRING', 'BOOLEAN', 'ENUM']),
  componentType: z.enum(['INT8', 'UINT8', 'INT16', 'UINT16', 'INT32', 'UINT32', 'INT64', 'UINT64', 'FLOAT32', 'FLOAT64']).optional(),
  noData: z.union([z.number(), z.array(z.number())]).optional(),
  description: z.string().optional(),
}).passthrough();
const StructuralMetadata = z.object({
  schema: z.object({ id: ID, classes: z.record(ID, z.object({ properties: z.record(ID, ClassProperty) })) }),
  propertyAttributes: z.array(z.object({ class: ID, properties: z.record(ID, z.object({ attribute: z.string().regex(/^_/) })) })).min(1),
});

// Property attributes hold numeric types glTF accessors can (the extension's "Property Attributes" section).
const ATTRIBUTE_COMPONENTS = new Set(['INT8', 'UINT8', 'INT16', 'UINT16', 'FLOAT32']);

export function checkStructuralMetadata(gltf: { extensionsUsed?: string[]; extensions?: Record<string, unknown>; meshes?: { primitives: { attributes: Record<string, number>; extensions?: Record<string, { propertyAttributes?: number[] }> }[] }[] }): string[] {
  const ext = gltf.extensions?.EXT_structural_metadata;
  if (ext === undefined) return [];
  const out: string[] = [];
  if (!gltf.extensionsUsed?.includes('EXT_structural_metadata')) out.push('extensionsUsed: lacks EXT_structural_metadata');
  const r = StructuralMetadata.safeParse(ext);
  if (!r.success) return [...out, ...r.error.issues.map((i) => `EXT_structural_metadata.${i.path.join('.')}: ${i.message}`)];
  const m = r.data;
  const prims = (gltf.meshes ?? []).flatMap((mesh) => mesh.primitives);
  m.propertyAttributes.forEach((pa, i) => {
    const cls = m.schema.classes[pa.class];
    if (!cls) { out.push(`propertyAttributes.${i}.class: no class "${pa.class}" in the schema`); return; }
    for (const [id, p] of Object.entries(pa.properties)) {
      const cp = cls.properties[id];
      if (!cp) out.push(`propertyAttributes.${i}.properties.${id}: not a property of class ${pa.class}`);
      else if (!ATTRIBUTE_COMPONENTS.has(cp.componentType ?? '')) out.push(`schema.classes.${pa.class}.properties.${id}: componentType ${cp.componentType} cannot be a property attribute`);
      const users = prims.filter((pr) => pr.extensions?.EXT_structural_metadata?.propertyAttributes?.includes(i));
      for (const pr of users) if (!(p.attribute in pr.attributes)) out.push(`propertyAttributes.${i}.properties.${id}: no primitive attribute ${p.attribute}`);
    }
  });
  prims.forEach((pr, j) => {
    for (const k of pr.extensions?.EXT_structural_metadata?.propertyAttributes ?? []) if (!m.propertyAttributes[k]) out.push(`primitive ${j}: no property attribute ${k}`);
  });
  return out;
}
