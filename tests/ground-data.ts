/** Reads real sample files into typed arrays for the ground-filter tests and the accuracy bench. */
import { openPointFile, type CrsInfo } from '@vantage/las';

export interface Cloud {
  x: Int32Array; y: Int32Array; z: Int32Array;
  scale: [number, number, number]; offset: [number, number, number];
  cls: Uint8Array;
  returnNumber?: Uint8Array; numberOfReturns?: Uint8Array;
  crs: CrsInfo;
}

export async function readCloud(file: string): Promise<Cloud> {
  const r = await openPointFile(file);
  const n = r.header.pointCount;
  const x = new Int32Array(n), y = new Int32Array(n), z = new Int32Array(n), cls = new Uint8Array(n);
  const rn = new Uint8Array(n), nr = new Uint8Array(n);
  let o = 0;
  for await (const c of r.chunks()) {
    x.set(c.X, o); y.set(c.Y, o); z.set(c.Z, o);
    if (c.attributes.classification) cls.set(c.attributes.classification as Uint8Array, o);
    if (c.attributes.returnNumber) rn.set(c.attributes.returnNumber as Uint8Array, o);
    if (c.attributes.numberOfReturns) nr.set(c.attributes.numberOfReturns as Uint8Array, o);
    o += c.count;
  }
  const h = r.header;
  await r.close();
  return { x, y, z, cls, returnNumber: rn, numberOfReturns: nr, scale: [...h.scale] as [number, number, number], offset: [...h.offset] as [number, number, number], crs: h.crs };
}
