/**
 * Where an ingest task runs: `runTask` runs one in this thread (a worker's, or the main thread when the
 * ingest has no pool), `startWorkers` starts the threads that run them (worker.ts).
 */
import { KernelNotBuiltError } from '@vantage/wasm-kernels';
import { WorkerPool } from '@vantage/workers';
import { mergeRoots, processChunk, type ChunkBuilder } from './chunk.ts';
import { distributePart } from './distribute.ts';
import type { DatasetLayout } from './layout.ts';
import type { BuildTask, TaskResult } from './tasks.ts';
import { TsChunk } from './ts-chunk.ts';
import { WasmChunk, lodKernel } from './wasm-chunk.ts';

let warned = false;
/** Without a built lod.wasm the TypeScript builder builds the same nodes, only slower. */
function noKernel(e: unknown): undefined {
  if (!(e instanceof KernelNotBuiltError)) throw e;
  if (!warned) console.warn(`vantage: ${e.message.replace(/\.$/, "")}; building nodes in TypeScript meanwhile (slower).`);
  warned = true;
  return undefined;
}

/** The octree and the node columns are built in lod.wasm (VANTAGE_JS_CHUNK=1: in TypeScript, for comparisons). */
async function chunkBuilder(layout: DatasetLayout): Promise<ChunkBuilder> {
  const kernel = process.env.VANTAGE_JS_CHUNK ? undefined : await lodKernel().catch(noKernel);
  return kernel ? new WasmChunk(kernel, layout) : new TsChunk(layout);
}

export async function runTask<T extends BuildTask>(task: T): Promise<TaskResult<T>> {
  const t: BuildTask = task;
  if (t.kind === 'distribute') return (await distributePart(t)) as TaskResult<T>;
  const builder = await chunkBuilder(t.layout);
  try {
    return (t.kind === 'chunk' ? processChunk(t, builder) : mergeRoots(t, builder)) as TaskResult<T>;
  } finally {
    builder.dispose();
  }
}

/**
 * The ingest's worker threads (worker.ts). With every core busy, V8's background optimising compiler gets
 * no CPU, and the loops run unoptimised for most of an ingest: the same build took 7.9–8.8 s with it and
 * 5.4–6.8 s without (2 cores, alternating runs), so the workers start with it off. Not the parent's
 * `--import tsx` and the like: the entry brings its own loader if it needs one, and running the parent's
 * loader hooks for a bundle cost 0.3 s per worker start.
 */
export function startWorkers(size: number): WorkerPool<BuildTask, unknown> {
  return new WorkerPool<BuildTask, unknown>({
    source: new URL('./worker.ts', import.meta.url), size, v8Flags: ['--no-concurrent-recompilation'], worker: { execArgv: [] },
  });
}
