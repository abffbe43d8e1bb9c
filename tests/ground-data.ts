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

/**
 * A synthetic corridor survey (a power-line or road strip): `length` m along the diagonal (so that its
 * bounding box is length/√2 on a side: a 20 km strip spans 200 km² of box), `width` m across, `density`
 * points/m², rolling terrain with 6 m high 12 × 12 m buildings every 250 m along the axis. Classes: 2 ground,
 * 6 building. Deterministic (a fixed linear congruential sequence).
 */
export function corridor(o: { length: number; width: number; density: number; seed?: number }) {
  const n = Math.round(o.length * o.width * o.density);
  const x = new Int32Array(n), y = new Int32Array(n), z = new Int32Array(n), cls = new Uint8Array(n);
  let s = (o.seed ?? 1) >>> 0;
  const rnd = () => ((s = (Math.imul(s, 1664525) + 1013904223) >>> 0) / 2 ** 32);
  const c = Math.SQRT1_2, x0 = 500_000, y0 = 4_000_000;
  for (let i = 0; i < n; i++) {
    const u = rnd() * o.length, v = (rnd() - 0.5) * o.width; // along, across
    const ground = 200 + 15 * Math.sin(u / 900) + 4 * Math.sin(u / 130 + v / 40) + 0.02 * v;
    const du = ((u % 250) + 250) % 250 - 125, inHouse = Math.abs(du) < 6 && Math.abs(v) < 6;
    const zz = ground + (inHouse ? 6 : 0) + 0.03 * (rnd() - 0.5);
    x[i] = Math.round((x0 + c * (u - v)) * 100); y[i] = Math.round((y0 + c * (u + v)) * 100); z[i] = Math.round(zz * 100);
    cls[i] = inHouse ? 6 : 2;
  }
  return { x, y, z, cls, scale: [0.01, 0.01, 0.01] as [number, number, number], offset: [0, 0, 0] as [number, number, number] };
}
