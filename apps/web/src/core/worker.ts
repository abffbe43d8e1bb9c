/**
 * Payload loader (Web Worker): fetch + decode one node payload (vpc2) or one layer payload (vpl1) and hand
 * back transferable typed arrays. Nodes: positions as Float32 relative to the node's cube centre (computed in
 * float64 first, so no jitter), colours packed as Uint8 RGB, every other attribute as its own typed array
 * (64-bit ones as Float32 relative to a per-dimension base, e.g. GPS time). Layers: the columns as views of
 * the payload's one buffer, which is transferred.
 */
import { decodeLayerNode, decodeNode } from '@vantage/codec';
import type { LayerRequest, LayerResult, NodeRequest, NodeResult, PointRequest, PointResult, WorkerRequest } from './protocol.ts';

type Ctx = { onmessage: ((e: MessageEvent<WorkerRequest>) => void) | null; postMessage(m: unknown, transfer?: Transferable[]): void };
const ctx = self as unknown as Ctx;

ctx.onmessage = async (e) => {
  const q = e.data;
  try {
    const [result, transfer] = q.kind === 'node' ? await loadNode(q) : q.kind === 'layer' ? await loadLayer(q) : [await loadPoint(q), []];
    ctx.postMessage({ ...result, id: q.id }, transfer);
  } catch (err) {
    ctx.postMessage({ id: q.id, error: String((err as Error)?.message ?? err) });
  }
};

async function fetchBytes(url: string, headers?: Record<string, string>): Promise<Uint8Array | null> {
  const res = await fetch(url, { headers });
  if (res.status === 204) return null;
  if (!res.ok) throw new Error(`HTTP ${res.status} for ${url}`);
  return new Uint8Array(await res.arrayBuffer());
}

async function loadNode(q: NodeRequest): Promise<[NodeResult, Transferable[]]> {
  const buf = (await fetchBytes(q.url, q.headers)) ?? new Uint8Array(0); // no content: decodeNode says what is wrong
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
  const rgb = packRgb(a, n, q.rgbShift);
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
  return [{ count: n, positions, rgb, attrs, bytes: buf.byteLength }, transfer];
}

function packRgb(a: Record<string, ArrayLike<number | bigint>>, n: number, shift: number): Uint8Array {
  const rgb = new Uint8Array(n * 3);
  const r = a.red, g = a.green, b = a.blue;
  if (!r || !g || !b) return rgb.fill(200);
  for (let i = 0, j = 0; i < n; i++, j += 3) {
    rgb[j] = Number(r[i]) >> shift; rgb[j + 1] = Number(g[i]) >> shift; rgb[j + 2] = Number(b[i]) >> shift;
  }
  return rgb;
}

async function loadLayer(q: LayerRequest): Promise<[LayerResult, Transferable[]]> {
  const buf = await fetchBytes(q.url, q.headers);
  if (!buf) return [{ columns: null, bytes: 0 }, []]; // the layer does not cover this node
  const d = decodeLayerNode(buf, { view: true });
  if (d.count !== q.count) throw new Error(`${d.count} values for ${q.count} points`);
  const buffers = new Set(Object.values(d.attributes).map((c) => c.buffer as ArrayBuffer));
  return [{ columns: d.attributes, bytes: buf.byteLength }, [...buffers]];
}

/**
 * One point as stored, for picking: the node's payload decoded again (the browser's cache answers, or a 304)
 * rather than the Float32 GPU copy, so the position is the stored integers × scale + offset in float64 and
 * 64-bit attributes (GPS time) and 16-bit colours keep every digit; the layers' columns at the same index.
 */
async function loadPoint(q: PointRequest): Promise<PointResult> {
  const [buf, ...layers] = await Promise.all([fetchBytes(q.url, q.headers), ...q.layers.map((l) => fetchBytes(l.url, q.headers))]);
  const p = decodeNode(buf ?? new Uint8Array(0));
  const i = q.index;
  if (!(i >= 0 && i < p.count)) throw new Error(`point ${i} is not in the node (${p.count} points)`);
  const position: [number, number, number] = [p.X[i] * q.scale[0] + q.offset[0], p.Y[i] * q.scale[1] + q.offset[1], p.Z[i] * q.scale[2] + q.offset[2]];
  const attributes: Record<string, number> = {};
  for (const [name, arr] of Object.entries(p.attributes as Record<string, ArrayLike<number | bigint>>)) attributes[name] = Number(arr[i]);
  layers.forEach((b, k) => {
    if (!b) return; // the layer does not cover this node
    const d = decodeLayerNode(b, { view: true });
    for (const [name, col] of Object.entries(d.attributes)) attributes[`${q.layers[k].name}.${name}`] = Number((col as ArrayLike<number | bigint>)[i]);
  });
  return { position, attributes };
}
