/**
 * A generated scene as an ingest input, streamed from the generator (@vantage/scene) instead of read from
 * a file: a billion points would be a 36 GB LAS file. The input is named like a file, `scene:<points>`
 * (options after commas: `scene:1000000000,seed=2,epoch=2`), so it travels wherever file names travel (the
 * job's sources, distribution tasks sent to other threads or hosts). Each distribution part generates its
 * own part of the scene (sceneParts): generation runs on the workers, in parallel, and a part's points are
 * the same whichever worker generates it, so the nodes are the same whatever the number of workers.
 */
import { crsFromVlrs, dimensionsFor, encodeRecords, gridToReal, pointFormatSize, type Bounds3, type LasHeader, type PointChunk, type PointFileReader } from '@vantage/las';
import { SCENE_PART_POINTS, describeScene, generateScenePart, sceneParts, type SceneOptions } from '@vantage/scene';
import { Distributor, regrid, type DistributeResult, type DistributeTask } from './distribute.ts';

/** A scene input's options: those of `vantage generate`, and the part size (tests use small parts). */
export interface SceneInput {
  points: number;
  seed: number;
  epoch: 1 | 2;
  partPoints: number;
}

const PREFIX = 'scene:';

/** Whether an input name names a generated scene rather than a file. */
export function isSceneInput(name: string): boolean {
  return name.startsWith(PREFIX);
}

/** The input name of a scene (options at their defaults are left out). */
export function sceneInputName(o: { points: number; seed?: number; epoch?: 1 | 2; partPoints?: number }): string {
  const s = parseSceneInput(`${PREFIX}${o.points}`);
  const opts = [
    o.seed !== undefined && o.seed !== 1 ? `seed=${o.seed}` : '',
    o.epoch === 2 ? 'epoch=2' : '',
    o.partPoints !== undefined && o.partPoints !== SCENE_PART_POINTS ? `part=${o.partPoints}` : '',
  ].filter(Boolean);
  return [`${PREFIX}${s.points}`, ...opts].join(',');
}

const int = (name: string, field: string, v: string, min: number): number => {
  const n = Number(v);
  if (!/^\d+$/.test(v) || !Number.isSafeInteger(n) || n < min) throw new Error(`${name}: ${field} must be an integer of at least ${min}, got "${v}"`);
  return n;
};

/** The options of a scene input name; a clear error naming the field for a bad one. */
export function parseSceneInput(name: string): SceneInput {
  if (!isSceneInput(name)) throw new Error(`${name}: not a scene input (scene:<points>[,seed=<n>][,epoch=2])`);
  const [count, ...rest] = name.slice(PREFIX.length).split(',');
  const s: SceneInput = { points: int(name, 'points', count ?? '', 1), seed: 1, epoch: 1, partPoints: SCENE_PART_POINTS };
  for (const kv of rest) {
    const [k, v = ''] = kv.split('=');
    if (k === 'seed') s.seed = int(name, 'seed', v, 0);
    else if (k === 'epoch') {
      if (v !== '1' && v !== '2') throw new Error(`${name}: epoch must be 1 or 2, got "${v}"`);
      s.epoch = Number(v) as 1 | 2;
    } else if (k === 'part') s.partPoints = int(name, 'part', v, 1);
    else throw new Error(`${name}: unknown scene option "${k}" (seed, epoch, part)`);
  }
  return s;
}

const sceneOptions = (s: SceneInput): SceneOptions => ({ points: s.points, seed: s.seed, epoch: s.epoch });

/**
 * How far the planned heights reach past the scene model's estimate (describeScene samples the terrain on a
 * 49 × 49 grid, so a dip between samples, with the low noise 15.5 m under the ground, can lie below it: the
 * lowest point of the 300 M scene was 5.4 m under it). Points outside the planned cube are taken all the
 * same (the cube grows), but one level more of octree and a warning about "stale header bounds" of a
 * generated scene are avoidable; the cube's side comes from the horizontal extent, so the margin costs nothing.
 */
const Z_MARGIN = 100;

