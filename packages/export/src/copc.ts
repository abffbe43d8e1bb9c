/**
 * COPC (Cloud Optimized Point Cloud, copc.io 1.0) out of a stored dataset: LAS 1.4 PDRF 6/7/8 LAZ whose
 * first VLR is the COPC info record and whose points are grouped in one LAZ chunk per octree node (variable
 * chunk sizes), with the hierarchy (node key → chunk offset, size, points) in an EVLR.
 *
 * The store's LOD already is what COPC wants: a cube octree on the integer grid (cubeMin, side 2^cubeBits
 * grid steps) in which every point lives in exactly one node. With one scale for all three axes that cube is
 * a cube in real coordinates too, so the store's node keys ('r' + octant digits, x<<2|y<<1|z) map straight to
 * COPC's D-X-Y-Z keys and no point moves. Nodes whose points a filter drops entirely are left out; their
 * ancestors stay in the hierarchy (with 0 points) so a reader walking from the root finds every chunk.
 *
 * One hierarchy page holds every entry: pages are an option of the format for files too large to read the
 * hierarchy of at once (tens of thousands of entries are a few MiB).
 */
import { open, rename, unlink, type FileHandle } from 'node:fs/promises';
import { RecordStats, buildHeader, prepareFile, readHeader, vlrBytes, type FileLayout, type LasHeader, type RecordLayout, type WriterOptions } from '@vantage/las';
import type { Vlr } from '@vantage/las/types';
import type { DatasetMeta, NodeRecord } from '@vantage/store';

/** LASzip's chunk size value for "each chunk has its own point count" (the chunk table lists them). */
const VARIABLE_CHUNK_SIZE = 0xffffffff;
const COPC_INFO_BYTES = 160;
const ENTRY_BYTES = 32;
/** Compressed chunks awaited at once when compressing elsewhere (worker threads). */
const INFLIGHT = 4;

export class CopcError extends Error {
  constructor(readonly dataset: string, problem: string) {
    super(`COPC export of dataset "${dataset}": ${problem}`);
    this.name = 'CopcError';
  }
}

/** A COPC voxel key: depth and the node's position at that depth. */
export interface CopcKey { d: number; x: number; y: number; z: number }

/** The COPC key of a store node key ('r' + octant digits x<<2 | y<<1 | z). */
export function copcKey(storeKey: string): CopcKey {
  let x = 0, y = 0, z = 0;
  for (let i = 1; i < storeKey.length; i++) {
    const o = storeKey.charCodeAt(i) - 48;
    x = x * 2 + ((o >> 2) & 1); y = y * 2 + ((o >> 1) & 1); z = z * 2 + (o & 1);
  }
  return { d: storeKey.length - 1, x, y, z };
}

/** The COPC cube of a dataset: centre and half side in real coordinates; a clear error when the grid is not cubic. */
export function copcCube(meta: Pick<DatasetMeta, 'id' | 'scale' | 'offset' | 'cubeMin' | 'cubeBits'>): { center: [number, number, number]; halfsize: number } {
  const s = meta.scale[0];
  if (!(s > 0) || meta.scale[1] !== s || meta.scale[2] !== s) {
    throw new CopcError(meta.id, `the dataset's scale ${meta.scale.join(', ')} differs between axes (or is not positive): its octree is not a cube in real coordinates, which COPC requires; export it as LAZ instead`);
  }
  const side = 2 ** meta.cubeBits * s;
  const center = [0, 1, 2].map((a) => meta.cubeMin[a]! * s + meta.offset[a]! + side / 2) as [number, number, number];
  return { center, halfsize: side / 2 };
}

/** One node's selected records, in the output's record layout. */
export interface NodeRecords { node: NodeRecord; data: Uint8Array; count: number }

