import { openPointFile, type PointChunk, type TypedArray } from '../src/index.ts';

export async function readAll(path: string, maxPoints?: number): Promise<{ header: Awaited<ReturnType<typeof openPointFile>>['header']; chunk: PointChunk }> {
  const r = await openPointFile(path);
  const parts: PointChunk[] = [];
  try {
    for await (const c of r.chunks({ maxPoints })) parts.push(c);
  } finally {
    await r.close();
  }
  return { header: r.header, chunk: concat(parts) };
}

export function concat(parts: PointChunk[]): PointChunk {
  const count = parts.reduce((s, p) => s + p.count, 0);
  const cat = <T extends TypedArray>(arrs: T[]): T => {
    const C = arrs[0]!.constructor as new (n: number) => T;
    const out = new C(count);
    let o = 0;
    for (const a of arrs) { (out as any).set(a, o); o += a.length; }
    return out;
  };
  if (parts.length === 0) return { count: 0, X: new Int32Array(0), Y: new Int32Array(0), Z: new Int32Array(0), attributes: {} };
  const attributes: Record<string, TypedArray> = {};
  for (const k of Object.keys(parts[0]!.attributes)) attributes[k] = cat(parts.map((p) => p.attributes[k]!));
  return { count, X: cat(parts.map((p) => p.X)), Y: cat(parts.map((p) => p.Y)), Z: cat(parts.map((p) => p.Z)), attributes };
}

export function classCounts(c: PointChunk): Record<number, number> {
  const out: Record<number, number> = {};
  const a = c.attributes.classification as Uint8Array;
  for (let i = 0; i < c.count; i++) out[a[i]!] = (out[a[i]!] ?? 0) + 1;
  return out;
}

/** Byte-wise equality of two typed arrays (fast, unlike deep equality). */
export function sameArray(a: TypedArray, b: TypedArray): boolean {
  if (a.constructor !== b.constructor || a.length !== b.length) return false;
  return Buffer.from(a.buffer, a.byteOffset, a.byteLength).equals(Buffer.from(b.buffer, b.byteOffset, b.byteLength));
}
