import fs from 'node:fs';
import { openPointFile, createPointWriter } from '@vantage/las';

/**
 * Writes `copies` copies of a real file side by side (shifted in x/y by the file's extent),
 * keeping every attribute, as one LAS/LAZ: a bigger real-data input for benchmarks.
 */
export async function writeShiftedCopies(src: string, out: string, copies: number): Promise<number> {
  if (fs.existsSync(out)) {
    const r = await openPointFile(out);
    const n = r.header.pointCount;
    await r.close();
    return n;
  }
  const first = await openPointFile(src);
  const h = first.header;
  await first.close();
  const w = await createPointWriter(out, {
    pointFormat: h.pointFormat, version: '1.4', scale: h.scale, offset: h.offset, extraBytes: h.extraBytes,
    crs: h.crs, generatingSoftware: 'vantage bench copies',
  });
  const side = Math.ceil(Math.sqrt(copies));
  const dx = Math.ceil((h.max[0] - h.min[0]) / h.scale[0]) + 10;
  const dy = Math.ceil((h.max[1] - h.min[1]) / h.scale[1]) + 10;
  let total = 0;
  for (let c = 0; c < copies; c++) {
    const r = await openPointFile(src);
    const sx = (c % side) * dx, sy = Math.floor(c / side) * dy;
    for await (const b of r.records({ maxPoints: 1 << 18 })) {
      const dv = new DataView(b.data.buffer, b.data.byteOffset, b.data.byteLength);
      for (let i = 0, p = 0; i < b.count; i++, p += h.recordLength) {
        dv.setInt32(p, dv.getInt32(p, true) + sx, true);
        dv.setInt32(p + 4, dv.getInt32(p + 4, true) + sy, true);
      }
      await w.writeRecords(b.data.subarray(0, b.count * h.recordLength), b.count);
      total += b.count;
    }
    await r.close();
  }
  await w.close();
  return total;
}
