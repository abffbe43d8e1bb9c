/**
 * What a picked file is, read in the browser before it is uploaded: the LAS header and VLRs (and EVLRs) by
 * @vantage/las's own parser, which reads through any `read(buffer, offset, length, position)`: here slices
 * of the File, so only the header, the VLRs and the EVLRs are read, never the points. Its CRS is the one
 * the ingest would find (crsFromVlrs, the same code).
 */
import { parseHeader, type LasHeader } from '@vantage/las/header';

export interface FileInfo {
  header: LasHeader;
  /** "LAS 1.4, format 6, LAZ" */
  kind: string;
  /** The file's CRS in words ("EPSG:25832 (WKT)"), or null when it has none. */
  crs: string | null;
  epsg: number | null;
  wkt: string | null;
  warnings: string[];
}

/** The FileHandle subset parseHeader uses, over a File. */
function fileReader(file: File) {
  return {
    async read(buf: Uint8Array, offset: number, length: number, position: number): Promise<{ bytesRead: number }> {
      const part = new Uint8Array(await file.slice(position, position + length).arrayBuffer());
      buf.set(part, offset);
      return { bytesRead: part.length };
    },
  };
}

/** Throws the parser's error ("x.laz: signature: expected \"LASF\" …") for a file that is not LAS/LAZ. */
export async function readFileInfo(file: File): Promise<FileInfo> {
  const header = await parseHeader(fileReader(file) as unknown as Parameters<typeof parseHeader>[0], file.name, file.size);
  const c = header.crs;
  const src = c.source === 'wkt' ? 'WKT' : c.source === 'geotiff' ? 'GeoTIFF keys' : '';
  const crs = c.source === 'none' ? null : c.epsg ? `EPSG:${c.epsg} (${src})` : `${src} without an EPSG code`;
  return {
    header,
    kind: `${header.copc ? 'COPC' : header.compressed ? 'LAZ' : 'LAS'} ${header.versionMajor}.${header.versionMinor}, point format ${header.pointFormat}`,
    crs, epsg: c.epsg ?? null, wkt: c.wkt ?? null,
    warnings: [...header.warnings, ...(c.warning ? [c.warning] : [])],
  };
}

/** "25832", "EPSG:25832", "epsg 25832" → "EPSG:25832"; null for anything else. */
export function normaliseEpsg(s: string): string | null {
  const m = /^\s*(?:epsg\s*[: ]\s*)?(\d{4,6})\s*$/i.exec(s);
  return m ? `EPSG:${Number(m[1])}` : null;
}
