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
