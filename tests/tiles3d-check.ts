/**
 * Checks of a 3D Tiles folder that the real-data test (export-3dtiles-real.test.ts) and `npm run bench:export`
 * share: Khronos' gltf-validator over GLB tiles (all, or an evenly spread sample), and tileset.json through
 * the project's 3D Tiles 1.1 schema check (@vantage/export checkTileset) with every content URI present.
 */
import fs from 'node:fs';
import path from 'node:path';
// @ts-expect-error: gltf-validator ships no types
import validator from 'gltf-validator';
import { checkTileset, type TileJson } from '@vantage/export';

export interface GlbCheck {
  files: number;
  errors: number;
  warnings: number;
  /** Error codes and how many tiles had each (e.g. MESH_PRIMITIVE_ACCESSOR_UNALIGNED). */
  codes: Record<string, number>;
  /** The first error messages, with their file: enough to see what is wrong. */
  first: string[];
}

/** Every file under `dir` ending in `ext`, sorted (relative paths). */
export function filesUnder(dir: string, ext: string): string[] {
  const out: string[] = [];
  const walk = (d: string): void => {
    for (const e of fs.readdirSync(d, { withFileTypes: true })) {
      const p = path.join(d, e.name);
      if (e.isDirectory()) walk(p);
      else if (e.name.endsWith(ext)) out.push(path.relative(dir, p));
    }
  };
  walk(dir);
  return out.sort();
}

/** Total bytes of every file under `dir`. */
export function folderBytes(dir: string): number {
  let n = 0;
  const walk = (d: string): void => {
    for (const e of fs.readdirSync(d, { withFileTypes: true })) {
      const p = path.join(d, e.name);
      if (e.isDirectory()) walk(p);
      else n += fs.statSync(p).size;
    }
  };
  walk(dir);
  return n;
}

/** `n` items spread evenly over `all` (the first and the last included); all of them when n ≥ their count. */
export function spread<T>(all: T[], n: number): T[] {
  if (n >= all.length) return all;
  if (n <= 1) return all.slice(0, n);
  return Array.from({ length: n }, (_, i) => all[Math.round((i * (all.length - 1)) / (n - 1))]!);
}

/** gltf-validator over the given GLB files (absolute paths). */
export async function validateGlbs(files: string[]): Promise<GlbCheck> {
  const r: GlbCheck = { files: files.length, errors: 0, warnings: 0, codes: {}, first: [] };
  for (const f of files) {
    const rep = await validator.validateBytes(new Uint8Array(fs.readFileSync(f)), { maxIssues: 50 });
    r.errors += rep.issues.numErrors;
    r.warnings += rep.issues.numWarnings;
    const seen = new Set<string>();
    for (const m of rep.issues.messages as { code: string; message: string; severity: number; pointer?: string }[]) {
      if (m.severity !== 0) continue;
      if (!seen.has(m.code)) r.codes[m.code] = (r.codes[m.code] ?? 0) + 1;
      seen.add(m.code);
      if (r.first.length < 5) r.first.push(`${path.basename(f)}: ${m.code} at ${m.pointer ?? '?'}: ${m.message}`);
    }
  }
  return r;
}

/** A tileset's content URIs (every tile, depth first). */
export function contentUris(t: TileJson, out: string[] = []): string[] {
  if (t.content) out.push(t.content.uri);
  for (const c of t.children ?? []) contentUris(c, out);
  return out;
}

/** tileset.json of `dir` against the schema, and its content URIs against the folder: the problems found. */
export function tilesetProblems(dir: string): { problems: string[]; uris: string[] } {
  const json = JSON.parse(fs.readFileSync(path.join(dir, 'tileset.json'), 'utf8'));
  const problems = checkTileset(json);
  const uris = problems.length ? [] : contentUris(json.root);
  for (const u of uris) if (!fs.existsSync(path.join(dir, u))) problems.push(`content ${u}: no such file`);
  return { problems, uris };
}

/**
 * Points in a tile file, from its headers alone: a .pnts feature table's POINTS_LENGTH (3D Tiles 1.0), or the
 * POSITION accessor counts of a .glb's JSON chunk.
 */
export function tilePoints(file: string): number {
  const { magic, json: j } = tileJson(file);
  if (magic === 'pnts') return j.POINTS_LENGTH as number;
  let n = 0;
  for (const m of j.meshes ?? []) for (const p of m.primitives) n += j.accessors[p.attributes.POSITION].count as number;
  return n;
}

/** What a tile carries per point: a .glb's vertex attributes (and its extensions), a .pnts' feature and batch table properties. */
export function tileAttributes(file: string): string[] {
  const { magic, json: j, batch } = tileJson(file);
  if (magic === 'pnts') return [...Object.keys(j).filter((k) => !/^(POINTS_LENGTH|RTC_CENTER|QUANTIZED_VOLUME_\w+|extensions|extras)$/.test(k)), ...Object.keys(batch ?? {})];
  const attrs = Object.keys(j.meshes?.[0]?.primitives?.[0]?.attributes ?? {});
  return [...attrs, ...(j.extensionsUsed ?? [])];
}

/** A tile's JSON: a .pnts feature table (with its batch table's), or a .glb's JSON chunk. */
function tileJson(file: string): { magic: string; json: any; batch?: any } {
  const fd = fs.openSync(file, 'r');
  try {
    const head = Buffer.alloc(28);
    fs.readSync(fd, head, 0, 28, 0);
    const magic = head.toString('latin1', 0, 4);
    const [at, len] = magic === 'pnts' ? [28, head.readUInt32LE(12)] : magic === 'glTF' ? [20, head.readUInt32LE(12)] : [0, 0];
    if (!len) throw new Error(`${file}: neither a .pnts nor a GLB (magic "${magic}")`);
    const read = (pos: number, n: number): any => {
      const b = Buffer.alloc(n);
      fs.readSync(fd, b, 0, n, pos);
      return JSON.parse(b.toString('utf8').replace(/[\0 ]+$/, ''));
    };
    if (magic !== 'pnts') return { magic, json: read(at, len) };
    // .pnts header: feature table JSON / binary, batch table JSON / binary lengths at 12, 16, 20, 24.
    const btLen = head.readUInt32LE(20);
    return { magic, json: read(at, len), batch: btLen ? read(at + len + head.readUInt32LE(16), btLen) : undefined };
  } finally {
    fs.closeSync(fd);
  }
}
