/**
 * One LOD node as a glTF 2.0 binary (GLB) point tile: a POINTS primitive with
 * - POSITION as 16-bit unsigned integers per axis over the node's own box (KHR_mesh_quantization): the
 *   glTF node's translation is the box's low corner and its scale the quantization step, box extent / 65535
 *   per axis (never finer than the stored coordinates' scale: `quantizationStep`), so a decoded point is
 *   within half a step of the stored one (the step is also in the tileset's tile extras, `quantizationStep`);
 * - COLOR_0 when the dataset has RGB (8-bit when the 16-bit values are 8-bit ones scaled, else 16-bit);
 * - classification, intensity and every layer attribute as EXT_structural_metadata property attributes
 *   (custom `_NAME` attribute semantics described by a `point` class), which Cesium styles point clouds by;
 * - EXT_mesh_features: one implicit feature ID set (label `point`): the feature ID of a point is its vertex
 *   index, which is its index in the stored LOD node (the tile keeps the node's point order), so a pick
 *   names the stored point. No property table: with one, Cesium styles glTF content per feature on the CPU
 *   instead of by the property attributes.
 * Every vertex buffer view is KHR_meshopt_compression'd (vertex codec version 1, mode ATTRIBUTES, no filter).
 *
 * Why these choices (measured on the 2 M-point demo scene / the 698 k-point real file
 * las_with_several_extra_byte_bloc.laz, bytes per point of all tiles):
 * - the previous float32 positions and 4-byte scalar slots: 28.1 / 28.1;
 * - meshopt over 16-bit positions, 8-bit RGB, class, intensity: 8.5 / 7.9 (positions 4.3 / 4.4, RGB 1.95,
 *   class 0.2 / 0.1, intensity 2.05 / 1.4); the vertex codec codes byte-wise deltas, so a coordinate costs
 *   about log2(point spacing / step) bits, and the demo's 12-bit intensity is noise;
 * - a step never finer than the stored coordinates' scale: 8.5 / 6.9 (the real file is stored in cm);
 * - Morton-sorting the points in the tile: -0.3 % / +2.7 % in all (positions +5 % / +2 %): no gain, and the
 *   stored order keeps the feature ID = stored index;
 * - vertex codec v1 (KHR_meshopt_compression, Khronos' ratified successor of EXT_meshopt_compression, which
 *   is specified for v0 only): -10 % / -4 %; on the 6.28 M-point bench file (9 copies of the real file) the
 *   vertex data 6.85 -> 6.22 B/pt, all tiles 6.95 -> 6.32, for ~1.6x the (small) encoding time; the 2 M-point
 *   demo scene 8.38 -> 7.96. CesiumJS reads both names (findMeshoptExtension; its meshoptimizer 1.3 decodes
 *   v1). The encoder at level 3 (MESHOPT_LEVEL) then takes the demo to 7.44;
 * - brotli (5) or gzip (6) on top of meshopt: -12 % / -28 %; the tile route sends it as Content-Encoding.
 *
 * glTF is y-up and 3D Tiles rotates glTF content into its z-up frame (x, -z, y), so frame (e, n, u) is
 * written as glTF (e, u, -n).
 *
 * Every vertex attribute element starts on a 4-byte boundary (glTF 2.0 §3.6.2.4): 1- and 2-byte scalars
 * get a byte stride of 4, positions (3 × 2 bytes) one of 8 — the alignment py3dtiles' tiles fail in the
 * validator. The meshopt codec needs strides that are multiples of 4 too.
 */
import { MeshoptEncoder } from 'meshoptimizer';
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
  /** Frame coordinates (east, north, up), float64, interleaved. */
  xyz: Float64Array;
  /** The box (frame coordinates) the points lie in, which positions are quantized over. */
  box: { min: number[]; max: number[] };
  /** The quantization step per frame axis: `quantizationStep(box, …)`. */
  step: readonly number[];
  /** RGB per point, 16-bit (LAS) values, interleaved. */
  rgb?: Uint16Array;
  attributes: GlbAttribute[];
}

const FLT_MAX = 3.4028234663852886e38;
const Q = 65535;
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

/**
 * The quantization step per frame axis (east, north, up) over a box: extent / 65535, but never finer than
 * `resolution`, the stored coordinates' own (their scale): a finer step only codes the frame conversion's
 * rounding of the stored grid, and costs (measured: 7.96 → 6.92 B/pt on las_with_several_extra_byte_bloc.laz,
 * stored in cm; 8.65 → 8.54 on the demo scene, stored in mm).
 */
