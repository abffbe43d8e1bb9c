export * from './ids.ts';
export * from './catalog.ts';
export * from './files.ts';
export * from './quadtree.ts';
export * from './layers.ts';
// The layer payload format lives in @vantage/codec; re-exported for the store's users.
export {
  LAYER_MAGIC, LAYER_TYPES, allocLayerColumn, decodeLayerNode, encodeLayerNode, layerTypeOf, noDataFor, type LayerColumn, type LayerType,
} from '@vantage/codec';
export * from './units.ts';
export * from './crs-override.ts';
