/**
 * Linear units of a CRS: what an analysis needs to turn a physical length (a metre of registration error, a
 * square metre of change) into the data's own coordinates. Read from the WKT (the UNIT of the projected CRS
 * and of the vertical CRS of a compound one), else from the GeoTIFF keys (ProjLinearUnits 3076 / 3077,
 * VerticalUnits 4099), else from the EPSG code's definition (epsg-index). Unknown units count as metres, and
 * say so (`known: false`).
 */
import fs from 'node:fs';
import { createRequire } from 'node:module';
import { parseWkt, type CrsInfo } from '@vantage/las';

const require = createRequire(import.meta.url);

export interface LinearUnit {
  /** e.g. "metre", "US survey foot". */
  name: string;
  /** Metres per unit. */
  metres: number;
  /** False when the CRS did not say (then 1 m is assumed). */
  known: boolean;
}

export interface CrsUnits {
  horizontal: LinearUnit;
  vertical: LinearUnit;
}

const METRE: LinearUnit = { name: 'metre', metres: 1, known: true };
const UNKNOWN: LinearUnit = { name: 'metre', metres: 1, known: false };

/** EPSG unit-of-measure codes of GeoTIFF linear-unit keys. */
const EPSG_UNITS: Record<number, LinearUnit> = {
  9001: METRE,
  9002: { name: 'foot', metres: 0.3048, known: true },
  9003: { name: 'US survey foot', metres: 1200 / 3937, known: true },
  9036: { name: 'kilometre', metres: 1000, known: true },
};

type Node = NonNullable<ReturnType<typeof parseWkt>>;
const kids = (n: Node): Node[] => n.args.filter((a): a is Node => typeof a === 'object');

/** The UNIT / LENGTHUNIT of a CRS node: its own, else the one of its coordinate-system axes (WKT2). */
function unitOf(n: Node): LinearUnit | undefined {
  const own = kids(n).find((k) => k.kw === 'UNIT' || k.kw === 'LENGTHUNIT');
  const u = own ?? kids(n).filter((k) => k.kw === 'AXIS').flatMap(kids).find((k) => k.kw === 'LENGTHUNIT');
  if (!u) return undefined;
  const name = String(u.args[0]), metres = Number(u.args[1]);
  return Number.isFinite(metres) && metres > 0 ? { name, metres, known: true } : undefined;
}

const PROJ = /^(PROJCS|PROJCRS|PROJECTEDCRS)$/;
const VERT = /^(VERT_CS|VERTCRS|VERTICALCRS)$/;

function fromWkt(wkt: string): Partial<CrsUnits> {
  const root = parseWkt(wkt);
  if (!root) return {};
  const parts = /^(COMPD_CS|COMPOUNDCRS)$/.test(root.kw) ? kids(root) : [root];
  const h = parts.find((k) => PROJ.test(k.kw));
  const v = parts.find((k) => VERT.test(k.kw));
  return { horizontal: h && unitOf(h), vertical: v && unitOf(v) };
}

function fromGeoKeys(keys: NonNullable<CrsInfo['geoKeys']>): Partial<CrsUnits> {
  const key = (id: number) => keys.find((k) => k.id === id)?.value;
  const size = key(3077);
  const code = key(3076), vcode = key(4099);
  const h = typeof size === 'number' && size > 0 ? { name: typeof code === 'number' ? EPSG_UNITS[code]?.name ?? `unit ${code}` : 'unit', metres: size, known: true }
    : typeof code === 'number' ? EPSG_UNITS[code] : undefined;
  const v = typeof vcode === 'number' ? EPSG_UNITS[vcode] : undefined;
  return { horizontal: h, vertical: v };
}

function fromEpsg(code: number): Partial<CrsUnits> {
  try {
    const rec = JSON.parse(fs.readFileSync(require.resolve(`epsg-index/s/${code}.json`), 'utf8')) as { wkt?: string };
    return rec.wkt ? fromWkt(rec.wkt) : {};
  } catch {
    return {};
  }
}

/**
 * Horizontal and vertical units of a CRS. A vertical unit the CRS does not state is the horizontal one
 * (a projected CRS alone measures heights in its own unit, as LAS writers assume).
 */
export function crsUnits(crs: CrsInfo): CrsUnits {
  let u: Partial<CrsUnits> = crs.wkt ? fromWkt(crs.wkt) : {};
  if (!u.horizontal && crs.geoKeys) {
    const g = fromGeoKeys(crs.geoKeys);
    u = { horizontal: g.horizontal, vertical: u.vertical ?? g.vertical };
  }
  if (!u.horizontal && crs.epsg) u = { horizontal: fromEpsg(crs.epsg).horizontal, vertical: u.vertical };
  if (!u.vertical && crs.verticalEpsg) u.vertical = fromEpsg(crs.verticalEpsg).vertical;
  const horizontal = u.horizontal ?? UNKNOWN;
  return { horizontal, vertical: u.vertical ?? horizontal };
}