export function quantizationStep(box: { min: number[]; max: number[] }, resolution: readonly number[] = [0, 0, 0]): [number, number, number] {
  return [0, 1, 2].map((k) => Math.max(Math.max(box.max[k]! - box.min[k]!, 1e-6) / Q, resolution[k]!)) as [number, number, number];
}

/** The meshopt extension the tiles use, and its vertex codec version. */
export const MESHOPT = 'KHR_meshopt_compression';
const MESHOPT_VERSION = 1;
/**
 * The encoder's effort, 0-3 (the format is the same). Level 3 against encodeGltfBuffer's 2, vertex data of
 * all tiles: the 2 M-point demo scene 7.96 -> 7.44 B/pt, the 6.28 M-point bench file 6.22 -> 6.22; encoding
 * time 0.32 -> 0.47 s and 0.96 -> 1.32 s, 3-5 % of an export's CPU.
 */
const MESHOPT_LEVEL = 3;

/**
 * Buffer views of vertex data, each meshopt-compressed into the GLB's binary chunk (buffer 0); their
 * uncompressed layout is in buffer 1, the extension's fallback buffer, which has no data (no uri): the
 * extension is then required, so a reader without it must refuse the file (KHR_meshopt_compression,
 * "fallback buffers").
 */
class MeshoptBin {
  parts: Uint8Array[] = [];
  length = 0;
  rawLength = 0;
  views: Record<string, unknown>[] = [];

  /** A view of `count` elements of `stride` bytes (a multiple of 4), returning its index. */
  add(bytes: Uint8Array, count: number, stride: number): number {
    // encodeGltfBuffer's ATTRIBUTES mode, at the encoder's top level (MESHOPT_LEVEL).
    const enc = MeshoptEncoder.encodeVertexBufferLevel(bytes, count, stride, MESHOPT_LEVEL, MESHOPT_VERSION);
    this.views.push({
      buffer: 1, byteOffset: this.rawLength, byteLength: bytes.byteLength, byteStride: stride, target: GL.ARRAY_BUFFER,
      extensions: { [MESHOPT]: { buffer: 0, byteOffset: this.length, byteLength: enc.byteLength, byteStride: stride, count, mode: 'ATTRIBUTES' } },
    });
    this.rawLength += bytes.byteLength; // strides are multiples of 4: views stay aligned
    this.parts.push(enc);
    this.length += enc.byteLength;
    const pad = (4 - (this.length % 4)) % 4;
    if (pad) { this.parts.push(new Uint8Array(pad)); this.length += pad; }
    return this.views.length - 1;
  }
}

/** `values` as `type` elements each in a 4-byte slot (NaN floats as `noData`). */
function slots(values: ArrayLike<number>, c: (typeof COMPONENT)[string], n: number, noData?: number): Uint8Array {
  if (c.size === 4) {
    const a = new Float32Array(n);
    for (let i = 0; i < n; i++) { const v = values[i]!; a[i] = Number.isNaN(v) ? (noData ?? -FLT_MAX) : v; }
    return new Uint8Array(a.buffer);
  }
  const step = 4 / c.size;
  const s = new c.array(n * step);
  for (let i = 0; i < n; i++) s[i * step] = values[i]!;
  return new Uint8Array(s.buffer);
}

/** The box in glTF axes (e, u, -n) and the positions as 16-bit integers over it, in 8-byte slots. */
function quantize(input: GlbInput): { origin: number[]; step: number[]; q: Uint16Array; min: number[]; max: number[] } {
  const { box, xyz, count: n } = input;
  // Points are inside the box; the clamp only guards the last rounding at its faces.
  const [se, sn, su] = input.step as [number, number, number];
  const origin = [box.min[0]!, box.min[2]!, -box.max[1]!];
  const step = [se, su, sn];
  const q = new Uint16Array(n * 4);
  const min = [Q, Q, Q], max = [0, 0, 0];
  for (let i = 0; i < n; i++) {
    const g = [xyz[i * 3]!, xyz[i * 3 + 2]!, -xyz[i * 3 + 1]!];
    for (let k = 0; k < 3; k++) {
      const v = Math.round((g[k]! - origin[k]!) / step[k]!);
      const c = v < 0 ? 0 : v > Q ? Q : v;
      q[i * 4 + k] = c;
      if (c < min[k]!) min[k] = c;
      if (c > max[k]!) max[k] = c;
    }
  }
  return { origin, step, q, min, max };
}

