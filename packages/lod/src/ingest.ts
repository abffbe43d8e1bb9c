import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { boundsUsable, boundsWarnings, openPointFile, type Bounds3, type LasHeader, type PointFileReader } from '@vantage/las';
import { DATASET_ID_RE, footprintOf, NodeFileWriter, quadKeyFor, resolveCrsOverride, Store, type CrsOverride, type DatasetMeta, type NodeRecord } from '@vantage/store';
import { writeFolderThumbnail, type ThumbnailOptions } from './thumbnail.ts';
import { runTask, startWorkers } from './dispatch.ts';
import { keyOrigin, type DatasetLayout } from './layout.ts';
import { updateRanges } from './ranges.ts';
import type { BuildTask, ChunkResult, TaskResult } from './tasks.ts';
import { distributeOutside, growCube, joinCells, splitCell, type CellFiles, type DistributeTask, type OutsideFile } from './distribute.ts';
import type { WorkerPool } from '@vantage/workers';
import { defaultKernelUrl } from '@vantage/wasm-kernels';
import { fileURLToPath } from 'node:url';
import { RemoteTasks, inKeyOrder, type ClusterIngest, type RemoteChunkResult } from './remote.ts';
import { isSceneInput, openSceneInput, sceneDistributionParts } from './scene-source.ts';
import { checkSpace } from './space.ts';

export interface IngestProgress {
  phase: 'scan' | 'distribute' | 'split' | 'build' | 'top' | 'thumbnail' | 'publish';
  done: number;
  total: number;
  unit: 'points' | 'chunks';
}

export interface IngestOptions {
  /** Dataset id (lowercase letters, digits, '-'); default from the first file name. */
  id?: string;
  name?: string;
  /** Memory budget in bytes for the whole ingest. Default: a quarter of RAM, at most 8 GiB. */
  memory?: number;
  workers?: number;
  gridSize?: number;
  maxLeafPoints?: number;
  /** Brotli quality of node payloads (0–11); 2 compresses like deflate -6 at seven times its speed. */
  compressionLevel?: number;
  onProgress?: (p: IngestProgress) => void;
  /**
   * The dataset's CRS instead of the files' own: `EPSG:<code>` or a WKT (see resolveCrsOverride of
   * @vantage/store). It decides the footprint too. Checked before any file is opened.
   */
  crs?: string;
  /** The top-down thumbnail stored in the dataset folder (thumbnail.ts): on by default; false skips it. */
  thumbnail?: boolean | ThumbnailOptions;
  /** Aborting stops the ingest at its next progress step; nothing is published, the work folder goes. */
  signal?: AbortSignal;
  /** Called with each warning as it arises (they are also in the result). */
  onWarning?: (message: string) => void;
  /**
   * Cluster mode: the tasks go to the work queue and their files through object storage (remote.ts), not to
   * this process's worker threads; `workers` and `memory` still plan the chunks (so the nodes are the same as
   * a local ingest's with the same settings, whatever the number of worker processes).
   */
  cluster?: ClusterIngest;
  /** Opens the store the dataset is published into (cluster mode: Store.connect); default Store.open(storeDir). */
  openStore?: (storeDir: string) => Promise<Store>;
  /** Free bytes of the store's file system instead of asking it (tests of the space check, space.ts). */
  freeBytes?: number;
}

export interface IngestResult {
  dataset: DatasetMeta;
  seconds: number;
  peakRss: number;
  bytesPerPoint: number;
  /** Seconds of each phase that ran (from its first progress report to the next phase's; the first from the start). */
  phases: Partial<Record<IngestProgress['phase'], number>>;
  /** Things the user should know (a budget too small to keep). */
  warnings: string[];
}

const mib = (b: number): string => `${Math.round(b / 2 ** 20)} MiB`;

export const DEFAULT_MEMORY = Math.min(8 * 2 ** 30, Math.floor(os.totalmem() / 4));

/** An input as the job and the dataset name their sources: a file's absolute path, a scene input's name. */
const sourceOf = (f: string): string => (isSceneInput(f) ? f : path.resolve(f));

export function datasetIdFrom(file: string): string {
  const base = path.basename(file).replace(/\.(copc\.)?(las|laz)$/i, '');
  const id = base.toLowerCase().replace(/[^a-z0-9]+/g, '-').replace(/^-+|-+$/g, '').slice(0, 64);
  return id || 'dataset';
}

/**
 * Per-point memory of a chunk in a worker. In lod.wasm: the records, the octree's sort buffers and
 * sample lists (about 50 bytes), the node columns; the TypeScript path also holds decoded copies.
 */
function bytesPerChunkPoint(recordLength: number, wasm: boolean): number {
  return wasm ? recordLength * 2 + 64 : recordLength * 5 + 60;
}