/** The header a `vantage generate` file of the scene would have, with the planned bounds (the scene model's, heights widened by Z_MARGIN). */
export function sceneHeader(name: string): LasHeader {
  const s = parseSceneInput(name);
  const info = describeScene(sceneOptions(s));
  const pointFormat = info.pointFormat;
  const recordLength = pointFormatSize(pointFormat);
  // The CRS exactly as a reader finds it in the WKT record that `vantage generate` writes.
  const crs = crsFromVlrs([{ userId: 'LASF_Projection', recordId: 2112, description: '', data: new TextEncoder().encode(info.crs.wkt), extended: false }], info.bounds);
  return {
    path: name, versionMajor: 1, versionMinor: 4, pointFormat, recordLength,
    pointCount: s.points, headerPointCount: s.points, pointsByReturn: new Array(15).fill(0),
    scale: info.scale, offset: info.offset,
    min: [info.bounds.min[0], info.bounds.min[1], info.bounds.min[2] - Z_MARGIN], max: [info.bounds.max[0], info.bounds.max[1], info.bounds.max[2] + Z_MARGIN],
    compressed: false, copc: false, systemIdentifier: `vantage scene seed ${s.seed} epoch ${s.epoch}`, generatingSoftware: 'vantage ingest --scene',
    creationDay: 0, creationYear: 0, globalEncoding: 0, fileSourceId: 0, offsetToPointData: 0, headerSize: 0,
    vlrs: [], evlrs: [], crs, dimensions: dimensionsFor(pointFormat, [], recordLength), extraBytes: [],
    fileSize: 0, evlrStart: 0, waveformStart: 0, guid: '0'.repeat(32), warnings: [],
  };
}

/** X/Y/Z grid bounds (minima then maxima) widened by a chunk's points. */
function widen(grid: number[], c: PointChunk): void {
  const { X, Y, Z } = c;
  let x0 = grid[0]!, y0 = grid[1]!, z0 = grid[2]!, x1 = grid[3]!, y1 = grid[4]!, z1 = grid[5]!;
  for (let i = 0; i < c.count; i++) {
    const x = X[i]!, y = Y[i]!, z = Z[i]!;
    if (x < x0) x0 = x; if (x > x1) x1 = x;
    if (y < y0) y0 = y; if (y > y1) y1 = y;
    if (z < z0) z0 = z; if (z > z1) z1 = z;
  }
  grid[0] = x0; grid[1] = y0; grid[2] = z0; grid[3] = x1; grid[4] = y1; grid[5] = z1;
}

/** Points per batch a part generates and distributes at a time (9 MiB of records). */
const BATCH = 1 << 18;

/**
 * PDRF 7 records (36 bytes, what the generator's points are) written through aligned typed views into a
 * reused buffer: the same bytes as encodeRecords, which goes through a DataView field by field and
 * allocates 9 MiB per batch. Best of 10 on a batch of 256 k scene points (machine load 5): encodeRecords
 * 50-69 ns per point, this 33 (the generator itself takes 400-450).
 */
export function encodePdrf7(c: PointChunk, out: Uint8Array): Uint8Array {
  const n = c.count;
  if (out.length < n * 36 || out.byteOffset % 8) throw new RangeError(`encodePdrf7: a buffer of ${n * 36} bytes at an 8-byte boundary is needed`);
  const i32 = new Int32Array(out.buffer, out.byteOffset, n * 9);
  const u16 = new Uint16Array(out.buffer, out.byteOffset, n * 18);
  const u8 = out;
  // Concrete array types (a missing attribute is zeros of its own type): loads from a mix of typed-array
  // types in one loop were polymorphic and took half the time saved.
  const A = c.attributes;
  const b8 = (k: string): Uint8Array => (A[k] as Uint8Array | undefined) ?? new Uint8Array(n);
  const w16 = (k: string): Uint16Array => (A[k] as Uint16Array | undefined) ?? new Uint16Array(n);
  const { X, Y, Z } = c;
  const intensity = w16('intensity'), rn = b8('returnNumber'), nr = b8('numberOfReturns');
  const syn = b8('synthetic'), key = b8('keyPoint'), wh = b8('withheld'), ovl = b8('overlap'), ch = b8('scannerChannel');
  const sdf = b8('scanDirectionFlag'), eof = b8('edgeOfFlightLine'), cls = b8('classification'), ud = b8('userData');
  const sa = A.scanAngle as Int16Array | undefined;
  const angle = sa ? new Uint16Array(sa.buffer, sa.byteOffset, n) : new Uint16Array(n);
  const psid = w16('pointSourceId'), red = w16('red'), green = w16('green'), blue = w16('blue');
  const g = A.gpsTime as Float64Array | undefined;
  const gps = g ? new Uint16Array(g.buffer, g.byteOffset, n * 4) : new Uint16Array(n * 4);
  for (let i = 0, w = 0, h = 0, b = 0; i < n; i++, w += 9, h += 18, b += 36) {
    i32[w] = X[i]!; i32[w + 1] = Y[i]!; i32[w + 2] = Z[i]!;
    u16[h + 6] = intensity[i]!;
    u8[b + 14] = (rn[i]! & 15) | ((nr[i]! & 15) << 4);
    u8[b + 15] = (syn[i]! & 1) | ((key[i]! & 1) << 1) | ((wh[i]! & 1) << 2) | ((ovl[i]! & 1) << 3) | ((ch[i]! & 3) << 4) | ((sdf[i]! & 1) << 6) | ((eof[i]! & 1) << 7);
    u8[b + 16] = cls[i]!; u8[b + 17] = ud[i]!;
    u16[h + 9] = angle[i]!; u16[h + 10] = psid[i]!;
    // GPS time at byte 22: not 8-aligned, so its bit pattern goes as four 16-bit words
    const q = i * 4;
    u16[h + 11] = gps[q]!; u16[h + 12] = gps[q + 1]!; u16[h + 13] = gps[q + 2]!; u16[h + 14] = gps[q + 3]!;
    u16[h + 15] = red[i]!; u16[h + 16] = green[i]!; u16[h + 17] = blue[i]!;
  }
  return out.subarray(0, n * 36);
}

