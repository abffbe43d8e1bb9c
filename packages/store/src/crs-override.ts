/**
 * A CRS given by the user instead of the one in the files (an upload's `crs`, `vantage ingest --crs`):
 * `EPSG:<code>` (the code's WKT from epsg-index) or an OGC WKT. Checked before anything is read, so a
 * wrong value is refused with what is wrong, never found out halfway through an ingest.
 */
import fs from 'node:fs';
import { createRequire } from 'node:module';
import { parseWkt, wktInfo } from '@vantage/las';
import { projDefinition } from './quadtree.ts';

const require = createRequire(import.meta.url);

export interface CrsOverride {
  wkt?: string;
  epsg?: number;
  /** Always 'override': the dataset's CRS did not come from its files. */
  source: 'override';
}

/** Error of a CRS override that cannot be used; `field` names the option. */
export class CrsOverrideError extends Error {
  constructor(readonly field: string, problem: string) {
    super(`${field}: ${problem}`);
    this.name = 'CrsOverrideError';
  }
}

const EPSG_RE = /^\s*EPSG\s*:\s*(\d{1,6})\s*$/i;
const MAX_WKT = 64 * 1024;

/** The epsg-index record of a code, or undefined when the code is unknown. */
function epsgRecord(code: number): { wkt?: string; name?: string; kind?: string } | undefined {
  try {
    return JSON.parse(fs.readFileSync(require.resolve(`epsg-index/s/${code}.json`), 'utf8')) as { wkt?: string; name?: string; kind?: string };
  } catch {
    return undefined;
  }
}

/**
 * Parses a CRS override. Throws CrsOverrideError (naming `field`) for anything else than a known EPSG code of
 * a horizontal CRS, or a WKT of a projected / geographic CRS that proj4 can place on the globe.
 */
export function resolveCrsOverride(text: string, field = 'crs'): CrsOverride {
  const s = text.trim();
  if (!s) throw new CrsOverrideError(field, 'is empty: give an EPSG code (e.g. EPSG:25832) or a WKT');
  const m = EPSG_RE.exec(s);
  if (m) {
    const code = Number(m[1]);
    const rec = epsgRecord(code);
    if (!rec?.wkt) throw new CrsOverrideError(field, `EPSG:${code} is not a known EPSG code`);
    if (rec.kind && !/PROJCRS|GEOGCRS|GEOGRAPHIC|PROJECTED|COMPOUND/i.test(rec.kind)) {
      throw new CrsOverrideError(field, `EPSG:${code} (${rec.name ?? 'unnamed'}) is a ${rec.kind.replace(/^CRS-/, '').toLowerCase()}, not a projected or geographic CRS`);
    }
    return { source: 'override', epsg: code, wkt: rec.wkt };
  }
  if (/^\d+$/.test(s)) throw new CrsOverrideError(field, `"${s}" is a bare number: write EPSG:${s}`);
  if (s.length > MAX_WKT) throw new CrsOverrideError(field, `the WKT is ${s.length} characters, more than ${MAX_WKT}`);
  if (!/[[(]/.test(s) || !parseWkt(s)) throw new CrsOverrideError(field, 'is neither EPSG:<code> nor a WKT that can be parsed');
  const info = wktInfo(s);
  if (info.kind !== 'projected' && info.kind !== 'geographic') {
    throw new CrsOverrideError(field, `the WKT describes ${info.kind === 'geocentric' ? 'a geocentric CRS' : 'no projected or geographic CRS'}; give a projected or geographic one`);
  }
  const out: CrsOverride = { source: 'override', wkt: s, ...(info.epsg ? { epsg: info.epsg } : {}) };
  if (!projDefinition({ wkt: s })) throw new CrsOverrideError(field, 'proj4 cannot use this WKT (its projection is not supported): give an EPSG code instead');
  return out;
}

/** A short name of a dataset's CRS for lists: "EPSG:25832", else the WKT's own name, else null. */
export function crsShortName(crs: { epsg?: number; wkt?: string }): string | null {
  if (crs.epsg) return `EPSG:${crs.epsg}`;
  const root = crs.wkt ? parseWkt(crs.wkt) : undefined;
  const name = root?.args[0];
  return typeof name === 'string' && name.trim() ? name.trim().slice(0, 120) : null;
}