/**
 * The runtime itself: Node, the modules, the catalog, per worker its isolate and WASM instance, and the
 * allocators' slack (measured: a 20 M-point ingest peaks at 230-245 MiB with budgets of 192-256 MiB).
 */
const runtimeBytes = (workers: number): number => (96 + 32 * workers) * 2 ** 20;

/**
 * Smallest chunk: a chunk's root keeps up to a grid layer (128² points on a surface) for the upper
 * levels, so chunks must be much larger than that or the upper levels end up holding most points.
 */
const MIN_CHUNK_POINTS = 200_000;

export interface MemoryPlan {
  /** Largest chunk a worker builds at once. */
  chunkPoints: number;
  /** Spill buffers of the distribution, all workers together. */
  spillBytes: number;
  /** The smallest budget this plan keeps to (below it the smallest chunks exceed the budget). */
  minimum: number;
}

/**
 * Splits a memory budget: the runtime first, then 60 % of the rest for the chunks being built (one per
 * worker) and 25 % for spill buffers; the remainder covers payloads on their way to disk and the garbage
 * collector's slack.
 */
export function memoryPlan(memory: number, workers: number, recordLength: number, wasm = lodWasmBuilt()): MemoryPlan {
  const perPoint = bytesPerChunkPoint(recordLength, wasm);
  const usable = Math.max(0, memory - runtimeBytes(workers));
  const minimum = runtimeBytes(workers) + Math.ceil((workers * MIN_CHUNK_POINTS * perPoint) / 0.6);
  return {
    chunkPoints: Math.max(MIN_CHUNK_POINTS, Math.floor((usable * 0.6) / workers / perPoint)),
    spillBytes: Math.max(16 << 20, Math.floor(usable * 0.25)),
    minimum,
  };
}

function lodWasmBuilt(): boolean {
  try {
    return fs.existsSync(fileURLToPath(defaultKernelUrl('lod')));
  } catch {
    return false;
  }
}

function sameLayout(a: LasHeader, b: LasHeader): boolean {
  return a.pointFormat === b.pointFormat && a.recordLength === b.recordLength &&
    JSON.stringify(a.dimensions.map((d) => [d.name, d.type])) === JSON.stringify(b.dimensions.map((d) => [d.name, d.type]));
}

/**
 * One ingest: its settings, the resources it holds (each made inside the ingest's try, all released by
 * `release`, whatever happened: a timer or an open store left behind kept the process alive), and what
 * its phases share.
 */
class IngestRun {
  readonly t0 = performance.now();
  /** Seconds from the start to each phase's first progress report. */
  readonly phaseStarts: Partial<Record<IngestProgress['phase'], number>> = {};
  peakRss = process.memoryUsage().rss;
  readonly warnings: string[] = [];
  readonly progress: (p: IngestProgress) => void;
  readonly memory: number;
  readonly workers: number;
  readonly gridSize: number;
  readers: PointFileReader[] = [];
  store: Store | undefined;
  jobId: string | undefined;
  /** The ingest's folder in the store's work area (spill files, roots, the new dataset folder). */
  work: string | undefined;
  pool: WorkerPool<BuildTask, unknown> | undefined;
  /** Cluster mode: where the tasks run instead of `pool`. */
  remote: RemoteTasks | undefined;
  nodes: NodeFile | undefined;
  private rssTimer: NodeJS.Timeout | undefined;

  constructor(readonly id: string, readonly files: string[], readonly opts: IngestOptions, readonly crs?: CrsOverride) {
    // Every phase reports progress often: the one place where a cancelled ingest notices it.
    this.progress = (p) => {
      opts.signal?.throwIfAborted();
      this.phaseStarts[p.phase] ??= (performance.now() - this.t0) / 1000;
      opts.onProgress?.(p);
    };
    this.memory = opts.memory ?? DEFAULT_MEMORY;
    this.workers = Math.max(1, opts.workers ?? Math.min(os.availableParallelism(), 8));
    this.gridSize = opts.gridSize ?? 128;
  }

  readonly sampleRss = (): void => { this.peakRss = Math.max(this.peakRss, process.memoryUsage().rss); };

  readonly warn = (m: string): void => { this.warnings.push(m); this.opts.onWarning?.(m); };

  startSampling(): void {
    this.rssTimer = setInterval(this.sampleRss, 100);
    this.rssTimer.unref();
  }

  /** Runs a task in the worker pool, started on first use. */
  inPool<T extends BuildTask>(task: T): Promise<TaskResult<T>> {
    if (this.remote) return this.remote.run(task);
    const p = (this.pool ??= startWorkers(this.workers));
    return p.run(task) as Promise<TaskResult<T>>;
  }

