export { createTileRouter, apiErrorHandler, tileRoutes, type TileRouter, type TileRouterOptions } from './router.ts';
export { TileContext, type TileAccess } from './context.ts';
export { datasetDetail, datasetSummary, layerSummary, versionOf, nodeContentType, LAYER_CONTENT_TYPE, type ApiNode } from './documents.ts';
export { NODE_KEY_RE } from './schemas.ts';
export { CSP, SECURITY_HEADERS, chooseCoding, etagMatches, setSecurityHeaders, type Coding } from './http.ts';
export { lonLatBoxToDataset } from './geo.ts';
