/** The tasks of an ingest that run in worker threads (dispatch.ts), and what they hand back. */
import type { NodeRecord } from '@vantage/store';
import type { DistributeResult, DistributeTask } from './distribute.ts';
import type { DatasetLayout } from './layout.ts';

/** A node's metadata (without its place in nodes.bin, which the writer assigns) and its compressed payload. */
export type EncodedNode = Omit<NodeRecord, 'byteOffset' | 'byteSize'> & { payload: Uint8Array };

export interface ChunkResult {
  key: string;
  nodes: EncodedNode[];
  /** File with the records still held by the subtree's root, handed to the upper levels. */
  rootPath: string;
  rootCount: number;
  rootChildMask: number;
  ranges: Record<string, [number, number]>;
}

export interface ChunkTask {
  kind: 'chunk';
  key: string;
  /** The chunk's records, in these files one after the other. */
  files: { path: string; count: number }[];
  count: number;
  /** Where the root's remaining records go. */
  rootPath: string;
  layout: DatasetLayout;
}

/**
 * One step of the upper levels: the points still held by sibling subtree roots, to be subsampled
 * into their parent. Children at `key + digit`; with no children the node is the dataset root.
 */
export interface MergeTask {
  kind: 'merge';
  key: string;
  /** Root record files of the children (or of the final root itself). */
  inputs: { path: string; count: number }[];
  rootPath: string;
  children: { key: string; childMask: number }[];
  /** Child mask of `key` itself when it has no children in this task (the final root). */
  childMask?: number;
  layout: DatasetLayout;
}

export type BuildTask = DistributeTask | ChunkTask | MergeTask;
export type TaskResult<T extends BuildTask> = T extends DistributeTask ? DistributeResult : ChunkResult;