  /** A chunk's or merge's nodes into nodes.bin. */
  take(r: ChunkResult): void {
    this.nodes!.take(r);
    this.sampleRss();
  }

  /** Cluster mode: a result's nodes come from the object its worker wrote. */
  async takeRemote(r: RemoteChunkResult): Promise<void> {
    this.take({ ...r, nodes: await this.remote!.nodes(r) });
  }

  /** The job row records the failure. */
  async fail(e: Error): Promise<void> {
    if (this.store && this.jobId !== undefined) await this.store.finishJob(this.jobId, e.message).catch(() => {});
  }

  async release(): Promise<void> {
    clearInterval(this.rssTimer);
    this.nodes?.abort();
    await this.pool?.close().catch(() => {});
    for (const r of this.readers) await r.close().catch(() => {});
    await this.remote?.cleanup().catch((e: Error) => this.warn(`temporary objects of the ingest were not all deleted: ${e.message}`));
    if (this.work) fs.rmSync(this.work, { recursive: true, force: true });
    await this.store?.close();
  }
}

/** What the headers decided: the dataset's grid and cube (grown while distributing), chunk and buffer sizes. */
interface IngestPlan {
  h0: LasHeader;
  totalPoints: number;
  /** Bounds the cube was first planned around (header bounds, or scanned ones where those are unusable). */
  planned: Bounds3;
  maxChunkPoints: number;
  maxBuffered: number;
  layout: DatasetLayout;
  spillDir: string;
}

/** The dataset's nodes as they are built: their payloads (the store's nodes.bin writer), rows and attribute ranges. */
class NodeFile {
  readonly records: NodeRecord[] = [];
  readonly ranges: Record<string, [number, number]> = {};
  private readonly file: NodeFileWriter;

  constructor(readonly dir: string) {
    this.file = new NodeFileWriter(dir);
  }

  /** Bytes in nodes.bin so far. */
  get bytes(): number {
    return this.file.bytes;
  }

  take(r: ChunkResult): void {
    for (const n of r.nodes) {
      const { byteOffset, byteSize } = this.file.append(n.payload);
      this.records.push({
        key: n.key, level: n.level, numPoints: n.numPoints, byteOffset, byteSize,
        min: n.min, max: n.max, spacing: n.spacing, geometricError: n.geometricError, childMask: n.childMask,
      });
    }
    for (const [k, v] of Object.entries(r.ranges)) updateRanges(this.ranges, { [k]: new Float64Array(v) });
  }

  finish(): void {
    this.file.finish();
  }

  abort(): void {
    this.file.close();
  }
}

/**
 * Builds the LOD index of one dataset from one or more LAS/LAZ files (all files become one dataset)
 * and publishes it into the store atomically.
 */
export async function ingest(storeDir: string, files: string[], opts: IngestOptions = {}): Promise<IngestResult> {
  if (!files.length) throw new Error('ingest needs at least one input file');
  // Everything that can be refused without opening anything is refused first.
  const id = opts.id ?? datasetIdFrom(files[0]);
  if (!DATASET_ID_RE.test(id)) throw new Error(`Invalid dataset id "${id}": use lowercase letters, digits and '-'`);
  let crs: CrsOverride | undefined;
  if (opts.crs !== undefined) {
    try {
      crs = resolveCrsOverride(opts.crs);
    } catch (e) {
      throw new Error(`Invalid CRS override: ${(e as Error).message}`);
    }
  }
  opts.signal?.throwIfAborted();
  const run = new IngestRun(id, files, opts, crs);
  try {
    run.startSampling();
    await openInputs(run, storeDir);
    const plan = await planDataset(run);
    const { cells, bounds } = await distributePoints(run, plan);
    await run.remote?.fetch(cells.filter((c) => tooBig(plan, c)).flatMap((c) => c.files.map((f) => f.path)));
    const chunks = splitCells(run, plan, cells);
    run.nodes = new NodeFile(path.join(run.work!, 'out'));
    const roots = await buildChunks(run, plan, chunks);
    await buildUpperLevels(run, plan, roots, bounds);
    await run.pool?.close();
    run.pool = undefined;
    run.nodes.finish();
    fs.rmSync(plan.spillDir, { recursive: true, force: true });
    completeHierarchy(run.nodes, plan.layout);
    const stored = run.nodes.records.reduce((s, r) => s + r.numPoints, 0);
    if (stored !== plan.totalPoints) throw new Error(`internal: ${stored} points stored in nodes for ${plan.totalPoints} read`);
    const thumbnail = await thumbnailOf(run, plan, bounds);
    return await publish(run, plan, bounds, thumbnail);
  } catch (e) {
    await run.fail(e as Error);
    throw e;
  } finally {
    await run.release();
  }
}

