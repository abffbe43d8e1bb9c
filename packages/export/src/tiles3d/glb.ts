/**
 * One LOD node as a glTF 2.0 binary (GLB) point tile: a POINTS primitive, POSITION float32 relative to the
 * tile centre (the centre is the node's translation, kept in double precision in the JSON), COLOR_0 when the
 * dataset has RGB, and classification, intensity and every layer attribute as EXT_structural_metadata
 * property attributes (custom `_NAME` attribute semantics described by a `point` class).
 *
 * glTF is y-up and 3D Tiles rotates glTF content into its z-up frame (x, -z, y), so frame (e, n, u) is
 * written as glTF (e, u, -n).
 *
 * Every vertex attribute element starts on a 4-byte boundary (glTF 2.0 §3.6.2.4): 1- and 2-byte scalars
 * get a byte stride of 4, RGB as bytes one of 4 — the alignment py3dtiles' tiles fail in the validator.
 */
import type { TypedArray } from '@vantage/las/types';

export interface GlbAttribute {
  /** Property id in the metadata class (also lower-case part of the semantic). */
  id: string;
  values: ArrayLike<number>;
  /** Stored type: 1- and 2-byte integers and f32 stay as they are, wider types become FLOAT32. */
  type: string;
  /** A no-data value (NaN for floats is written as -FLT_MAX, which is then the declared noData). */
  noData?: number;
  description?: string;
}

export interface GlbInput {
  count: number;
  /** Frame coordinates minus `centre`, x/y/z interleaved (frame axes east, north, up). */
  positions: Float32Array;
  centre: [number, number, number];
  /** RGB per point, 16-bit (LAS) values, interleaved. */
  rgb?: Uint16Array;
  attributes: GlbAttribute[];
}

const FLT_MAX = 3.4028234663852886e38;
const GL = { BYTE: 5120, UNSIGNED_BYTE: 5121, SHORT: 5122, UNSIGNED_SHORT: 5123, FLOAT: 5126, ARRAY_BUFFER: 34962 };
const COMPONENT: Record<string, { gl: number; meta: string; size: number; array: new (n: number) => TypedArray }> = {
  u8: { gl: GL.UNSIGNED_BYTE, meta: 'UINT8', size: 1, array: Uint8Array },
  i8: { gl: GL.BYTE, meta: 'INT8', size: 1, array: Int8Array },
  u16: { gl: GL.UNSIGNED_SHORT, meta: 'UINT16', size: 2, array: Uint16Array },
  i16: { gl: GL.SHORT, meta: 'INT16', size: 2, array: Int16Array },
  f32: { gl: GL.FLOAT, meta: 'FLOAT32', size: 4, array: Float32Array },
};

/** A custom attribute semantic from a property id: `_` + upper case (glTF: application-specific). */
export function semanticOf(id: string): string {
  return `_${id.toUpperCase()}`;
}

/** A metadata identifier (^[a-zA-Z_][a-zA-Z0-9_]*$) from a free name. */
export function metadataId(name: string): string {
  const s = name.replace(/[^A-Za-z0-9_]/g, '_');
  return /^[A-Za-z_]/.test(s) ? s : `_${s}`;
}

class BinBuilder {
  parts: Uint8Array[] = [];
  length = 0;
  views: Record<string, unknown>[] = [];

  /** A buffer view of `bytes` (padded to 4), returning its index. */
  add(bytes: Uint8Array, byteStride?: number): number {
    this.views.push({ buffer: 0, byteOffset: this.length, byteLength: bytes.byteLength, target: GL.ARRAY_BUFFER, ...(byteStride ? { byteStride } : {}) });
    this.parts.push(bytes);
    this.length += bytes.byteLength;
    const pad = (4 - (this.length % 4)) % 4;
    if (pad) { this.parts.push(new Uint8Array(pad)); this.length += pad; }
    return this.views.length - 1;
  }
}

/** `values` as `type` elements each in a 4-byte slot (stride 4), or packed when they are 4 bytes already. */
function strided(values: ArrayLike<number>, c: (typeof COMPONENT)[string], n: number, noData?: number): { bytes: Uint8Array; stride?: number } {
  if (c.size === 4) {
    const a = new Float32Array(n);
    for (let i = 0; i < n; i++) { const v = values[i]!; a[i] = Number.isNaN(v) ? (noData ?? -FLT_MAX) : v; }
    return { bytes: new Uint8Array(a.buffer) };
  }
  const slots = new c.array(n * (4 / c.size));
  const step = 4 / c.size;
  for (let i = 0; i < n; i++) slots[i * step] = values[i]!;
  return { bytes: new Uint8Array(slots.buffer), stride: 4 };
}

