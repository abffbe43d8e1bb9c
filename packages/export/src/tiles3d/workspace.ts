/**
 * A workspace as one 3D Tiles 1.1 tileset: a root without content whose children are the datasets, each
 * one tile whose content is the dataset's own tileset.json (an external tileset). A dataset's tileset
 * places itself (its root transform: ENU → ECEF), so the child tiles carry no transform: their bounding
 * volume is the dataset root's box turned into ECEF (an oriented box: centre and half-axes through the
 * transform), and the root's is a sphere holding them all.
 */
import type { TilesetJson } from './tileset.ts';

export interface WorkspaceItem {
  /** Dataset id. */
  id: string;
  /** The dataset's tileset (for its root box, transform and geometric error). */
  tileset: TilesetJson;
  /** The URI of the dataset's tileset.json, relative to the workspace tileset. */
  uri: string;
}

export interface WorkspaceTilesetJson {
  asset: { version: '1.1'; generator: string; extras: Record<string, unknown> };
  geometricError: number;
  root: {
    boundingVolume: { sphere: number[] };
    geometricError: number;
    refine: 'ADD';
    children?: { boundingVolume: { box: number[] }; geometricError: number; content: { uri: string } }[];
  };
}

/** The box `b` (centre, three half-axes) of a tile through the column-major 4×4 `m`. */
function transformBox(b: number[], m: number[]): number[] {
  const p = (x: number, y: number, z: number, w: number) => [0, 1, 2].map((k) => m[k]! * x + m[4 + k]! * y + m[8 + k]! * z + m[12 + k]! * w);
  return [...p(b[0]!, b[1]!, b[2]!, 1), ...p(b[3]!, b[4]!, b[5]!, 0), ...p(b[6]!, b[7]!, b[8]!, 0), ...p(b[9]!, b[10]!, b[11]!, 0)];
}

export function workspaceTileset(workspace: string, items: WorkspaceItem[]): WorkspaceTilesetJson {
  const frames = [...new Set(items.map((i) => i.tileset.asset.extras?.frame as string))];
  const extras: Record<string, unknown> = {
    workspace,
    datasets: items.map((i) => ({ id: i.id, frame: i.tileset.asset.extras?.frame })),
    frame: frames.length === 1 ? frames[0] : frames.length ? 'mixed' : 'enu',
    ...(frames.includes('local') ? { note: 'datasets without a usable CRS (frame "local") are in their own coordinates, not on the globe' } : {}),
  };
  if (!items.length) {
    // Nothing the caller may view: a valid tileset with nothing in it.
    return { asset: { version: '1.1', generator: 'Vantage', extras }, geometricError: 0, root: { boundingVolume: { sphere: [0, 0, 0, 1] }, geometricError: 0, refine: 'ADD' } };
  }
  const children = items.map((i) => {
    const r = i.tileset.root;
    return { boundingVolume: { box: transformBox(r.boundingVolume.box, r.transform ?? [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]) }, geometricError: i.tileset.geometricError, content: { uri: i.uri } };
  });
  const c = [0, 1, 2].map((k) => children.reduce((s, ch) => s + ch.boundingVolume.box[k]!, 0) / children.length);
  let radius = 0;
  for (const ch of children) {
    const b = ch.boundingVolume.box;
    // Every corner is within |a| + |b| + |c| of the box centre; the half-diagonal is the tighter bound.
    const half = Math.hypot(b[3]!, b[4]!, b[5]!, b[6]!, b[7]!, b[8]!, b[9]!, b[10]!, b[11]!);
    radius = Math.max(radius, Math.hypot(b[0]! - c[0]!, b[1]! - c[1]!, b[2]! - c[2]!) + half);
  }
  const ge = Math.max(...children.map((ch) => ch.geometricError));
  return {
    asset: { version: '1.1', generator: 'Vantage', extras },
    geometricError: ge,
    root: { boundingVolume: { sphere: [c[0]!, c[1]!, c[2]!, radius * (1 + 1e-9) + 1e-3] }, geometricError: ge, refine: 'ADD', children },
  };
}