/** The input files opened (headers read), the store's job and work folder; files of one dataset must share their layout. */
async function openInputs(run: IngestRun, storeDir: string): Promise<void> {
  for (const f of run.files) run.readers.push(isSceneInput(f) ? openSceneInput(f) : await openPointFile(f, { onWarning: run.warn }));
  run.store = run.opts.openStore ? await run.opts.openStore(storeDir) : Store.open(storeDir);
  run.jobId = await run.store.beginJob(run.id, run.files.map(sourceOf));
  run.work = run.store.makeWorkDir(`ingest-${run.id}`);
  if (run.opts.cluster) run.remote = new RemoteTasks(run.opts.cluster, run.work, `${run.id}@${run.jobId}`, `ingest of ${run.id}`);
  const h0 = run.readers[0].header;
  for (const r of run.readers.slice(1)) {
    if (!sameLayout(h0, r.header)) {
      throw new Error(`${r.header.path}: point format ${r.header.pointFormat}/${r.header.recordLength} bytes differs from ${h0.path} (${h0.pointFormat}/${h0.recordLength}); files of one dataset must share their point layout`);
    }
  }
}

/** The dataset's grid, first cube and chunk sizes, from the headers and the memory budget. */
async function planDataset(run: IngestRun): Promise<IngestPlan> {
  const { readers, workers } = run;
  const h0 = readers[0].header;
  const totalPoints = readers.reduce((s, r) => s + r.header.pointCount, 0);
  const { scale, offset } = h0;
  // The cube comes from the header bounds; a file whose bounds are unusable (NaN, zeros, min > max) is
  // read once for its true bounds. Stale bounds are found while distributing, and the cube grows.
  const planBounds: Bounds3[] = [];
  for (const r of readers) {
    if (!r.header.pointCount) continue;
    if (boundsUsable(r.header)) { planBounds.push({ min: r.header.min, max: r.header.max }); continue; }
    planBounds.push(await scanBounds(r, run.progress));
  }
  const planned = planBounds.length ? unionBounds(planBounds) : { min: [0, 0, 0] as [number, number, number], max: [0, 0, 0] as [number, number, number] };
  const { cubeMin, cubeBits } = cubeFor(planned, scale, offset);

  checkSpace(run.work!, totalPoints, h0.recordLength, run.opts.freeBytes);
  // Chunks must fit the budget with every worker busy, and be small enough to keep all workers busy.
  const mem = memoryPlan(run.memory, workers, h0.recordLength);
  if (run.memory < mem.minimum) {
    run.warn(`--memory ${mib(run.memory)} is below the ${mib(mem.minimum)} an ingest with ${workers} worker${workers > 1 ? 's' : ''} needs ` +
      `(the runtime and a chunk of ${MIN_CHUNK_POINTS.toLocaleString('en-US')} points per worker): it will use about that much`);
  }
  const maxChunkPoints = Math.min(mem.chunkPoints, Math.max(1_000_000, Math.ceil(totalPoints / (workers * 3))));
  const layout: DatasetLayout = {
    pointFormat: h0.pointFormat, recordLength: h0.recordLength, dimensions: h0.dimensions,
    scale, offset, cubeMin, cubeBits, gridSize: run.gridSize,
    maxLeafPoints: run.opts.maxLeafPoints ?? 60_000, compressionLevel: run.opts.compressionLevel ?? 2,
  };
  if (workers > 1 && totalPoints > maxChunkPoints && !run.remote) run.pool = startWorkers(workers);
  for (const r of readers) await r.close();
  return { h0, totalPoints, planned, maxChunkPoints, maxBuffered: mem.spillBytes, layout, spillDir: path.join(run.work!, 'spill') };
}

/**
 * Distribution: every file in parts (ranges of records, or of LAZ chunks) that the workers read, decode
 * and distribute into their own spill files at once; a part's size keeps the progress moving. Records
 * outside the cube are kept aside with their bounds, as is what each file really spans.
 */