export interface CopcWriteInput {
  meta: DatasetMeta;
  /** The output's options (@vantage/las WriterOptions; `compress` and the chunk size are set here). */
  writer: WriterOptions;
  /** The root's sampling spacing (the COPC info's `spacing`). */
  spacing: number;
  /** Every node's selected records (called once, with the layout). */
  records: (layout: RecordLayout) => AsyncIterable<NodeRecords>;
  /** Compresses one chunk elsewhere (a worker pool built for a variable chunk size); default: on this thread. */
  compressChunk?: WriterOptions['compressChunk'];
}

interface Entry { key: CopcKey; offset: number; byteSize: number; pointCount: number }

/** Writes the COPC file at `path` (through `<path>.tmp-<pid>`, renamed when complete). */
export async function writeCopc(path: string, input: CopcWriteInput): Promise<LasHeader> {
  const { center, halfsize } = copcCube(input.meta);
  const opts: WriterOptions = { ...input.writer, compress: true, lazChunkSize: VARIABLE_CHUNK_SIZE };
  if (opts.pointFormat < 6 || opts.pointFormat > 8) throw new CopcError(input.meta.id, `point format ${opts.pointFormat} is not one COPC allows (6, 7, 8)`);
  const prep = await prepareFile(path, opts);
  const encoder = prep.encoder!;
  // The COPC info must be the first VLR (readers look for it at byte 375); its offsets are patched at the end.
  const info: Vlr = { userId: 'copc', recordId: 1, description: 'COPC info', data: new Uint8Array(COPC_INFO_BYTES), extended: false };
  const f: FileLayout = { ...prep.file, vlrs: [info, ...prep.file.vlrs], offsetToPointData: prep.file.offsetToPointData + 54 + COPC_INFO_BYTES };
  const { layout } = prep;
  const stats = new RecordStats(layout.pointFormat, layout.recordLength);
  const gps = { min: Infinity, max: -Infinity };
  const tmp = `${path}.tmp-${process.pid}`;
  const fh = await open(tmp, 'w');
  const out = new Output(fh);
  try {
    await out.write(new Uint8Array(f.headerSize));
    for (const v of f.vlrs) for (const b of vlrBytes(v, false)) await out.write(b);
    await out.write(new Uint8Array(8)); // chunk table offset
    const entries = new Map<string, Entry>();
    const chunks: { bytes: number; points: number }[] = [];
    const inflight: { node: NodeRecord; count: number; chunk: Promise<Uint8Array> }[] = [];
    const writeOldest = async (): Promise<void> => {
      const { node, count, chunk } = inflight.shift()!;
      const c = await chunk;
      entries.set(node.key, { key: copcKey(node.key), offset: out.pos, byteSize: c.length, pointCount: count });
      chunks.push({ bytes: c.length, points: count });
      await out.write(c);
    };
    try {
      for await (const r of input.records(layout)) {
        if (!r.count) continue;
        stats.add(r.data, r.count);
        gpsRange(r.data, r.count, layout.recordLength, gps);
        const records = r.data.subarray(0, r.count * layout.recordLength);
        const chunk = input.compressChunk ? input.compressChunk(records.slice(), r.count) : Promise.resolve(encoder.compressChunk(records, r.count));
        chunk.catch(() => undefined); // awaited in order by writeOldest
        inflight.push({ node: r.node, count: r.count, chunk });
        if (inflight.length >= INFLIGHT) await writeOldest();
      }
      while (inflight.length) await writeOldest();
    } finally {
      await Promise.allSettled(inflight.map((c) => c.chunk));
    }
    const tableAt = out.pos;
    await out.write(encoder.chunkTable(chunks));
    await out.patch(u64(tableAt), f.offsetToPointData);
    // Hierarchy: every node with points, and its ancestors (0 points) so that the tree is connected.
    for (const k of [...entries.keys()]) {
      for (let a = k.slice(0, -1); a.length >= 1; a = a.slice(0, -1)) {
        if (!entries.has(a)) entries.set(a, { key: copcKey(a), offset: 0, byteSize: 0, pointCount: 0 });
      }
    }
    if (!entries.size) entries.set('r', { key: copcKey('r'), offset: 0, byteSize: 0, pointCount: 0 });
    const page = hierarchyPage([...entries.values()]);
    const evlrStart = out.pos;
    const hierarchy: Vlr = { userId: 'copc', recordId: 1000, description: 'EPT hierarchy', data: page, extended: true };
    for (const v of [hierarchy, ...f.evlrs]) for (const b of vlrBytes(v, true)) await out.write(b);
    await out.patch(copcInfo(center, halfsize, input.spacing, evlrStart + 60, page.length, gps), f.headerSize + 54);
    await out.patch(buildHeader(opts, { ...f, evlrs: [hierarchy, ...f.evlrs] }, layout, stats, evlrStart), 0);
    await fh.close();
    await rename(tmp, path);
  } catch (e) {
    await fh.close().catch(() => undefined);
    await unlink(tmp).catch(() => undefined);
    throw e;
  }
  return readHeader(path);
}