export function encodeGlb(input: GlbInput): Buffer {
  const n = input.count;
  const bin = new BinBuilder();
  const accessors: Record<string, unknown>[] = [];
  const attributes: Record<string, number> = {};
  // POSITION: y-up as glTF wants it.
  const pos = new Float32Array(n * 3);
  const min = [Infinity, Infinity, Infinity], max = [-Infinity, -Infinity, -Infinity];
  for (let i = 0; i < n; i++) {
    pos[i * 3] = input.positions[i * 3]!;
    pos[i * 3 + 1] = input.positions[i * 3 + 2]!;
    pos[i * 3 + 2] = -input.positions[i * 3 + 1]!;
    for (let k = 0; k < 3; k++) { const v = pos[i * 3 + k]!; if (v < min[k]!) min[k] = v; if (v > max[k]!) max[k] = v; }
  }
  accessors.push({ bufferView: bin.add(new Uint8Array(pos.buffer)), componentType: GL.FLOAT, count: n, type: 'VEC3', min, max });
  attributes.POSITION = 0;
  if (input.rgb) {
    // 8-bit colour when every channel is an 8-bit value scaled by 257 or 256 (what LAS writers do): exact
    // and 4 bytes a point; otherwise 16-bit RGBA (8 bytes), to keep the stored values.
    const rgb = input.rgb;
    let eight = true;
    for (let i = 0; i < rgb.length && eight; i++) { const v = rgb[i]!; eight = v % 257 === 0; }
    if (eight) {
      const c = new Uint8Array(n * 4);
      for (let i = 0; i < n; i++) for (let k = 0; k < 3; k++) c[i * 4 + k] = rgb[i * 3 + k]! / 257;
      accessors.push({ bufferView: bin.add(c, 4), componentType: GL.UNSIGNED_BYTE, normalized: true, count: n, type: 'VEC3' });
    } else {
      const c = new Uint16Array(n * 4);
      for (let i = 0; i < n; i++) { for (let k = 0; k < 3; k++) c[i * 4 + k] = rgb[i * 3 + k]!; c[i * 4 + 3] = 65535; }
      accessors.push({ bufferView: bin.add(new Uint8Array(c.buffer)), componentType: GL.UNSIGNED_SHORT, normalized: true, count: n, type: 'VEC4' });
    }
    attributes.COLOR_0 = accessors.length - 1;
  }
  const properties: Record<string, Record<string, unknown>> = {};
  const propAttr: Record<string, { attribute: string }> = {};
  for (const a of input.attributes) {
    const c = COMPONENT[a.type] ?? COMPONENT.f32!;
    const isFloat = c.gl === GL.FLOAT;
    const noData = isFloat && (a.noData === undefined || Number.isNaN(a.noData)) ? (a.noData === undefined ? undefined : -FLT_MAX) : a.noData;
    const { bytes, stride } = strided(a.values, c, n, noData);
    accessors.push({ bufferView: bin.add(bytes, stride), componentType: c.gl, count: n, type: 'SCALAR' });
    const sem = semanticOf(a.id);
    attributes[sem] = accessors.length - 1;
    properties[a.id] = { type: 'SCALAR', componentType: c.meta, ...(noData !== undefined ? { noData } : {}), ...(a.description ? { description: a.description } : {}) };
    propAttr[a.id] = { attribute: sem };
  }
  const meta = input.attributes.length > 0;
  const json = {
    asset: { version: '2.0', generator: 'Vantage 3D Tiles export' },
    ...(meta ? { extensionsUsed: ['EXT_structural_metadata'] } : {}),
    ...(meta ? { extensions: { EXT_structural_metadata: { schema: { id: 'vantage_points', classes: { point: { properties } } }, propertyAttributes: [{ class: 'point', properties: propAttr }] } } } : {}),
    scene: 0,
    scenes: [{ nodes: [0] }],
    nodes: [{ mesh: 0, translation: [input.centre[0], input.centre[2], -input.centre[1]] }],
    meshes: [{ primitives: [{ attributes, mode: 0, ...(meta ? { extensions: { EXT_structural_metadata: { propertyAttributes: [0] } } } : {}) }] }],
    accessors,
    bufferViews: bin.views,
    buffers: [{ byteLength: bin.length }],
  };
  return glbContainer(json, bin.parts, bin.length);
}

function glbContainer(json: unknown, parts: Uint8Array[], binLength: number): Buffer {
  let js = Buffer.from(JSON.stringify(json));
  const jpad = (4 - (js.length % 4)) % 4;
  if (jpad) js = Buffer.concat([js, Buffer.alloc(jpad, 0x20)]);
  const total = 12 + 8 + js.length + 8 + binLength;
  const head = Buffer.alloc(20);
  head.writeUInt32LE(0x46546c67, 0); head.writeUInt32LE(2, 4); head.writeUInt32LE(total, 8);
  head.writeUInt32LE(js.length, 12); head.writeUInt32LE(0x4e4f534a, 16);
  const binHead = Buffer.alloc(8);
  binHead.writeUInt32LE(binLength, 0); binHead.writeUInt32LE(0x004e4942, 4);
  return Buffer.concat([head, js, binHead, ...parts], total);
}
