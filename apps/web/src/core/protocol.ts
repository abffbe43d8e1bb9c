/**
 * What the core asks a loader for and gets back: node payloads (vpc2) and layer payloads (vpl1), fetched and
 * decoded off the main thread (core/worker.ts), results as transferable typed arrays.
 */
import type { HierarchyPage, LayerInfo, Vec3 } from '../api.ts';
import type { LayerColumn } from '@vantage/codec';

export interface NodeRequest {
  url: string;
  /** Positions come back relative to this point (the node's cube centre), computed in float64 first. */
  centre: Vec3; scale: Vec3; offset: Vec3;
  /** Right shift that brings the dataset's colours to 8 bits (8 for 16-bit colour, else 0). */
  rgbShift: number;
  /** Per 64-bit attribute (e.g. GPS time): the value subtracted before it becomes a Float32. */
  base: Record<string, number>;
  /** Request headers (a share link's token). */
  headers?: Record<string, string>;
}

export interface NodeResult {
  count: number; positions: Float32Array; rgb: Uint8Array; attrs: Record<string, ArrayBufferView>;
  /** Payload bytes as received (after the browser's Content-Encoding decoding). */
  bytes: number;
  error?: string;
}

export interface LayerRequest {
  url: string;
  /** The node's point count: a payload with another count is refused. */
  count: number;
  headers?: Record<string, string>;
}

export interface LayerResult {
  /** The layer's columns for the node; null when the layer does not cover it (HTTP 204). */
  columns: Record<string, LayerColumn> | null;
  bytes: number;
  error?: string;
}

/** One stored point, for picking: the node payload and the layer payloads at the node, read again at `index`. */
export interface PointRequest {
  url: string; index: number; scale: Vec3; offset: Vec3;
  layers: { name: string; url: string }[];
  headers?: Record<string, string>;
}

export interface PointResult {
  /** The stored coordinates: the payload's integers × scale + offset, in float64. */
  position: Vec3;
  /** Every attribute of the point at its stored value, layer attributes as `<layer>.<attribute>`. */
  attributes: Record<string, number>;
  error?: string;
}

/** What the core needs of a loader: room for more node loads, and the two loads. core/decoder-pool.ts is the browser's. */
export interface PayloadLoader {
  /** Another node load would not wait (layer loads are bounded by the load queue). */
  readonly hasRoom: boolean;
  loadNode(req: NodeRequest): Promise<NodeResult>;
  loadLayer(req: LayerRequest): Promise<LayerResult>;
}

/** Where a cloud's hierarchy and payloads come from (api.ts: the tile service over HTTP). */
export interface TileSource {
  /** The hierarchy page rooted at `key` (a few levels; deeper keys listed in `more`). */
  hierarchy(key: string): Promise<HierarchyPage>;
  nodeUrl(key: string): string;
  layerUrl(layer: LayerInfo, key: string): string;
  headers(): Record<string, string>;
}

/** Messages to the worker: a request of either kind with the pool's id. */
export type WorkerRequest = { id: number } & (({ kind: 'node' } & NodeRequest) | ({ kind: 'layer' } & LayerRequest) | ({ kind: 'point' } & PointRequest));
export type WorkerResult = { id: number } & (NodeResult | LayerResult | PointResult);