async function distributeOnce(run: IngestRun, plan: IngestPlan): Promise<{ cells: CellFiles[]; outside: OutsideFile[]; seen: Map<string, Bounds3> }> {
  const { layout, totalPoints, planned } = plan;
  const { workers } = run;
  // Cluster mode shares the parts like the pool does (remote tasks in parallel)
  const pool = run.pool ?? run.remote;
  fs.rmSync(plan.spillDir, { recursive: true, force: true });
  run.progress({ phase: 'distribute', done: 0, total: totalPoints, unit: 'points' });
  // First distribution level: assume a surface (airborne data is ~2D), at most a chunk per cell.
  // The cube is a power of two and the data fills only part of its footprint.
  const side = 2 ** layout.cubeBits;
  const [lo, hi] = [0, 1].map((e) => [0, 1, 2].map((a) => Math.round(((e ? planned.max : planned.min)[a] - layout.offset[a]) / layout.scale[a])));
  const occupancy = Math.min(1, Math.max(1 / 64, ((hi[0] - lo[0]) * (hi[1] - lo[1])) / (side * side)));
  let level = 0;
  while (totalPoints / (4 ** level * occupancy) > plan.maxChunkPoints && level < 10) level++;
  level = Math.min(level, layout.cubeBits);
  const parts: DistributeTask[] = [];
  const partPoints = pool ? Math.max(1 << 18, Math.ceil(totalPoints / (workers * 4))) : Infinity;
  for (const r of run.readers) {
    const h = r.header;
    if (!h.pointCount) continue;
    if (isSceneInput(h.path)) {
      // a scene's parts are the scene's own (each generated where it is distributed), not the pool's
      for (const part of sceneDistributionParts(h.path)) {
        parts.push({ kind: 'distribute', file: h.path, part, level, dir: path.join(plan.spillDir, `part${parts.length}`), maxBuffered: Math.floor(plan.maxBuffered / workers), layout });
      }
      continue;
    }
    const units = r.lazChunks?.length ?? h.pointCount;
    const n = Math.max(1, Math.min(units, Math.ceil(h.pointCount / partPoints)));
    for (let i = 0; i < n; i++) {
      const range: [number, number] = [Math.floor((units * i) / n), Math.floor((units * (i + 1)) / n)];
      parts.push({
        kind: 'distribute', file: h.path, part: r.lazChunks ? { lazChunks: range } : { points: range },
        level, dir: path.join(plan.spillDir, `part${parts.length}`), maxBuffered: Math.floor(plan.maxBuffered / workers), layout,
      });
    }
  }
  let done = 0;
  const seen = new Map<string, Bounds3>();
  const outside: OutsideFile[] = [];
  const distributeOne = async (p: DistributeTask): Promise<CellFiles[]> => {
    const r = await (pool ? run.inPool(p) : runTask(p));
    done += r.count;
    if (r.seen) seen.set(p.file, seen.has(p.file) ? unionBounds([seen.get(p.file)!, r.seen]) : r.seen);
    if (r.outside) outside.push(r.outside);
    run.progress({ phase: 'distribute', done, total: totalPoints, unit: 'points' });
    run.sampleRss();
    return r.cells;
  };
  // The pool queues parts (one per worker at a time); without it they run one after the other, each
  // holding its cell buffers, so the memory stays one part's whatever the number of files.
  const distributed: CellFiles[][] = [];
  if (pool) distributed.push(...await Promise.all(parts.map(distributeOne)));
  else for (const p of parts) distributed.push(await distributeOne(p));
  if (done !== totalPoints) throw new Error(`Read ${done} points but the headers announce ${totalPoints}`);
  // parts finish in any order: outside records in part order keep the output the same from run to run
  outside.sort((a, b) => partIndex(a.path) - partIndex(b.path));
  return { cells: joinCells(distributed), outside, seen };
}

/**
 * Every point into a cell of the cube. Stale header bounds are warned about; when many points fell
 * outside the cube the distribution is done again in the cube of the true bounds, else the cube grows
 * around the old one (plan.layout changes either way). Gives the cells and the points' true bounds.
 */
async function distributePoints(run: IngestRun, plan: IngestPlan): Promise<{ cells: CellFiles[]; bounds: Bounds3 }> {
  const { scale, offset } = plan.layout;
  let dist = await distributeOnce(run, plan);
  for (const r of run.readers) {
    const s = dist.seen.get(r.header.path);
    if (s) for (const w of boundsWarnings(r.header, s)) run.warn(w);
  }
  const outsideCount = dist.outside.reduce((s, o) => s + o.count, 0);
  if (outsideCount > Math.min(plan.maxChunkPoints, plan.totalPoints / 4)) {
    // Bounds far off: distribute again in the cube of the true bounds rather than carry that many aside.
    plan.layout = { ...plan.layout, ...cubeFor(unionBounds([...dist.seen.values()]), scale, offset) };
    dist = await distributeOnce(run, plan);
  }
  let cells = dist.cells;
  if (dist.outside.length) {
    // Stale bounds: the cube grows around the old one, which keeps every cell made so far (re-keyed).
    const outside = dist.outside;
    const lo = [0, 1, 2].map((a) => Math.min(...outside.map((o) => o.grid[a])));
    const hi = [0, 1, 2].map((a) => Math.max(...outside.map((o) => o.grid[a + 3])));
    const grown = growCube(plan.layout.cubeMin, plan.layout.cubeBits, lo, hi)!;
    checkCubeBits(grown.cubeBits, run.files);
    plan.layout = { ...plan.layout, cubeMin: grown.cubeMin, cubeBits: grown.cubeBits };
    cells = cells.map((c) => ({ ...c, key: `r${grown.prefix}${c.key.slice(1)}` }));
    await run.remote?.fetch(outside.map((o) => o.path));
    cells.push(...distributeOutside(plan.layout, grown.prefix, outside, path.join(plan.spillDir, 'outside')));
  }
  // The dataset's bounds are the points' own.
  return { cells, bounds: dist.seen.size ? unionBounds([...dist.seen.values()]) : plan.planned };
}

