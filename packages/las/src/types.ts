/** Core point-cloud types shared by every package: struct of arrays, never one object per point. */
import type { Vlr as WrittenVlr } from '@vantage/laz-encode/vlr';

export type ScalarType = 'u8' | 'i8' | 'u16' | 'i16' | 'u32' | 'i32' | 'u64' | 'i64' | 'f32' | 'f64';

export type TypedArray =
  | Uint8Array
  | Int8Array
  | Uint16Array
  | Int16Array
  | Uint32Array
  | Int32Array
  | BigUint64Array
  | BigInt64Array
  | Float32Array
  | Float64Array;

export const SCALAR_SIZE: Record<ScalarType, number> = {
  u8: 1, i8: 1, u16: 2, i16: 2, u32: 4, i32: 4, u64: 8, i64: 8, f32: 4, f64: 8,
};

export function allocArray(type: ScalarType, n: number): TypedArray {
  switch (type) {
    case 'u8': return new Uint8Array(n);
    case 'i8': return new Int8Array(n);
    case 'u16': return new Uint16Array(n);
    case 'i16': return new Int16Array(n);
    case 'u32': return new Uint32Array(n);
    case 'i32': return new Int32Array(n);
    case 'u64': return new BigUint64Array(n);
    case 'i64': return new BigInt64Array(n);
    case 'f32': return new Float32Array(n);
    case 'f64': return new Float64Array(n);
  }
}

/**
 * One per-point attribute. Standard LAS dimensions use the names below;
 * extra bytes keep the name from their descriptor (sanitised to be unique).
 * Integer extra bytes with scale/offset keep their raw integer values here;
 * `scale`/`offset` tell how to turn them into real values.
 */
export interface DimensionInfo {
  name: string;
  type: ScalarType;
  description?: string;
  scale?: number;
  offset?: number;
  noData?: number;
  /** True for extra-bytes dimensions. */
  extra?: boolean;
}

/**
 * Standard dimension names (present depending on point data record format):
 * intensity u16, returnNumber u8, numberOfReturns u8, scanDirectionFlag u8, edgeOfFlightLine u8,
 * classification u8 (full class value; for PDRF 0-5 the low 5 bits),
 * synthetic u8, keyPoint u8, withheld u8, overlap u8 (PDRF 6+ flag; PDRF 0-5: 0),
 * scannerChannel u8 (PDRF 6+), scanAngle i16 (PDRF 6+: 0.006° units; PDRF 0-5: the signed rank in whole degrees),
 * userData u8, pointSourceId u16, gpsTime f64, red/green/blue u16, nir u16,
 * wavePacketIndex u8, waveformOffset u64, waveformSize u32, returnPointLocation f32, xt/yt/zt f32.
 */
export const STANDARD_DIMENSIONS = [
  'intensity', 'returnNumber', 'numberOfReturns', 'scanDirectionFlag', 'edgeOfFlightLine',
  'classification', 'synthetic', 'keyPoint', 'withheld', 'overlap', 'scannerChannel', 'scanAngle',
  'userData', 'pointSourceId', 'gpsTime', 'red', 'green', 'blue', 'nir',
  'wavePacketIndex', 'waveformOffset', 'waveformSize', 'returnPointLocation', 'xt', 'yt', 'zt',
] as const;

/**
 * A batch of points. X/Y/Z are the integer coordinates of the LAS grid:
 * real = int * scale + offset, so positions stay exact.
 */
export interface PointChunk {
  count: number;
  X: Int32Array;
  Y: Int32Array;
  Z: Int32Array;
  /** name → array of length `count`. */
  attributes: Record<string, TypedArray>;
}

export interface Vec3 { x: number; y: number; z: number }
export interface Bounds3 { min: [number, number, number]; max: [number, number, number] }

export interface CrsInfo {
  /** OGC WKT (from the WKT VLR, or built from a GeoTIFF EPSG code when known). */
  wkt?: string;
  /** EPSG code when one is known (from GeoTIFF keys or an AUTHORITY in the WKT). */
  epsg?: number;
  /** Where the CRS came from. */
  source: 'wkt' | 'geotiff' | 'none';
  /** Vertical EPSG code if present. */
  verticalEpsg?: number;
  /** Set when the CRS looks wrong for the data (e.g. a geographic CRS with projected-looking coordinates). */
  warning?: string;
  /** Raw GeoTIFF keys when the file has a GeoKeyDirectory VLR (34735); values resolved from 34736/34737. */
  geoKeys?: { id: number; value: number | number[] | string }[];
}

/** A VLR or EVLR: the fields of @vantage/laz-encode's record, and where a read one lay in its file. */
export interface Vlr extends WrittenVlr {
  /** Byte offset of the record's payload in the file it was read from (reader only). */
  dataOffset?: number;
  /** Payload length in the file; `data` is left empty for EVLRs larger than 64 MiB (e.g. waveform data). */
  dataLength?: number;
}
