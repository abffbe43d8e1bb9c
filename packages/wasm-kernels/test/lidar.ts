import { openPointFile } from '@vantage/las';
import { sharedData } from '../../../tests/data.ts';

export { sharedData };

/**
 * All points of a LAS/LAZ file as interleaved float32 xyz: world coordinates
 * (X * scale + header offset, in double) minus `origin`, then rounded to float.
 */
export async function readXyz(file: string, origin: readonly [number, number, number]): Promise<Float32Array> {
  const r = await openPointFile(file);
  const { scale, offset } = r.header;
  const out = new Float32Array(3 * r.header.pointCount);
  let o = 0;
  for await (const c of r.chunks()) {
    for (let i = 0; i < c.count; i++) {
      out[o++] = c.X[i] * scale[0] + offset[0] - origin[0];
      out[o++] = c.Y[i] * scale[1] + offset[1] - origin[1];
      out[o++] = c.Z[i] * scale[2] + offset[2] - origin[2];
    }
  }
  await r.close();
  if (o !== out.length) throw new Error(`${file}: read ${o / 3} of ${r.header.pointCount} points`);
  return out;
}

/** A file's points relative to the floor of its header minimum (for files without a MANIFEST origin). */
export async function readLocalXyz(file: string): Promise<{ xyz: Float32Array; origin: [number, number, number] }> {
  const r = await openPointFile(file);
  const origin = r.header.min.map((v) => Math.floor(v)) as [number, number, number];
  await r.close();
  return { xyz: await readXyz(file, origin), origin };
}