/** Whether a cell is too big for one worker and can be split. */
function tooBig(plan: IngestPlan, c: CellFiles): boolean {
  return c.count > plan.maxChunkPoints && plan.layout.cubeBits - (c.key.length - 1) > 1;
}

/** Cells too big for one worker split again from their spill files, until each is a chunk. */
function splitCells(run: IngestRun, plan: IngestPlan, cells: CellFiles[]): CellFiles[] {
  const { layout, maxChunkPoints } = plan;
  const pending = [...cells];
  const chunks: CellFiles[] = [];
  while (pending.length) {
    const c = pending.pop()!;
    const bits = layout.cubeBits - (c.key.length - 1);
    if (!tooBig(plan, c)) { chunks.push(c); continue; }
    run.progress({ phase: 'split', done: 0, total: c.count, unit: 'points' });
    const levels = Math.min(bits - 1, Math.max(1, Math.ceil(Math.log(c.count / (maxChunkPoints / 2)) / Math.log(4))));
    pending.push(...splitCell(layout, c, levels, path.join(plan.spillDir, c.key), plan.maxBuffered, keyOrigin(layout, c.key)));
  }
  return chunks;
}

/** The worker pool when there is more than one chunk to share between workers, else this thread. */
function builder(run: IngestRun, chunks: number): <T extends BuildTask>(task: T) => Promise<TaskResult<T>> {
  return run.remote || (run.workers > 1 && chunks > 1) ? (t) => run.inPool(t) : runTask;
}

/**
 * Each chunk's subtree built in the worker pool, largest first; its nodes go to nodes.bin, its root's
 * remaining points wait on disk for the upper levels (the roots given back).
 */
async function buildChunks(run: IngestRun, plan: IngestPlan, cells: CellFiles[]): Promise<ChunkResult[]> {
  const chunks = [...cells].sort((a, b) => b.count - a.count);
  run.progress({ phase: 'build', done: 0, total: chunks.length, unit: 'chunks' });
  if (process.env.VANTAGE_DEBUG) console.error(`chunks ${chunks.length}, max ${chunks[0]?.count}, maxChunkPoints ${plan.maxChunkPoints}`);
  const build = builder(run, chunks.length);
  const rootsDir = path.join(run.work!, 'roots');
  fs.mkdirSync(rootsDir, { recursive: true });
  const roots: ChunkResult[] = [];
  let chunksDone = 0;
  // Cluster mode: nodes.bin gets the chunks in key order (their nodes wait in object storage meanwhile), so
  // its bytes do not depend on which worker finished first.
  const ordered = run.remote ? inKeyOrder<ChunkResult>(chunks.map((c) => c.key), (r) => run.takeRemote(r)) : undefined;
  await Promise.all(chunks.map(async (c) => {
    const r = await build({ kind: 'chunk', key: c.key, files: c.files, count: c.count, rootPath: path.join(rootsDir, `${c.key}.bin`), layout: plan.layout });
    for (const f of c.files) fs.rmSync(f.path, { force: true });
    if (ordered) await ordered(r); else run.take(r);
    // Keep only what the upper levels need: the node payloads are on disk already.
    roots.push({ ...r, nodes: [] });
    chunksDone++;
    run.progress({ phase: 'build', done: chunksDone, total: chunks.length, unit: 'chunks' });
  }));
  return roots;
}

/**
 * Upper levels, deepest first: siblings' remaining root points are subsampled into their parent, eight
 * subtrees at a time, so memory stays bounded however many chunks there are; then the dataset root.
 */
