/** A generated scene (@vantage/scene) written as a LAS 1.4 file: the input of tests that need a known survey. */
import { createPointWriter } from '@vantage/las';
import { describeScene, generateScene, type SceneOptions } from '@vantage/scene';

export async function writeSceneLas(file: string, opts: SceneOptions): Promise<void> {
  const sc = describeScene(opts);
  const w = await createPointWriter(file, { pointFormat: sc.pointFormat, version: '1.4', scale: sc.scale, offset: sc.offset, crs: { ...sc.crs, source: 'wkt' } });
  for (const c of generateScene(opts)) await w.writeChunk(c);
  await w.close();
}
