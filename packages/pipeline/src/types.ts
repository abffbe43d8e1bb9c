/** Core types of the pipeline engine: packages, stream descriptions, node definitions. */
import type { z } from 'zod';
import type { CrsInfo, DimensionInfo, LasHeader, PointChunk } from '@vantage/las';
import type { KernelOp, KernelResult, KernelTask } from './kernel-ops.ts';

export type { KernelOp, KernelResult, KernelTask } from './kernel-ops.ts';

export type Vec3 = [number, number, number];

/**
 * The data package that travels along a connection: a bounded batch of points as struct of arrays.
 * `seq` orders the packages of one stream (0, 1, 2, …); `start` is the stream index of the first point,
 * so a point's identity (`start + i`) survives any re-packaging.
 */
export interface PointPackage extends PointChunk {
  seq: number;
  start: number;
}

/** What a points stream carries, known before the first package: set by its producer in `open`. */
export interface StreamInfo {
  /** Number of points the stream will carry (an upper bound after filters that drop points). */
  pointCount: number;
  /** Integer grid of X/Y/Z: real = int * scale + offset. */
  scale: Vec3;
  offset: Vec3;
  /** Real-coordinate bounds of the points. */
  min: Vec3;
  max: Vec3;
  /** Every attribute in `attributes` of the packages (X/Y/Z are implicit). */
  dimensions: DimensionInfo[];
  pointFormat: number;
  crs: CrsInfo;
  /** The source file's header, when the stream comes from one file (writers copy its VLRs, dates, …). */
  header?: LasHeader;
  /**
   * Results of the stream besides its points (e.g. change regions as GeoJSON, see products.ts): filters that
   * spread their input's info pass them on, writers store them beside the points.
   */
  products?: SideProduct[];
  /** Where the points come from; a dataset source lets writers.attributes store layers against it. */
  source: { kind: 'file'; path: string } | { kind: 'dataset'; id: string; version: string } | { kind: 'derived'; from: string };
  /**
   * Attributes the source already had whose values a node of the plan computed anew (a classifier rewrites
   * `classification`): writers.attributes stores them with the new ones, since they are results too. The
   * engine fills it after a filter opens (its input's, plus the filter's `produces` that its input carried)
   * unless the filter set it itself (one that produces an attribute only for some options).
   */
  rewritten?: string[];
}

/** A result a filter makes besides the points of its output stream (see StreamInfo.products). */
export interface SideProduct {
  /** Name in a layer folder, without extension (e.g. "regions"). */
  name: string;
  /** File extension with its dot (e.g. ".geojson"). */
  extension: string;
  mediaType: string;
  /** Resolves before the producer emits its last package; rejects when the producer fails. */
  content: Promise<string | Uint8Array>;
}

/** Data types a connection can carry; an output may only feed an input of the same type. */
export type PortType = 'points';

export interface KernelRunner {
  /** Runs a task (an operation of kernel-ops.ts) on a worker thread of the pool, within this node's share of workers. */
  run<O extends KernelOp>(task: KernelTask<O>): Promise<KernelResult<O>>;
  /** Workers currently assigned to this node. */
  readonly workers: number;
  /** Most workers this node can ever get (size tasks in flight by it). */
  readonly maxWorkers: number;
}

export interface NodeIO {
  /** Stream infos of the connected inputs (by port name). */
  readonly inputs: Record<string, StreamInfo>;
  /** Pull packages from an input port; ends when the producer is done. Waits while the run is paused. */
  input(port?: string): AsyncIterable<PointPackage>;
  /** Send a package on; resolves once every consumer's queue took it (backpressure). */
  emit(pkg: PointPackage, port?: string): Promise<void>;
  /** Kernel workers, shared with other nodes through the resource manager. */
  readonly kernels: KernelRunner;
  /** Largest package (points) this run allows. */
  readonly maxPackagePoints: number;
  /** Memory this node may hold for buffering (bytes). Beyond it, nodes spill to `tmpDir`. */
  readonly memoryBudget: number;
  /** A private scratch folder for this node (removed after the run). */
  readonly tmpDir: string;
  /** The run: its id and the plan as it runs (options after defaults and settings), for provenance records. */
  readonly run: { id: string; plan: unknown };
  readonly signal: AbortSignal;
  /** Resolves at once, or when the run is resumed; throws when it is stopped. Call it in long loops. */
  checkpoint(): Promise<void>;
  /** Report what the node does now (phase) and how far it got (0..1). */
  report(phase: string, fraction?: number): void;
  /** Results this node contributes to the job (files written, layers stored, statistics). */
  result(values: Record<string, unknown>): void;
}

/** What a node instance does. `open` sees its input streams and returns its output streams. */
export interface NodeInstance {
  open(inputs: Record<string, StreamInfo>): Promise<Record<string, StreamInfo>> | Record<string, StreamInfo>;
  run(io: NodeIO): Promise<void>;
  /** Writers: make the output visible. Called only after every node of the run finished successfully. */
  commit?(): Promise<void>;
  /** Drop whatever the node left (temporary files); called when the run fails or is stopped. */
  abort?(): Promise<void>;
}

export type NodeKind = 'reader' | 'filter' | 'writer';

/** A self-describing node type (PDAL-stage style); registering it makes it usable from JSON, CLI and HTTP. */
/** How a node uses a store (`NodeDefinition.store`). */
export interface StoreUse<K extends string = string> {
  option: K;
  access: 'view' | 'edit';
  datasetOption?: K;
}

export interface NodeDefinition<S extends z.ZodType = z.ZodType> {
  /** Type name used in plans, e.g. "filters.outliers". */
  type: string;
  kind: NodeKind;
  description: string;
  /** Options schema with defaults; each field should carry a `.describe()`. */
  options: S;
  inputs: Record<string, PortType>;
  outputs: Record<string, PortType>;
  /** Attributes the node reads from its input (X, Y, Z are always present). */
  requires: string[];
  /** Attributes the node adds to (or rewrites in) its output. */
  produces: string[];
  /**
   * Readers: the points a node with these options will read, known without running it (a LAS header, the
   * nodes a dataset selection covers): what a server weighs to answer an execution at once or as a job.
   * Without it, `NodeRegistry.estimatePoints` opens the node and sums its output streams' counts.
   */
  estimatePoints?(options: z.output<S>): Promise<number> | number;
  /**
   * Nodes that read or write datasets of a store. `option` names the store folder: a server sets it to its
   * own store, so a plan cannot reach another. `access` is the right the node needs: on the dataset its
   * `datasetOption` names, or, for an `edit` node without one, on the dataset its input derives from (a
   * layer writer stores into the dataset its input was read from: traced back through `derivesFrom`), or
   * on every dataset the plan reads where the plan does not tell. See `NodeRegistry.bindStore`.
   */
  store?: StoreUse<keyof z.output<S> & string>;
  /**
   * The input whose points (and so whose source dataset) a node's outputs carry on, for a node of several
   * inputs (filters.m3c2: "before", the points it measures; "after" is only compared with). A node of one
   * input derives from it. What `NodeRegistry.bindStore` follows back from a layer writer to its dataset.
   */
  derivesFrom?: string;
  /**
   * The node type a node of this type becomes when a plan's settings name options that only that type has:
   * a plan written for files runs on stored datasets (`readers.las` ↔ `readers.dataset`, `writers.las` ↔
   * `writers.attributes`). See `applySettings`.
   */
  twin?: string;
  /** Outputs that a reader or plan can describe to OGC clients (e.g. a written file path). */
  create(options: z.output<S>, ctx: { nodeId: string }): NodeInstance;
}