async function buildUpperLevels(run: IngestRun, plan: IngestPlan, chunkRoots: ChunkResult[], bounds: Bounds3): Promise<void> {
  const { layout } = plan;
  const build = builder(run, chunkRoots.length);
  const rootsDir = path.join(run.work!, 'roots');
  let roots = chunkRoots;
  run.progress({ phase: 'top', done: 0, total: 1, unit: 'chunks' });
  // Without points there are no chunks and nothing to merge: the dataset is its empty root.
  while (roots.length && !(roots.length === 1 && roots[0].key === 'r')) {
    const deepest = Math.max(...roots.map((r) => r.key.length));
    const groups = new Map<string, ChunkResult[]>();
    const next: ChunkResult[] = [];
    for (const r of roots) {
      if (r.key.length !== deepest) { next.push(r); continue; }
      const parent = r.key.slice(0, -1);
      groups.set(parent, [...(groups.get(parent) ?? []), r]);
    }
    // Chunks finish in any order; inputs sorted by key keep the output the same from run to run.
    for (const rs of groups.values()) rs.sort((a, b) => (a.key < b.key ? -1 : 1));
    const merged = await Promise.all([...groups].sort(([a], [b]) => (a < b ? -1 : 1)).map(([parent, rs]) => build({
      kind: 'merge', key: parent, inputs: rs.map((r) => ({ path: r.rootPath, count: r.rootCount })),
      rootPath: path.join(rootsDir, `${parent}.bin`), children: rs.map((r) => ({ key: r.key, childMask: r.rootChildMask })), layout,
    })));
    for (const m of merged) if (run.remote) await run.takeRemote(m); else run.take(m);
    if (process.env.VANTAGE_DEBUG) console.error(`level ${deepest - 1}: ${merged.length} merges, root points ${merged.reduce((s, m) => s + m.rootCount, 0)}, rss ${(process.memoryUsage().rss / 2 ** 20).toFixed(0)}`);
    roots = [...next, ...merged.map((m) => ({ ...m, nodes: [] }))];
  }
  const root = roots[0];
  if (root) {
    const top = await build({
      kind: 'merge', key: 'r', inputs: [{ path: root.rootPath, count: root.rootCount }], rootPath: path.join(rootsDir, 'final.bin'),
      children: [], childMask: root.rootChildMask, layout,
    });
    if (run.remote) await run.takeRemote(top); else run.take(top);
  } else {
    const side = 2 ** layout.cubeBits * layout.scale[0];
    run.nodes!.records.push({ key: 'r', level: 0, numPoints: 0, byteOffset: 0, byteSize: 0, min: bounds.min, max: bounds.max, spacing: side / layout.gridSize, geometricError: 0, childMask: 0 });
  }
}

/**
 * Inner nodes may have no points of their own (all taken by their parent): every ancestor row must exist.
 * Masks come from the nodes that exist (a small leaf can lose all its points to its parent). Rows end up
 * sorted by level, then key.
 */
function completeHierarchy(nodes: NodeFile, layout: DatasetLayout): void {
  const { records } = nodes;
  const { scale, offset } = layout;
  const have = new Set(records.map((r) => r.key));
  const masks = new Map<string, number>();
  for (const r of records) {
    for (let i = 2; i <= r.key.length; i++) {
      const parent = r.key.slice(0, i - 1);
      masks.set(parent, (masks.get(parent) ?? 0) | (1 << (r.key.charCodeAt(i - 1) - 48)));
    }
  }
  for (const r of records) {
    r.childMask = masks.get(r.key) ?? 0;
    if (!r.childMask) r.geometricError = 0;
  }
  for (const [k, m] of masks) {
    if (have.has(k)) continue;
    const side = (2 ** (layout.cubeBits - (k.length - 1))) * scale[0];
    const o = keyOrigin(layout, k);
    const mn = [0, 1, 2].map((a) => o[a] * scale[a] + offset[a]) as [number, number, number];
    records.push({ key: k, level: k.length - 1, numPoints: 0, byteOffset: nodes.bytes, byteSize: 0, min: mn, max: mn, spacing: side / layout.gridSize, geometricError: side / layout.gridSize, childMask: m });
    have.add(k);
  }
  records.sort((a, b) => a.level - b.level || (a.key < b.key ? -1 : 1));
}

/** The thumbnail written into the dataset folder; a failure to render one is a warning, not a failed ingest. */
async function thumbnailOf(run: IngestRun, plan: IngestPlan, bounds: Bounds3): Promise<DatasetMeta['thumbnail']> {
  if (run.opts.thumbnail === false || !plan.totalPoints) return undefined;
  run.progress({ phase: 'thumbnail', done: 0, total: 1, unit: 'chunks' });
  const { scale, offset, dimensions } = plan.layout;
  const dims = dimensions.map((d) => ({ name: d.name, max: run.nodes!.ranges[d.name]?.[1] }));
  try {
    return await writeFolderThumbnail(run.nodes!.dir, run.nodes!.records, { scale, offset, ...bounds }, dims, typeof run.opts.thumbnail === 'object' ? run.opts.thumbnail : {});
  } catch (e) {
    run.warn(`no thumbnail: ${(e as Error).message}`);
    return undefined;
  }
}

