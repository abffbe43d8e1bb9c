export { DatasetExport, exportFileName, exportMediaType, type ExportOptions, type ExportResult } from './export.ts';
export { FilterError, MAX_POLYGON_VERTICES, PointSelector, parseBbox, parseClasses, parsePolygon, type Box3, type ExportFilter } from './filter.ts';
export { exportSchema, outputPointFormat, type ColumnSource, type ExportFormat, type ExportSchema } from './schema.ts';
export { LazCompressPool } from './laz-pool.ts';
