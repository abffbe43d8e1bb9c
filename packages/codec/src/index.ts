export { decodeNode, encodeNode, encodeNodePlanes, jsPlaneStore, type NodeColumns, type PlaneStore } from './codec.ts';
export {
  LAYER_MAGIC, LAYER_TYPES, allocLayerColumn, decodeLayerNode, encodeLayerNode, layerTypeOf, noDataFor,
  type LayerColumn, type LayerNodeColumns, type LayerType,
} from './layer.ts';