/** The dataset's metadata, and the dataset published into the store with its node rows. */
async function publish(run: IngestRun, plan: IngestPlan, bounds: Bounds3, thumbnail: DatasetMeta['thumbnail']): Promise<IngestResult> {
  const { h0, layout, totalPoints } = plan;
  const nodes = run.nodes!;
  const { records } = nodes;
  const { min, max } = bounds;
  run.progress({ phase: 'publish', done: 0, total: 1, unit: 'chunks' });
  // An override replaces the files' CRS whole (their WKT, EPSG code and any warning about them).
  const crs: DatasetMeta['crs'] = run.crs ?? h0.crs;
  const fp = footprintOf(crs, min, max);
  const dims = h0.dimensions.map((d) => {
    const r = nodes.ranges[d.name];
    return { ...d, ...(r ? { min: r[0], max: r[1] } : {}) };
  });
  const meta: DatasetMeta = {
    id: run.id, name: run.opts.name ?? path.basename(run.files[0]), sources: run.files.map(sourceOf),
    pointCount: totalPoints, nodeCount: records.length, depth: Math.max(...records.map((r) => r.level)),
    bytes: nodes.bytes, min: min as [number, number, number], max: max as [number, number, number],
    scale: layout.scale, offset: layout.offset, cubeMin: layout.cubeMin, cubeBits: layout.cubeBits, gridSize: layout.gridSize, dimensions: dims,
    crs: { ...crs, ...(fp.note && crs.source !== 'none' ? { warning: [crs.warning, fp.note].filter(Boolean).join('; ') } : {}) },
    pointFormat: h0.pointFormat, codec: 'vpc2+br',
    frame: fp.frame, footprint: fp.footprint, quadKey: quadKeyFor(fp.frame, fp.footprint),
    createdAt: new Date().toISOString(), dir: `${run.id}@${run.jobId}`,
    ...(thumbnail ? { thumbnail } : {}),
  };
  await run.store!.publishDataset(nodes.dir, meta, records);
  await run.store!.finishJob(run.jobId!);
  run.sampleRss();
  const seconds = (performance.now() - run.t0) / 1000;
  return { dataset: meta, seconds, peakRss: run.peakRss, bytesPerPoint: nodes.bytes / Math.max(1, totalPoints), phases: phaseSeconds(run.phaseStarts, seconds), warnings: run.warnings };
}

/** Reads a file once for the true bounds of its points (its header's are unusable). */
async function scanBounds(r: PointFileReader, progress: (p: IngestProgress) => void): Promise<Bounds3> {
  let done = 0;
  for await (const b of r.records({ maxPoints: 1 << 18, reuse: true })) {
    done += b.count;
    progress({ phase: 'scan', done, total: r.header.pointCount, unit: 'points' });
  }
  const seen = r.seenBounds();
  if (!seen) throw new Error(`${r.header.path}: no points could be read`);
  return seen;
}

function unionBounds(bs: Bounds3[]): Bounds3 {
  const min = [0, 1, 2].map((a) => Math.min(...bs.map((b) => b.min[a]))) as [number, number, number];
  const max = [0, 1, 2].map((a) => Math.max(...bs.map((b) => b.max[a]))) as [number, number, number];
  return { min, max };
}

/** The octree cube (integer grid origin, side 2^bits) around real bounds, a grid step of margin each side. */
function cubeFor(b: Bounds3, scale: number[], offset: number[]): { cubeMin: [number, number, number]; cubeBits: number } {
  const imin = [0, 1, 2].map((a) => Math.floor((b.min[a] - offset[a]) / scale[a]) - 1) as [number, number, number];
  const imax = [0, 1, 2].map((a) => Math.ceil((b.max[a] - offset[a]) / scale[a]) + 1);
  const extent = Math.max(...[0, 1, 2].map((a) => imax[a] - imin[a] + 1));
  const cubeBits = Math.max(1, Math.ceil(Math.log2(extent)));
  if (cubeBits > 31) throw new Error(`Dataset extent of ${extent} grid units is too large for 32-bit coordinates; check the header bounds and scale`);
  return { cubeMin: imin, cubeBits };
}

function checkCubeBits(bits: number, files: string[]): void {
  if (bits > 31) throw new Error(`${files.join(', ')}: the points span more than 2^31 grid units, too much for 32-bit coordinates (corrupt coordinates?)`);
}

/** A distribution part's number, from its spill folder (…/part12/outside.bin). */
function partIndex(p: string): number {
  return Number(/part(\d+)/.exec(p)?.[1] ?? 0);
}

/** Each phase's seconds, from the phases' first reports (in the order they came) and the ingest's end. */
function phaseSeconds(starts: Partial<Record<IngestProgress['phase'], number>>, end: number): Partial<Record<IngestProgress['phase'], number>> {
  const list = (Object.entries(starts) as [IngestProgress['phase'], number][]).sort((a, b) => a[1] - b[1]);
  return Object.fromEntries(list.map(([phase, t], i) => [phase, (i + 1 < list.length ? list[i + 1]![1] : end) - (i ? t : 0)]));
}