/** RGB as 8-bit when every value is an 8-bit one scaled by 257 or by 256 (what LAS writers do), else null. */
function eightBitRgb(rgb: Uint16Array): { scale: 256 | 257; c: Uint8Array } | null {
  for (const scale of [257, 256] as const) {
    let ok = true;
    for (let i = 0; i < rgb.length && ok; i++) ok = rgb[i]! % scale === 0 && rgb[i]! / scale <= 255;
    if (!ok) continue;
    const n = rgb.length / 3, c = new Uint8Array(n * 4);
    for (let i = 0; i < n; i++) for (let k = 0; k < 3; k++) c[i * 4 + k] = rgb[i * 3 + k]! / scale;
    return { scale, c };
  }
  return null;
}

/** The GLB of one tile (the meshopt encoder must be ready: `await meshoptReady()`). */
export function encodeGlb(input: GlbInput): Buffer {
  const n = input.count;
  const bin = new MeshoptBin();
  const accessors: Record<string, unknown>[] = [];
  const attributes: Record<string, number> = {};
  const qp = quantize(input);
  accessors.push({ bufferView: bin.add(new Uint8Array(qp.q.buffer), n, 8), componentType: GL.UNSIGNED_SHORT, count: n, type: 'VEC3', min: qp.min, max: qp.max });
  attributes.POSITION = 0;
  if (input.rgb) {
    // 8-bit exact: 4 bytes a point before compression; otherwise 16-bit RGBA (8 bytes), to keep the stored values.
    const e = eightBitRgb(input.rgb);
    if (e) {
      accessors.push({ bufferView: bin.add(e.c, n, 4), componentType: GL.UNSIGNED_BYTE, normalized: true, count: n, type: 'VEC3', extras: { lasScale: e.scale } });
    } else {
      const c = new Uint16Array(n * 4);
      for (let i = 0; i < n; i++) { for (let k = 0; k < 3; k++) c[i * 4 + k] = input.rgb[i * 3 + k]!; c[i * 4 + 3] = 65535; }
      accessors.push({ bufferView: bin.add(new Uint8Array(c.buffer), n, 8), componentType: GL.UNSIGNED_SHORT, normalized: true, count: n, type: 'VEC4', extras: { lasScale: 1 } });
    }
    attributes.COLOR_0 = accessors.length - 1;
  }
  const properties: Record<string, Record<string, unknown>> = {};
  const propAttr: Record<string, { attribute: string }> = {};
  for (const a of input.attributes) {
    const c = COMPONENT[a.type] ?? COMPONENT.f32!;
    const isFloat = c.gl === GL.FLOAT;
    const noData = isFloat && (a.noData === undefined || Number.isNaN(a.noData)) ? (a.noData === undefined ? undefined : -FLT_MAX) : a.noData;
    accessors.push({ bufferView: bin.add(slots(a.values, c, n, noData), n, 4), componentType: c.gl, count: n, type: 'SCALAR' });
    const sem = semanticOf(a.id);
    attributes[sem] = accessors.length - 1;
    properties[a.id] = { type: 'SCALAR', componentType: c.meta, ...(noData !== undefined ? { noData } : {}), ...(a.description ? { description: a.description } : {}) };
    propAttr[a.id] = { attribute: sem };
  }
  const meta = input.attributes.length > 0;
  const required = ['KHR_mesh_quantization', MESHOPT];
  const json = {
    asset: { version: '2.0', generator: 'Vantage 3D Tiles export' },
    extensionsUsed: [...required, 'EXT_mesh_features', ...(meta ? ['EXT_structural_metadata'] : [])],
    extensionsRequired: required,
    ...(meta ? { extensions: { EXT_structural_metadata: { schema: { id: 'vantage_points', classes: { point: { properties } } }, propertyAttributes: [{ class: 'point', properties: propAttr }] } } } : {}),
    scene: 0,
    scenes: [{ nodes: [0] }],
    // The quantization: position = translation + scale · stored integer (per glTF axis).
    nodes: [{ mesh: 0, translation: qp.origin, scale: qp.step }],
    meshes: [{
      primitives: [{
        attributes, mode: 0,
        extensions: {
          EXT_mesh_features: { featureIds: [{ featureCount: Math.max(n, 1), label: 'point' }] },
          ...(meta ? { EXT_structural_metadata: { propertyAttributes: [0] } } : {}),
        },
      }],
    }],
    accessors,
    bufferViews: bin.views,
    buffers: [{ byteLength: bin.length }, { byteLength: bin.rawLength, extensions: { [MESHOPT]: { fallback: true } } }],
  };
  return glbContainer(json, bin.parts, bin.length);
}

/** Resolves when the meshopt encoder (WebAssembly) can run. */
export function meshoptReady(): Promise<void> {
  return MeshoptEncoder.ready;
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
