/**
 * What an exported file holds: the dataset's point format (its standard attributes), then as extra bytes
 * every other attribute the dataset stores and every attribute of every layer, named `<layer>.<attribute>`.
 *
 * Extra-bytes names have 32 bytes (LAS 1.4 R15): longer names are cut, and a name already taken gets "~2",
 * "~3", … at its end, so every column stays addressable; characters outside printable ASCII become "_". The
 * descriptor keeps the column's type, its no-data value (layers: points without a result) and the
 * scale/offset of scaled extra bytes, so readers see the stored values as they are.
 */
import { extraBytesDataType, standardDimensions, type ExtraByteDescriptor } from '@vantage/las';
import type { CrsInfo } from '@vantage/las/types';
import type { DatasetMeta, LayerMeta, LayerType } from '@vantage/store';

export type ExportFormat = 'las' | 'laz' | 'copc';

/** Where the values of one extra-bytes column come from. */
export type ColumnSource =
  | { from: 'dataset'; name: string }
  | { from: 'layer'; layer: string; attribute: string; type: LayerType; noData: number };

export interface ExportSchema {
  pointFormat: number;
  /** Standard attributes of `pointFormat` (taken from the dataset's columns of the same names). */
  standard: string[];
  extraBytes: ExtraByteDescriptor[];
  /** Per extra-bytes descriptor, in order: its values' source. */
  sources: ColumnSource[];
  crs: CrsInfo | undefined;
  /** Global encoding bits: 1 when the GPS times are adjusted standard GPS time. */
  globalEncoding: number;
}

/** Seconds in a GPS week: GPS week time never reaches it. */
const GPS_WEEK_SECONDS = 604_800;

/**
 * Whether the dataset's GPS times are adjusted standard GPS time (global encoding bit 0). The store keeps
 * the times but not the source header's flag, so it is told from their range: week time lies in
 * [0, 604800), adjusted standard time of any survey after September 2011 is above it or negative.
 */
export function adjustedGpsTime(meta: DatasetMeta): boolean {
  const g = meta.dimensions.find((d) => d.name === 'gpsTime');
  return !!g && ((g.max ?? 0) >= GPS_WEEK_SECONDS || (g.min ?? 0) < 0);
}

/**
 * The point format written. LAZ has no compressor for the waveform formats (4, 5, 9, 10): they are written
 * as their formats without the wave packet (1, 3, 6, 8), the wave packet fields becoming extra bytes.
 * COPC allows PDRF 6, 7 and 8 only: the legacy formats become the 1.4 format with the same colour fields
 * (0, 1 → 6; 2, 3 → 7), each stored value written as it is (a legacy scan angle keeps its whole degrees).
 */
export function outputPointFormat(pdrf: number, format: ExportFormat): number {
  if (format === 'las') return pdrf;
  if (format === 'copc') return ({ 0: 6, 1: 6, 2: 7, 3: 7, 4: 6, 5: 7, 9: 6, 10: 8 } as Record<number, number>)[pdrf] ?? pdrf;
  return ({ 4: 1, 5: 3, 9: 6, 10: 8 } as Record<number, number>)[pdrf] ?? pdrf;
}

const NAME_BYTES = 32;

/** Unique names of at most 32 bytes. */
class Names {
  private readonly used = new Set<string>();

  take(wanted: string): string {
    const clean = wanted.replace(/[^\x20-\x7e]/g, '_');
    let name = clean.slice(0, NAME_BYTES);
    for (let k = 2; this.used.has(name); k++) {
      const tail = `~${k}`;
      name = clean.slice(0, NAME_BYTES - tail.length) + tail;
    }
    this.used.add(name);
    return name;
  }
}

export function exportSchema(meta: DatasetMeta, layers: LayerMeta[], format: ExportFormat): ExportSchema {
  const pointFormat = outputPointFormat(meta.pointFormat, format);
  const standard = standardDimensions(pointFormat).map((d) => d.name);
  const std = new Set(['X', 'Y', 'Z', ...standard]);
  const names = new Names();
  const extraBytes: ExtraByteDescriptor[] = [];
  const sources: ColumnSource[] = [];
  for (const d of meta.dimensions) {
    if (std.has(d.name)) continue;
    extraBytes.push({
      name: names.take(d.name), dataType: extraBytesDataType(d.type), description: (d.description ?? '').slice(0, NAME_BYTES),
      ...(d.scale !== undefined ? { scale: d.scale } : {}), ...(d.offset !== undefined ? { offset: d.offset } : {}),
      ...(d.noData !== undefined ? { noData: d.noData } : {}),
    });
    sources.push({ from: 'dataset', name: d.name });
  }
  for (const l of layers) {
    for (const a of l.attributes) {
      const noData = a.noData === 'NaN' ? NaN : a.noData;
      extraBytes.push({
        name: names.take(`${l.name}.${a.name}`), dataType: extraBytesDataType(a.type),
        description: (a.description ?? `layer ${l.name}`).slice(0, NAME_BYTES), noData,
      });
      sources.push({ from: 'layer', layer: l.name, attribute: a.name, type: a.type, noData });
    }
  }
  const c = meta.crs;
  const crs: CrsInfo | undefined = c.wkt || c.epsg ? { wkt: c.wkt, epsg: c.epsg, source: c.wkt ? 'wkt' : 'geotiff' } : undefined;
  return { pointFormat, standard, extraBytes, sources, crs, globalEncoding: adjustedGpsTime(meta) ? 1 : 0 };
}
