export * from './types.ts';
export { LasError, lasWarning } from './errors.ts';
export { ASPRS_CLASS_NAMES } from './classes.ts';
export {
  PDRF_SIZE, pointFormatSize, standardDimensions, dimensionsFor, parseExtraBytes, serializeExtraBytes,
  extraByteSize, extraByteType, extraBytesDataType, hasGpsTime, hasRgb, hasNir, hasWavePacket, type ExtraByteDescriptor,
} from './formats.ts';
export { decodeRecords, encodeRecords, recordFields, type RecordField, type RecordLayout } from './records.ts';
export { readHeader } from './read-header.ts';
export { boundsUsable, type LasHeader, type LaszipInfo, type LaszipItem } from './header.ts';
export { crsFromVlrs, parseWkt, wktInfo, parseGeoKeys } from './crs.ts';
export { openPointFile, boundsWarnings, gridToReal, type PointFileReader, type ReadOptions, type OpenOptions } from './reader.ts';
export { createPointWriter, RecordStats, type PointWriter, type WriterOptions } from './writer.ts';
// For writers of other layouts on the same header and VLR rules (@vantage/export's COPC writer).
export { buildHeader, prepareFile, vlrBytes, type FileLayout, type PreparedFile } from './writer.ts';
export { createPointStream, type PointStream } from './stream.ts';
export { getLazPerf, type LazChunk } from './laz.ts';
