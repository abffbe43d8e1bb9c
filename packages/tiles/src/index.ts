export {
  createTileRouter, apiErrorHandler, TILE_API_DOC, datasetDetail, datasetSummary, layerSummary, versionOf,
  NODE_KEY_RE, nodeContentType, LAYER_CONTENT_TYPE,
  type ApiNode, type TileRouter, type TileRouterOptions,
} from './router.ts';
export { ApiError, CSP, SECURITY_HEADERS, chooseCoding, etagMatches, sendError, setSecurityHeaders, type Coding, type ErrorCode } from './http.ts';
export { lonLatBoxToDataset } from './geo.ts';
