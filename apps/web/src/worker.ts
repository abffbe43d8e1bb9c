/**
 * Node loader (Web Worker): fetch + decode one node payload and hand back transferable typed arrays:
 * positions as Float32 relative to the node's cube centre (computed in float64 first, so no jitter),
 * colours packed as Uint8 RGB, every other attribute as its own typed array (64-bit ones as Float32
 * relative to a per-dimension base, e.g. GPS time).
 */
import { decodeNode } from '@vantage/codec';

export interface LoadRequest {
  id: number; url: string; centre: [number, number, number]; scale: [number, number, number]; offset: [number, number, number];
  rgbShift: number; base: Record<string, number>;
  /** Request headers (a share link's token). */
  headers?: Record<string, string>;
}
export interface LoadResult {
  id: number; count: number; positions: Float32Array; rgb: Uint8Array; attrs: Record<string, ArrayBufferView>; bytes: number; error?: string;
}

type Ctx = { onmessage: ((e: MessageEvent<LoadRequest>) => void) | null; postMessage(m: unknown, transfer?: Transferable[]): void };
const ctx = self as unknown as Ctx;

ctx.onmessage = async (e) => {
  const q = e.data;
  try {
    const res = await fetch(q.url, { headers: q.headers });
    if (!res.ok) throw new Error(`HTTP ${res.status} for ${q.url}`);
    const buf = new Uint8Array(await res.arrayBuffer());
    const p = decodeNode(buf);
    const n = p.count;
    const positions = new Float32Array(n * 3);
    const [sx, sy, sz] = q.scale;
    const ox = q.offset[0] - q.centre[0], oy = q.offset[1] - q.centre[1], oz = q.offset[2] - q.centre[2];
    const X = p.X, Y = p.Y, Z = p.Z;
    for (let i = 0, j = 0; i < n; i++, j += 3) {
      positions[j] = X[i] * sx + ox;
      positions[j + 1] = Y[i] * sy + oy;
      positions[j + 2] = Z[i] * sz + oz;
    }
    const a = p.attributes as Record<string, ArrayLike<number | bigint> & ArrayBufferView>;
    const rgb = new Uint8Array(n * 3);
    const r = a.red, g = a.green, b = a.blue;
    if (r && g && b) {
      const s = q.rgbShift;
      for (let i = 0, j = 0; i < n; i++, j += 3) {
        rgb[j] = Number(r[i]) >> s; rgb[j + 1] = Number(g[i]) >> s; rgb[j + 2] = Number(b[i]) >> s;
      }
    } else rgb.fill(200);
    const attrs: Record<string, ArrayBufferView> = {};
    const transfer: Transferable[] = [positions.buffer, rgb.buffer];
    const seen = new Set<ArrayBufferLike>(transfer as ArrayBuffer[]);
    for (const [name, arr] of Object.entries(a)) {
      if (name === 'red' || name === 'green' || name === 'blue') continue;
      let out: ArrayBufferView;
      if (arr instanceof Float64Array || arr instanceof BigInt64Array || arr instanceof BigUint64Array) {
        const base = q.base[name] ?? 0;
        const f = new Float32Array(n);
        for (let i = 0; i < n; i++) f[i] = Number(arr[i]) - base;
        out = f;
      } else {
        out = arr;
        if (seen.has(arr.buffer) || arr.byteOffset !== 0 || arr.byteLength !== arr.buffer.byteLength) out = (arr as unknown as Uint8Array).slice();
      }
      attrs[name] = out;
      seen.add(out.buffer);
      transfer.push(out.buffer as ArrayBuffer);
    }
    const msg: LoadResult = { id: q.id, count: n, positions, rgb, attrs, bytes: buf.byteLength };
    ctx.postMessage(msg, transfer);
  } catch (err) {
    ctx.postMessage({ id: q.id, error: String((err as Error)?.message ?? err) });
  }
};
