/**
 * Kernel worker thread: one WASM instance of each kernel, one task at a time, implementing the operations
 * of kernel-ops.ts (their arguments and results are typed there, for this side and the callers').
 */
import { parentPort } from 'node:worker_threads';
import { encodeRecords, getLazPerf, openPointFile, type PointChunk, type PointFileReader } from '@vantage/las';
import { LazEncoder } from '@vantage/laz-encode';
import { TiledCloud, c2cTile, loadChangeKernel, objectHeight, pointSpacing, type ChangeKernel } from '@vantage/change';
import { loadKernel, type KnnKernel } from '@vantage/wasm-kernels';
import { transferablesOf, type KernelArgs, type KernelOp, type KernelOpTable, type KernelReply, type KernelRequest, type KernelResult } from './kernel-ops.ts';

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
let change: Promise<ChangeKernel> | null = null;
const getChange = () => (change ??= loadChangeKernel());

const ops: KernelOpTable = {
  async knnMean(a) {
    const k = await getKnn();
    const r = k.knnMeanDistances(a.xyz, a.nCore, a.k);
    return { mean: r.mean, kth: r.kth };
  },
  async radiusCount(a) {
    const k = await getKnn();
    return { counts: k.radiusCounts(a.xyz, a.nCore, a.radius, a.cap ?? 0xffffffff) };
  },
  async normals(a) {
    const k = await getKnn();
    const r = k.normals(a.xyz, a.nCore, a.k, a.viewpoint ?? [0, 0, 0]);
    return { normals: r.normals, curvature: r.curvature, eigenvalues: r.eigenvalues, kth: r.kth };
  },
  async eigenScales(a) {
    const k = await getKnn();
    return k.eigenScales(a.xyz, a.nCore, a.ks);
  },
  async voxel(a) {
    const k = await getKnn();
    const r = k.voxelGrid(a.xyz, a.leaf);
    return { keys: r.keys, sums: r.sums, counts: r.counts };
  },
  async lazDecode(a) {
    const r = await reader(a.file);
    const parts = [];
    for await (const c of r.chunks({ lazChunkRange: a.range })) parts.push(c);
    return parts.length === 1 ? parts[0] : concatChunks(parts);
  },
  lasEncode(a) {
    return { records: encodeRecords(a.layout, a.chunk) };
  },
  lazCompress(a) {
    const key = `${a.pointFormat}/${a.recordLength}/${a.chunkSize}`;
    let e = encoders.get(key);
    if (!e) encoders.set(key, (e = new LazEncoder(a.pointFormat, a.recordLength, { chunkSize: a.chunkSize })));
    return { chunk: e.compressChunk(a.records, a.count) };
  },
  async m3c2(a) {
    // change.wasm: bit-identical to @vantage/change's m3c2Tile (the reference), about twice as fast.
    return (await getChange()).m3c2Tiles(a);
  },
  changeEpoch(a) {
    return {
      ...(a.spacing ? { spacing: pointSpacing(a.xyz) } : {}),
      ...(a.heightCell ? { height: objectHeight([a.xyz], a.heightCell) } : {}),
      ...(a.tiles ? { tiles: TiledCloud.index(a.xyz, a.tiles.layout, a.tiles.blockSide) } : {}),
    };
  },
  c2c(a) {
    return c2cTile(a);
  },
  burn(a) {
    const end = performance.now() + a.ms;
    let x = 0;
    while (performance.now() < end) x++;
    return { spins: x };
  },
};

function concatChunks(parts: PointChunk[]): PointChunk {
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

parentPort!.on('message', async (m: KernelRequest) => {
  try {
    if (!Object.hasOwn(ops, m.op)) throw new Error(`unknown kernel operation "${m.op}"`);
    // The caller's KernelRunner.run tied m.args to m.op; the message type does not carry that tie.
    const f = ops[m.op] as (a: KernelArgs<KernelOp>) => Promise<KernelResult<KernelOp>> | KernelResult<KernelOp>;
    const t0 = performance.now();
    const result = await f(m.args);
    if (TRACE) process.stderr.write(`[kernel worker] ${m.op} ${(performance.now() - t0).toFixed(1)} ms, started at ${(performance.timeOrigin + t0).toFixed(0)}\n`);
    parentPort!.postMessage({ id: m.id, result } satisfies KernelReply, transferablesOf(result));
  } catch (e) {
    parentPort!.postMessage({ id: m.id, error: (e as Error).message ?? String(e) } satisfies KernelReply);
  }
});
