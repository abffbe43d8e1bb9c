/** A small demo-scene LAS file (packages/scene through the project's writer), for the campaigns' stores. */
import { createPointWriter } from '@vantage/las';
import { describeScene, generateScene } from '@vantage/scene';

export async function writeDemoLas(file: string, points: number, seed = 5): Promise<void> {
  const sc = describeScene({ points, seed });
  const w = await createPointWriter(file, {
    pointFormat: sc.pointFormat, version: '1.4', scale: sc.scale, offset: sc.offset, crs: { ...sc.crs, source: 'wkt' },
  });
  try {
    for (const c of generateScene({ points, seed })) await w.writeChunk(c);
    await w.close();
  } catch (e) {
    await w.abort();
    throw e;
  }
}