/**
 * The records of one part of a scene, batch by batch, and the part's grid bounds. Each batch is the same
 * buffer, valid until the next (the distribution copies what it keeps).
 */
function* partRecords(name: string, part: number, grid: number[]): Generator<{ count: number; data: Uint8Array }> {
  const s = parseSceneInput(name);
  const h = sceneHeader(name);
  const fast = h.pointFormat === 7 && h.recordLength === 36;
  let out: Uint8Array | undefined;
  for (const c of generateScenePart(sceneOptions(s), part, s.partPoints, BATCH, true)) {
    widen(grid, c);
    out ??= new Uint8Array(BATCH * h.recordLength);
    yield { count: c.count, data: fast ? encodePdrf7(c, out) : encodeRecords(h, c) };
  }
}

/**
 * The ingest's reader of a scene input: the header, and the records of the whole scene, part after part
 * (what the ingest's distribution does in parallel, part by part, see distributeScenePart).
 */
export function openSceneInput(name: string): PointFileReader {
  const header = sceneHeader(name);
  const s = parseSceneInput(name);
  const grid = [Infinity, Infinity, Infinity, -Infinity, -Infinity, -Infinity];
  const all = async function* (): AsyncGenerator<{ count: number; data: Uint8Array }> {
    for (const p of sceneParts(sceneOptions(s), s.partPoints)) yield* partRecords(name, p.index, grid);
  };
  return {
    header, warnings: [],
    records: (opts) => {
      if (opts?.pointRange || opts?.lazChunkRange) throw new Error(`${name}: a scene input is read whole (its parts: sceneParts)`);
      return all();
    },
    chunks: () => { throw new Error(`${name}: a scene input gives records (chunks: @vantage/scene generateScene)`); },
    seenBounds: () => gridToReal(header, grid),
    close: async () => {},
  };
}

/** The distribution parts of a scene input: one per part of the scene, whatever the number of workers. */
export function sceneDistributionParts(name: string): DistributeTask['part'][] {
  const s = parseSceneInput(name);
  return sceneParts(sceneOptions(s), s.partPoints).map((p) => ({ scene: p.index }));
}

/** One distribution part of a scene input: its points generated here and distributed into the part's own spill files. */
export function distributeScenePart(task: DistributeTask & { part: { scene: number } }): DistributeResult {
  const h = sceneHeader(task.file);
  const d = new Distributor(task.layout, task.level, task.dir, task.maxBuffered);
  const grid = [Infinity, Infinity, Infinity, -Infinity, -Infinity, -Infinity];
  let count = 0;
  for (const b of partRecords(task.file, task.part.scene, grid)) {
    regrid(b.data, b.count, h.recordLength, h, task.layout);
    d.add(b.data, b.count);
    count += b.count;
  }
  const outside = d.outside();
  return { cells: d.finish(), count, seen: gridToReal(h, grid), ...(outside ? { outside } : {}) };
}
