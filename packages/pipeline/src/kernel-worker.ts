/**
 * Kernel worker thread: one WASM instance of each kernel, one task at a time. Operations take
 * interleaved float32 xyz (core points first, then halo points) and return typed arrays as transferables.
 */
import { parentPort } from 'node:worker_threads';
import { encodeRecords, getLazPerf, openPointFile, type PointChunk, type PointFileReader, type RecordLayout } from '@vantage/las';
import { LazEncoder } from '@vantage/laz-encode';
import { loadKernel, type KnnKernel } from '@vantage/wasm-kernels';

// Readers stay open between tasks on the same file (header and chunk table parsed once).
const readers = new Map<string, Promise<PointFileReader>>();
function reader(file: string): Promise<PointFileReader> {
  let r = readers.get(file);
  if (!r) {
    r = openPointFile(file);
    readers.set(file, r);
    if (readers.size > 4) {
      const [oldest] = readers.keys();
      void readers.get(oldest)!.then((x) => x.close());
      readers.delete(oldest);
    }
  }
  return r;
}

// VANTAGE_TRACE=1: one line per task on stderr (for profiling the scheduler).
const TRACE = !!process.env.VANTAGE_TRACE;
const encoders = new Map<string, LazEncoder>();

let knn: Promise<KnnKernel> | null = null;
const getKnn = () => (knn ??= loadKernel('knn'));
// Compile the kernels at boot, before the first task needs them (a failure surfaces in that task).
getKnn().catch(() => undefined);
getLazPerf().catch(() => undefined);

type Args = Record<string, unknown>;
type Out = Record<string, ArrayBufferView | number | string>;

const ops: Record<string, (a: Args) => Promise<Out> | Out> = {
  async knnMean(a) {
    const k = await getKnn();
    const r = k.knnMeanDistances(a.xyz as Float32Array, a.nCore as number, a.k as number);
    return { mean: r.mean, kth: r.kth };
  },
  async radiusCount(a) {
    const k = await getKnn();
    return { counts: k.radiusCounts(a.xyz as Float32Array, a.nCore as number, a.radius as number, (a.cap as number | undefined) ?? 0xffffffff) };
  },
  async normals(a) {
    const k = await getKnn();
    const r = k.normals(a.xyz as Float32Array, a.nCore as number, a.k as number, (a.viewpoint as [number, number, number] | undefined) ?? [0, 0, 0]);
    return { normals: r.normals, curvature: r.curvature, eigenvalues: r.eigenvalues, kth: r.kth };
  },
  async voxel(a) {
    const k = await getKnn();
    const r = k.voxelGrid(a.xyz as Float32Array, a.leaf as number | [number, number, number]);
    return { keys: r.keys, sums: r.sums, counts: r.counts };
  },
  /** Decode LAZ chunks [from, to) of a file into columns. */
  async lazDecode(a) {
    const r = await reader(a.file as string);
    const range = a.range as [number, number];
    const parts = [];
    for await (const c of r.chunks({ lazChunkRange: range })) parts.push(c);
    const c = parts.length === 1 ? parts[0] : concatChunks(parts);
    const out: Out = { count: c.count, X: c.X, Y: c.Y, Z: c.Z };
    for (const [k, v] of Object.entries(c.attributes)) out[`a:${k}`] = v;
    return out;
  },
  /** LAS point records of a chunk of columns in a writer's record layout. */
  lasEncode(a) {
    return { records: encodeRecords(a.layout as RecordLayout, a.chunk as PointChunk) };
  },
  /** Compress one LAZ chunk of LAS records (the writer's layout; see WriterOptions.compressChunk). */
  lazCompress(a) {
    const key = `${a.pointFormat}/${a.recordLength}/${a.chunkSize}`;
    let e = encoders.get(key);
    if (!e) encoders.set(key, (e = new LazEncoder(a.pointFormat as number, a.recordLength as number, { chunkSize: a.chunkSize as number })));
    return { chunk: e.compressChunk(a.records as Uint8Array, a.count as number) };
  },
  /** For tests of the scheduler: keep the thread busy for `ms`. */
  burn(a) {
    const end = performance.now() + (a.ms as number);
    let x = 0;
    while (performance.now() < end) x++;
    return { spins: x };
  },
};

function concatChunks(parts: import('@vantage/las').PointChunk[]): import('@vantage/las').PointChunk {
  const count = parts.reduce((a, p) => a + p.count, 0);
  const cat = <T extends ArrayBufferView & { length: number; set(a: ArrayLike<number | bigint>, o: number): void }>(arrays: T[]): T => {
    const out = new (arrays[0].constructor as new (n: number) => T)(count);
    let o = 0;
    for (const a of arrays) { out.set(a as never, o); o += a.length; }
    return out;
  };
  const attributes: Record<string, never> = {};
  for (const k of Object.keys(parts[0].attributes)) attributes[k] = cat(parts.map((p) => p.attributes[k] as never));
  return { count, X: cat(parts.map((p) => p.X)), Y: cat(parts.map((p) => p.Y)), Z: cat(parts.map((p) => p.Z)), attributes };
}

parentPort!.on('message', async (m: { id: number; op: string; args: Args }) => {
  try {
    const f = ops[m.op];
    if (!f) throw new Error(`unknown kernel operation "${m.op}"`);
    const t0 = performance.now();
    const out = await f(m.args);
    if (TRACE) process.stderr.write(`[kernel worker] ${m.op} ${(performance.now() - t0).toFixed(1)} ms, started at ${(performance.timeOrigin + t0).toFixed(0)}\n`);
    const transfer = Object.values(out).filter((v): v is ArrayBufferView => ArrayBuffer.isView(v)).map((v) => v.buffer as ArrayBuffer);
    parentPort!.postMessage({ id: m.id, result: out }, [...new Set(transfer)]);
  } catch (e) {
    parentPort!.postMessage({ id: m.id, error: (e as Error).message ?? String(e) });
  }
});
