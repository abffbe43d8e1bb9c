/**
 * A generated scene as an ingest input, streamed from the generator (@vantage/scene) instead of read from
 * a file: a billion points would be a 36 GB LAS file. The input is named like a file, `scene:<points>`
 * (options after commas: `scene:1000000000,seed=2,epoch=2`), so it travels wherever file names travel (the
 * job's sources, distribution tasks sent to other threads or hosts). Each distribution part generates its
 * own part of the scene (sceneParts): generation runs on the workers, in parallel, and a part's points are
 * the same whichever worker generates it, so the nodes are the same whatever the number of workers.
 */
import { crsFromVlrs, dimensionsFor, encodeRecords, pointFormatSize, type Bounds3, type LasHeader, type PointChunk, type PointFileReader } from '@vantage/las';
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

/** The header a `vantage generate` file of the scene would have (its bounds: the scene model's, a little wider than the points'). */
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
    scale: info.scale, offset: info.offset, min: info.bounds.min, max: info.bounds.max,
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

/** Real bounds of grid bounds, computed as a file reader computes them (the same doubles). */
function gridToReal(h: Pick<LasHeader, 'scale' | 'offset'>, grid: number[]): Bounds3 | undefined {
  if (!(grid[0]! <= grid[3]!)) return undefined;
  const real = (k: number, v: number): number => v * h.scale[k]! + h.offset[k]!;
  const lo = [0, 1, 2].map((k) => Math.min(real(k, grid[k]!), real(k, grid[k + 3]!)));
  const hi = [0, 1, 2].map((k) => Math.max(real(k, grid[k]!), real(k, grid[k + 3]!)));
  return { min: lo as [number, number, number], max: hi as [number, number, number] };
}

/** Points per batch a part generates and distributes at a time (9 MiB of records). */
const BATCH = 1 << 18;

/** The records of one part of a scene, batch by batch (each batch a fresh buffer), and the part's grid bounds. */
function* partRecords(name: string, part: number, grid: number[]): Generator<{ count: number; data: Uint8Array }> {
  const s = parseSceneInput(name);
  const h = sceneHeader(name);
  for (const c of generateScenePart(sceneOptions(s), part, s.partPoints, BATCH)) {
    widen(grid, c);
    yield { count: c.count, data: encodeRecords(h, c) };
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