/** Sequential writes with positioned patches. */
class Output {
  pos = 0;
  constructor(private readonly fh: FileHandle) {}

  async write(b: Uint8Array): Promise<void> {
    for (let done = 0; done < b.length;) {
      const { bytesWritten } = await this.fh.write(b, done, b.length - done, this.pos + done);
      done += bytesWritten;
    }
    this.pos += b.length;
  }

  async patch(b: Uint8Array, at: number): Promise<void> {
    await this.fh.write(b, 0, b.length, at);
  }
}

function u64(v: number): Uint8Array {
  const b = new Uint8Array(8);
  new DataView(b.buffer).setBigUint64(0, BigInt(v), true);
  return b;
}

/** GPS time (PDRF 6-8: f64 at byte 22 of each record) range, for the COPC info. */
function gpsRange(data: Uint8Array, n: number, rl: number, acc: { min: number; max: number }): void {
  const dv = new DataView(data.buffer, data.byteOffset, n * rl);
  for (let i = 0, p = 22; i < n; i++, p += rl) {
    const t = dv.getFloat64(p, true);
    if (t < acc.min) acc.min = t;
    if (t > acc.max) acc.max = t;
  }
}

/** The COPC info VLR's 160 bytes (copc.io: centre, halfsize, spacing, root page offset/size, GPS time range, 11 reserved u64). */
function copcInfo(center: number[], halfsize: number, spacing: number, rootOffset: number, rootSize: number, gps: { min: number; max: number }): Uint8Array {
  const b = new Uint8Array(COPC_INFO_BYTES);
  const dv = new DataView(b.buffer);
  center.forEach((c, k) => dv.setFloat64(8 * k, c, true));
  dv.setFloat64(24, halfsize, true);
  dv.setFloat64(32, spacing, true);
  dv.setBigUint64(40, BigInt(rootOffset), true);
  dv.setBigUint64(48, BigInt(rootSize), true);
  dv.setFloat64(56, Number.isFinite(gps.min) ? gps.min : 0, true);
  dv.setFloat64(64, Number.isFinite(gps.max) ? gps.max : 0, true);
  return b;
}

/** A hierarchy page: 32-byte entries (i32 D, X, Y, Z; u64 offset; i32 byteSize; i32 pointCount), coarse nodes first. */
function hierarchyPage(entries: Entry[]): Uint8Array {
  entries.sort((a, b) => a.key.d - b.key.d || a.key.x - b.key.x || a.key.y - b.key.y || a.key.z - b.key.z);
  const b = new Uint8Array(entries.length * ENTRY_BYTES);
  const dv = new DataView(b.buffer);
  entries.forEach((e, i) => {
    const p = i * ENTRY_BYTES;
    dv.setInt32(p, e.key.d, true); dv.setInt32(p + 4, e.key.x, true); dv.setInt32(p + 8, e.key.y, true); dv.setInt32(p + 12, e.key.z, true);
    dv.setBigUint64(p + 16, BigInt(e.offset), true);
    dv.setInt32(p + 24, e.byteSize, true);
    dv.setInt32(p + 28, e.pointCount, true);
  });
  return b;
}
