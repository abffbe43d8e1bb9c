/**
 * The kernel operations of the pipeline's worker threads, typed once for both sides: nodes name an
 * operation and get its result type (`KernelRunner.run`), the worker (kernel-worker.ts) implements exactly
 * this table, and the messages between them are `KernelRequest` / `KernelReply`.
 *
 * Neighbourhood operations take interleaved float32 xyz, the `nCore` core points first, then halo points;
 * results are per core point. Typed arrays in results travel as transferables (see `transferablesOf`).
 */
import type { PointChunk, RecordLayout } from '@vantage/las';
import type { EigenScalesResult, KnnMeanResult, NormalsResult, VoxelGridResult } from '@vantage/wasm-kernels';
import type { SharedTileTask, SharedTiles, TileResult } from '@vantage/change';

type Xyz = { xyz: Float32Array; nCore: number };
type Vec3 = [number, number, number];

export interface KernelOps {
  /** PCL SOR: mean distance of each core point to its k nearest neighbours (self excluded). */
  knnMean: { args: Xyz & { k: number }; result: KnnMeanResult };
  /** PCL ROR: other points within radius of each core point, counting stops at cap. */
  radiusCount: { args: Xyz & { radius: number; cap?: number }; result: { counts: Uint32Array } };
  /** PCA normals, curvature and eigenvalues of the k nearest points, oriented towards viewpoint. */
  normals: { args: Xyz & { k: number; viewpoint?: Vec3 }; result: NormalsResult };
  /** PCA of the ks[0] < ks[1] < … nearest points from one search (eigen-features at several scales). */
  eigenScales: { args: Xyz & { ks: number[] }; result: EigenScalesResult };
  /** PCL VoxelGrid of one package: occupied voxels, their coordinate sums and point counts. */
  voxel: { args: { xyz: Float32Array; leaf: number | Vec3 }; result: Pick<VoxelGridResult, 'keys' | 'sums' | 'counts'> };
  /** Decode LAZ chunks [from, to) of a file into columns. */
  lazDecode: { args: { file: string; range: [number, number] }; result: PointChunk };
  /** LAS point records of a chunk of columns in a writer's record layout. */
  lasEncode: { args: { layout: RecordLayout; chunk: PointChunk }; result: { records: Uint8Array } };
  /** Compress one LAZ chunk of LAS records (the writer's layout; see WriterOptions.compressChunk). */
  lazCompress: { args: { pointFormat: number; recordLength: number; chunkSize: number; records: Uint8Array; count: number }; result: { chunk: Uint8Array } };
  /** M3C2 of one tile's core points (@vantage/change m3c2Tile): the worker gathers the tile from the shared epochs. */
  m3c2: { args: SharedTileTask; result: TileResult };
  /**
   * One epoch's part of the automatic M3C2 scales (@vantage/change pointSpacing, or objectHeight with `cell`),
   * or its tile index (TiledCloud over `tiles`): both epochs on two workers at once. xyz in shared memory.
   */
  changeEpoch: { args: { xyz: Float64Array; spacing?: true; heightCell?: number; tiles?: { layout: SharedTiles['layout']; blockSide: number } }; result: { spacing?: number; height?: number; tiles?: SharedTiles } };
  /** Nearest reference point of each query point (@vantage/change c2cTile): local indices, squared distances. */
  c2c: { args: { reference: Float64Array; query: Float64Array }; result: { nearest: Int32Array; distance2: Float64Array } };
  /** For tests of the scheduler: keep the thread busy for `ms`. */
  burn: { args: { ms: number }; result: { spins: number } };
}

export type KernelOp = keyof KernelOps;
export type KernelArgs<O extends KernelOp> = KernelOps[O]['args'];
export type KernelResult<O extends KernelOp> = KernelOps[O]['result'];

/**
 * A kernel task for the worker pool: an operation, its arguments, and the buffers to move with them.
 * `run({ op: 'voxel', args })` infers the operation, so its arguments and result are those of the table.
 */
export interface KernelTask<O extends KernelOp = KernelOp> {
  op: O;
  args: KernelArgs<O>;
  /** ArrayBuffers in args to move (not copy) to the worker. */
  transfer?: ArrayBuffer[];
}

/** What the worker implements: one function per operation. */
export type KernelOpTable = { [K in KernelOp]: (args: KernelArgs<K>) => Promise<KernelResult<K>> | KernelResult<K> };

/** Pool → worker: a task without its transfer list. */
export interface KernelRequest { id: number; op: KernelOp; args: KernelArgs<KernelOp> }
/** Worker → pool. */
export type KernelReply = { id: number; result: KernelResult<KernelOp>; error?: undefined } | { id: number; error: string; result?: undefined };

/** The buffers of the typed arrays in a result (and in its `attributes`), each once: what the reply moves. */
export function transferablesOf(result: object): ArrayBuffer[] {
  const views: ArrayBufferView[] = [];
  const collect = (o: object): void => {
    for (const v of Object.values(o)) if (ArrayBuffer.isView(v)) views.push(v);
  };
  collect(result);
  const attributes = (result as { attributes?: unknown }).attributes;
  if (attributes && typeof attributes === 'object') collect(attributes);
  return [...new Set(views.map((v) => v.buffer as ArrayBuffer))];
}
