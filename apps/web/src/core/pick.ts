/**
 * Id-buffer picking, the renderer-free half: what a pick returns, and how the pixels of the id pass read.
 * The pick pass (three/pick.ts) draws every visible point with integer ids, not colours: per pixel
 * (slot + 1, point index, depth bits, 0) in an RGBA32UI target, slot being the drawn node's place in this
 * pick's list of drawn nodes (0: nothing drawn there). The point's stored values come from its node's payload
 * (worker.ts `loadPoint`), never from the Float32 copy on the GPU.
 */
import type { Vec3 } from '../api.ts';

export interface PickResult {
  dataset: string;
  /** The octree node key (`r`, `r04`, …). */
  node: string;
  /** The point's index in the node (its order in the node payload). */
  index: number;
  /** The stored position in the dataset's CRS, full double precision. */
  position: Vec3;
  /** The same point in the workspace frame (reprojected exactly when the dataset is in another CRS). */
  scene: Vec3;
  /** Every attribute at its stored value, layer attributes as `<layer>.<attribute>`. */
  attributes: Record<string, number>;
}

/** The id under the cursor: which drawn node (slot) and which of its points. */
/** `dx`, `dy`: the hit's pixel offset from the cursor (screen axes, y down); `depth`: window depth 0…1. */
export interface PickHit { slot: number; index: number; depth: number; dx: number; dy: number }

/**
 * The hit of a window of id pixels (`w`×`h`, 4 uint32 per pixel, rows bottom-up as GL reads them) nearest to
 * the window's centre, and among equally near ones the nearest to the camera; null when nothing is drawn.
 */
export function decodePickWindow(px: Uint32Array, w: number, h: number): PickHit | null {
  const cx = (w - 1) / 2, cy = (h - 1) / 2;
  let best: PickHit | null = null, bestD = Infinity;
  for (let y = 0; y < h; y++) for (let x = 0; x < w; x++) {
    const o = (y * w + x) * 4;
    if (px[o] === 0) continue;
    const dx = x - cx + 0, dy = cy - y + 0; // screen offsets, y down (GL rows run bottom-up); + 0: no -0
    const d = dx * dx + dy * dy;
    const depth = uintBitsToFloat(px[o + 2]);
    if (d < bestD || (d === bestD && best && depth < best.depth)) { bestD = d; best = { slot: px[o] - 1, index: px[o + 1], depth, dx, dy }; }
  }
  return best;
}

const conv = new DataView(new ArrayBuffer(4));
function uintBitsToFloat(u: number): number { conv.setUint32(0, u); return conv.getFloat32(0); }
