import type { CrsInfo, Vlr } from './types.ts';

interface WktNode { kw: string; args: (string | number | WktNode)[] }

/** Minimal WKT1/WKT2 parser (keyword[args] / keyword(args)); returns undefined when it cannot parse. */
export function parseWkt(text: string): WktNode | undefined {
  const s = text.replace(/\0+$/g, '').trim();
  let i = 0;
  const ws = () => { while (i < s.length && /\s/.test(s[i]!)) i++; };
  const parseNode = (depth: number): WktNode => {
    if (depth > 64) throw new Error('too deep');
    ws();
    const m = /^[A-Za-z_][A-Za-z0-9_]*/.exec(s.slice(i, i + 64));
    if (!m) throw new Error(`keyword expected at ${i}`);
    i += m[0].length;
    ws();
    const open = s[i];
    const nd: WktNode = { kw: m[0].toUpperCase(), args: [] };
    if (open !== '[' && open !== '(') return nd; // bare keyword (e.g. AXIS direction)
    const close = open === '[' ? ']' : ')';
    i++;
    for (;;) {
      ws();
      const c = s[i];
      if (c === undefined) throw new Error('unterminated');
      if (c === close || c === ']' || c === ')') { i++; return nd; }
      if (c === ',') { i++; continue; }
      if (c === '"') {
        let str = '';
        i++;
        for (;;) {
          if (i >= s.length) throw new Error('unterminated string');
          if (s[i] === '"') { if (s[i + 1] === '"') { str += '"'; i += 2; continue; } i++; break; }
          str += s[i++];
        }
        nd.args.push(str);
      } else if (/[-+.0-9]/.test(c)) {
        const mm = /^[-+]?[0-9.]+(?:[eE][-+]?[0-9]+)?/.exec(s.slice(i, i + 64));
        if (!mm) throw new Error('bad number');
        i += mm[0].length;
        nd.args.push(Number(mm[0]));
      } else nd.args.push(parseNode(depth + 1));
    }
  };
  try {
    return parseNode(0);
  } catch {
    return undefined;
  }
}

function authority(n: WktNode): number | undefined {
  for (const a of n.args) {
    if (typeof a === 'object' && (a.kw === 'AUTHORITY' || a.kw === 'ID') && String(a.args[0]).toUpperCase() === 'EPSG') {
      const v = Number(a.args[1]);
      if (Number.isInteger(v) && v > 0) return v;
    }
  }
  return undefined;
}

const CS_KW = /^(PROJCS|GEOGCS|GEOCCS|PROJCRS|PROJECTEDCRS|GEOGCRS|GEOGRAPHICCRS|GEODCRS|GEODETICCRS|BASEGEOGCRS)$/;
const VERT_KW = /^(VERT_CS|VERTCRS|VERTICALCRS)$/;

export type CrsKind = 'geographic' | 'geocentric' | 'projected' | 'unknown';

function kindOfKw(kw: string, n?: WktNode): CrsKind {
  if (/^(GEOGCS|GEOGCRS|GEOGRAPHICCRS)$/.test(kw)) return 'geographic';
  if (kw === 'GEOCCS') return 'geocentric';
  if (/^(GEODCRS|GEODETICCRS)$/.test(kw)) {
    // WKT2 geodetic CRS: ellipsoidal CS = geographic, Cartesian CS = geocentric
    const cs = n?.args.find((a): a is WktNode => typeof a === 'object' && a.kw === 'CS');
    return cs && String(cs.args[0]).toLowerCase() === 'cartesian' ? 'geocentric' : 'geographic';
  }
  if (/^(PROJCS|PROJCRS|PROJECTEDCRS)$/.test(kw)) return 'projected';
  return 'unknown';
}

export function wktInfo(wkt: string): { epsg?: number; verticalEpsg?: number; kind: CrsKind; parsed: boolean } {
  const root = parseWkt(wkt);
  if (!root) {
    // fall back to a regex on the last top-level AUTHORITY
    const m = /(?:AUTHORITY|ID)\s*\[\s*"EPSG"\s*,\s*"?(\d+)"?\s*\]\s*\]\s*$/i.exec(wkt.replace(/\0+$/g, '').trim());
    return { epsg: m ? Number(m[1]) : undefined, kind: 'unknown', parsed: false };
  }
  if (/^(COMPD_CS|COMPOUNDCRS)$/.test(root.kw)) {
    const kids = root.args.filter((a): a is WktNode => typeof a === 'object');
    const h = kids.find((k) => CS_KW.test(k.kw));
    const v = kids.find((k) => VERT_KW.test(k.kw));
    return { epsg: authority(root) ?? (h && authority(h)), verticalEpsg: v && authority(v), kind: h ? kindOfKw(h.kw, h) : 'unknown', parsed: true };
  }
  return { epsg: authority(root), kind: kindOfKw(root.kw, root), parsed: true };
}

