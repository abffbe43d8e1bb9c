import { buildGrid, nearest } from './grid.ts';

export interface C2CResult {
  /** Per compared point: Euclidean distance to its nearest reference point (NaN when the reference is empty). */
  distance: Float64Array;
  /** Per compared point: index of that nearest reference point (−1 when the reference is empty). */
  nearest: Int32Array;
}

/**
 * Cloud-to-cloud distance: for each point of `compared` (interleaved xyz), the exact nearest neighbour in
 * `reference` (interleaved xyz). Unsigned, like CloudCompare's C2C without a local model.
 */
export function c2c(reference: Float64Array, compared: Float64Array): C2CResult {
  const grid = buildGrid(reference);
  const n = Math.floor(compared.length / 3);
  const distance = new Float64Array(n);
  const idx = new Int32Array(n);
  const d2 = new Float64Array(1);
  for (let i = 0; i < n; i++) {
    const p = nearest(grid, compared[3 * i], compared[3 * i + 1], compared[3 * i + 2], d2);
    idx[i] = p;
    distance[i] = p < 0 ? NaN : Math.sqrt(d2[0]);
  }
  return { distance, nearest: idx };
}
