export { DatasetExport, exportFileName, exportMediaType, type ExportOptions, type ExportResult } from './export.ts';
export { FilterError, MAX_POLYGON_VERTICES, MAX_RANGES, PointSelector, parseBbox, parseClasses, parsePolygon, parseRanges, type AttributeRange, type Box3, type ExportFilter, type RangeColumn } from './filter.ts';
export { exportSchema, outputPointFormat, type ColumnSource, type ExportFormat, type ExportSchema } from './schema.ts';
export { LazCompressPool } from './laz-pool.ts';
export { CopcError, copcCube, copcKey, writeCopc, type CopcKey } from './copc.ts';
export { Tiles3dExport, type TileJson, type TilesetJson } from './tiles3d/tileset.ts';
export { tileFrame, geodeticToEcef, type TileFrame } from './tiles3d/frame.ts';
export { checkStructuralMetadata, checkTileset, TilesetSchema } from './tiles3d/schema.ts';