/** GeoTIFF GeoKeyDirectory (34735) with its double (34736) and ascii (34737) params. */
export function parseGeoKeys(dir: Uint8Array, doubles?: Uint8Array, ascii?: Uint8Array): { id: number; value: number | number[] | string }[] {
  const n16 = Math.floor(dir.length / 2);
  const dv = new DataView(dir.buffer, dir.byteOffset, n16 * 2);
  const u16 = (k: number) => dv.getUint16(k * 2, true);
  if (n16 < 4) return [];
  const nKeys = Math.min(u16(3), Math.floor((n16 - 4) / 4));
  const dd = doubles ? new DataView(doubles.buffer, doubles.byteOffset, doubles.byteLength) : undefined;
  const asc = ascii ? new TextDecoder('latin1').decode(ascii) : '';
  const out: { id: number; value: number | number[] | string }[] = [];
  for (let k = 0; k < nKeys; k++) {
    const id = u16(4 + 4 * k), loc = u16(5 + 4 * k), count = u16(6 + 4 * k), vo = u16(7 + 4 * k);
    if (id === 0) continue;
    if (loc === 0) out.push({ id, value: vo });
    else if (loc === 34736 && dd) {
      const vals: number[] = [];
      for (let j = 0; j < count && (vo + j) * 8 + 8 <= dd.byteLength; j++) vals.push(dd.getFloat64((vo + j) * 8, true));
      out.push({ id, value: vals.length === 1 ? vals[0]! : vals });
    } else if (loc === 34737) out.push({ id, value: asc.slice(vo, vo + count).replace(/[|\0]+$/, '') });
  }
  return out;
}

const findVlr = (vlrs: Vlr[], user: string, id: number) => vlrs.find((v) => v.userId === user && v.recordId === id && v.data.length > 0);

/** Build CrsInfo from VLRs/EVLRs. Never throws; sets `warning` when the CRS disagrees with the bounds. */
export function crsFromVlrs(vlrs: Vlr[], bounds?: { min: number[]; max: number[] }): CrsInfo {
  try {
    return crsInner(vlrs, bounds);
  } catch (e) {
    return { source: 'none', warning: `could not read CRS: ${(e as Error).message}` };
  }
}

function crsInner(vlrs: Vlr[], bounds?: { min: number[]; max: number[] }): CrsInfo {
  const wktVlr = findVlr(vlrs, 'LASF_Projection', 2112) ?? findVlr(vlrs, 'liblas', 2112);
  const gk = findVlr(vlrs, 'LASF_Projection', 34735);
  let geoKeys: CrsInfo['geoKeys'];
  let geoEpsg: number | undefined, geoVert: number | undefined, geoKind: CrsKind = 'unknown';
  if (gk) {
    geoKeys = parseGeoKeys(gk.data, findVlr(vlrs, 'LASF_Projection', 34736)?.data, findVlr(vlrs, 'LASF_Projection', 34737)?.data);
    const key = (id: number) => { const v = geoKeys!.find((k) => k.id === id)?.value; return typeof v === 'number' && v > 0 && v < 32767 ? v : undefined; };
    const model = geoKeys.find((k) => k.id === 1024)?.value;
    const proj = key(3072), geog = key(2048);
    geoEpsg = proj ?? geog;
    geoVert = key(4096);
    geoKind = model === 1 || proj ? 'projected' : model === 2 || geog ? 'geographic' : model === 3 ? 'geocentric' : 'unknown';
  }
  let info: CrsInfo;
  let kind: CrsKind;
  if (wktVlr) {
    const wkt = new TextDecoder('utf-8').decode(wktVlr.data).replace(/\0+$/g, '').trim();
    const w = wktInfo(wkt);
    info = { source: 'wkt', wkt };
    const epsg = w.epsg ?? geoEpsg;
    if (epsg !== undefined) info.epsg = epsg;
    const v = w.verticalEpsg ?? geoVert;
    if (v !== undefined) info.verticalEpsg = v;
    kind = w.kind !== 'unknown' ? w.kind : geoKind;
    if (!w.parsed) info.warning = 'WKT could not be parsed';
  } else if (gk) {
    info = { source: 'geotiff' };
    if (geoEpsg !== undefined) info.epsg = geoEpsg;
    if (geoVert !== undefined) info.verticalEpsg = geoVert;
    kind = geoKind;
  } else return { source: 'none' };
  if (geoKeys) info.geoKeys = geoKeys;
  const warn = bounds && boundsWarning(kind, bounds, info.epsg);
  if (warn) info.warning = info.warning ? `${info.warning}; ${warn}` : warn;
  return info;
}

function boundsWarning(kind: CrsKind, b: { min: number[]; max: number[] }, epsg?: number): string | undefined {
  const [x0, y0, z0] = b.min as [number, number, number];
  const [x1, y1, z1] = b.max as [number, number, number];
  if (![x0, y0, x1, y1].every(Number.isFinite)) return undefined;
  const tag = epsg ? `EPSG:${epsg}` : 'the CRS';
  if (kind === 'geographic') {
    if (x0 < -180 || x1 > 360 || y0 < -90 || y1 > 90) {
      return `${tag} is geographic but coordinates (x ${x0}..${x1}, y ${y0}..${y1}) are outside ±180/±90: the CRS tag is probably wrong (projected data?)`;
    }
  } else if (kind === 'geocentric') {
    const cx = (x0 + x1) / 2, cy = (y0 + y1) / 2, cz = ((z0 ?? 0) + (z1 ?? 0)) / 2;
    const r = Math.hypot(cx, cy, cz);
    if (r < 6.2e6 || r > 6.5e6) return `${tag} is geocentric (ECEF) but the data centre is ${Math.round(r)} m from the Earth's centre: the CRS tag is probably wrong`;
  }
  return undefined;
}
