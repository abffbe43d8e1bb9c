/** What the builder needs to know about the dataset's record layout and grid. */
import type { RecordLayout } from '@vantage/las';

export interface DatasetLayout extends RecordLayout {
  scale: [number, number, number];
  offset: [number, number, number];
  cubeMin: [number, number, number];
  cubeBits: number;
  gridSize: number;
  maxLeafPoints: number;
  compressionLevel: number;
}

/** Integer-grid origin of a node's cube ('r' + octant digits). */
export function keyOrigin(layout: Pick<DatasetLayout, 'cubeMin' | 'cubeBits'>, key: string): [number, number, number] {
  const o: [number, number, number] = [...layout.cubeMin];
  let bits = layout.cubeBits;
  for (let i = 1; i < key.length; i++) {
    bits--;
    const d = key.charCodeAt(i) - 48;
    if (d & 4) o[0] += 2 ** bits;
    if (d & 2) o[1] += 2 ** bits;
    if (d & 1) o[2] += 2 ** bits;
  }
  return o;
}
