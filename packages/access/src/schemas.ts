/** zod schemas of everything a workspace holds: the API validates with them and the OpenAPI document shows them. */
import { z } from 'zod';
import { DATASET_ID_RE } from '@vantage/store/ids';

const MAX_VERTICES = 10_000;
const num = z.number().finite();
export const Vec3 = z.tuple([num, num, num]);
const text = (max: number) => z.string().max(max).refine((s) => !/[\u0000-\u0008\u000b\u000c\u000e-\u001f]/.test(s), 'control characters are not allowed');
export const Name = text(200).trim().min(1, 'a name is needed');
export const DatasetId = z.string().regex(DATASET_ID_RE, 'a dataset id is lowercase letters, digits and "-"');
export const Id = z.string().regex(/^[a-z][a-z0-9]{3,40}$/, 'not an id of this API');

export const Camera = z.object({
  position: Vec3,
  target: Vec3,
  /** Vertical field of view in degrees. */
  fov: z.number().min(1).max(179).optional(),
}).strict();

const Polyline = z.array(Vec3).min(2, 'a line has at least 2 vertices').max(MAX_VERTICES);
const Polygon = z.array(Vec3).min(3, 'a polygon has at least 3 vertices').max(MAX_VERTICES);

export const AnnotationData = z.object({
  title: Name,
  text: text(20_000).default(''),
  target: z.discriminatedUnion('type', [
    z.object({ type: z.literal('point'), position: Vec3 }).strict(),
    z.object({ type: z.literal('area'), polygon: Polygon }).strict(),
  ]),
  camera: Camera.optional(),
  color: z.string().regex(/^#[0-9a-fA-F]{6}$/).optional(),
}).strict();

export const MeasurementData = z.discriminatedUnion('type', [
  /** A picked point: its position and every attribute it had (`<layer>.<attr>` for layer attributes). */
  z.object({
    type: z.literal('point'), name: Name.optional(), position: Vec3, dataset: DatasetId.optional(),
    attributes: z.record(z.string().max(200), num).refine((r) => Object.keys(r).length <= 200, 'at most 200 attributes').optional(),
  }).strict(),
  z.object({ type: z.literal('height'), name: Name.optional(), points: z.tuple([Vec3, Vec3]) }).strict(),
  /** The angle at the middle of three points. */
  z.object({ type: z.literal('angle'), name: Name.optional(), points: z.tuple([Vec3, Vec3, Vec3]) }).strict(),
  z.object({ type: z.literal('distance'), name: Name.optional(), points: Polyline }).strict(),
  z.object({ type: z.literal('area'), name: Name.optional(), polygon: Polygon }).strict(),
  z.object({
    type: z.literal('volume'), name: Name.optional(), dataset: DatasetId, polygon: Polygon,
    /** Base surface: a horizontal plane at z, or the lowest point inside the polygon. */
    base: z.discriminatedUnion('type', [
      z.object({ type: z.literal('plane'), z: num }).strict(),
      z.object({ type: z.literal('lowest') }).strict(),
    ]),
    /** Grid cell edge for the surface (default: from the dataset's point spacing). */
    cellSize: z.number().positive().max(1000).optional(),
  }).strict(),
  z.object({
    type: z.literal('profile'), name: Name.optional(), dataset: DatasetId, line: Polyline,
    /** Full width of the corridor around the line (points within width / 2 of it). */
    width: z.number().positive().max(1000),
  }).strict(),
]);

export const SelectionData = z.object({
  name: Name,
  dataset: DatasetId.optional(),
  polygon: Polygon.optional(),
  box: z.object({ min: Vec3, max: Vec3 }).strict().optional(),
  classes: z.array(z.number().int().min(0).max(255)).max(256).optional(),
}).strict().refine((s) => s.polygon || s.box || s.classes, 'a selection needs a polygon, a box or classes');

export const ViewData = z.object({ name: Name, camera: Camera, datasets: z.array(DatasetId).max(200).optional() }).strict();

export const ELEMENT_KINDS = ['annotation', 'measurement', 'selection', 'view'] as const;
export type ElementKind = (typeof ELEMENT_KINDS)[number];
export const ElementSchemas: Record<ElementKind, z.ZodType> = {
  annotation: AnnotationData, measurement: MeasurementData, selection: SelectionData, view: ViewData,
};

export const CONTEXT_LAYER_KINDS = ['wms', 'wmts', 'xyz', 'geojson', 'kml', '3dtiles'] as const;
export type ContextLayerKind = (typeof CONTEXT_LAYER_KINDS)[number];
/** 50 layers: far more than a globe stays readable with, and a bound on what each viewer fetches on open. */
export const MAX_CONTEXT_LAYERS = 50;

/**
 * Where a context layer's data comes from: an absolute http(s) URL (another server: the browser fetches it,
 * so it must allow CORS), or a path of this server under /api/ (an uploaded file, a raster of a dataset).
 * Nothing else: no javascript:, data: or file: URLs, no protocol-relative "//host", no credentials in the URL.
 */
function layerUrlProblem(s: string): string | null {
  if (/[\u0000-\u0020\u007f\\]/.test(s)) return 'a URL holds no spaces, control characters or backslashes';
  if (s.startsWith('/')) return s.startsWith('/api/') ? null : 'a path of this server starts with /api/';
  let u: URL;
  try { u = new URL(s); } catch { return 'not a URL: give an absolute http(s):// URL or a path starting with /api/'; }
  if (u.protocol !== 'http:' && u.protocol !== 'https:') return `${u.protocol} URLs are not allowed: http(s) only`;
  if (u.username || u.password) return 'no user name or password in the URL';
  return null;
}
const LayerUrl = z.string().max(4000).superRefine((s, ctx) => {
  const p = layerUrlProblem(s);
  if (p) ctx.addIssue({ code: 'custom', message: p });
});
const opt = (max: number) => text(max).trim().min(1).optional();

/** Which fields belong to which kind: a WMS field on an XYZ layer is a mistake worth naming. */
const KIND_FIELDS: Record<string, readonly ContextLayerKind[]> = {
  layers: ['wms'], layer: ['wmts'], style: ['wmts'], tileMatrixSetID: ['wmts'], format: ['wms', 'wmts'], file: ['geojson', 'kml'],
};

/** A map layer, overlay or tileset a user adds to a workspace (drawn by the globe view). */
export const ContextLayer = z.object({
  id: z.string().regex(/^[A-Za-z0-9_-]{1,64}$/, 'a layer id is 1 to 64 letters, digits, "-" or "_"'),
  name: Name,
  kind: z.enum(CONTEXT_LAYER_KINDS),
  url: LayerUrl,
  visible: z.boolean().optional(),
  opacity: z.number().min(0).max(1).optional(),
  /** WMS: the server's layer names, comma-separated. */
  layers: opt(1000),
  /** WMTS: the layer, its style and tile matrix set. */
  layer: opt(200),
  style: opt(200),
  tileMatrixSetID: opt(200),
  /** WMS / WMTS image type, e.g. image/png. */
  format: z.string().regex(/^image\/[a-z0-9.+-]{1,40}$/, 'a format is an image type such as image/png').optional(),
  /** The id of an uploaded file of the workspace (its url is then that file's). */
  file: Id.optional(),
}).strict().superRefine((l, ctx) => {
  const need = (field: string, message: string) => ctx.addIssue({ code: 'custom', path: [field], message });
  if (l.kind === 'xyz' && !(l.url.includes('{z}') && l.url.includes('{x}') && (l.url.includes('{y}') || l.url.includes('{reverseY}')))) {
    need('url', 'an XYZ URL needs {z}, {x} and {y} (or {reverseY}), e.g. https://tiles.example.org/{z}/{x}/{y}.png');
  }
  if (l.kind === 'wms' && !l.layers) need('layers', 'a WMS layer needs `layers`: the names of the server\'s layers, comma-separated');
  if (l.kind === 'wmts' && !l.layer) need('layer', 'a WMTS layer needs `layer`');
  if (l.kind === 'wmts' && !l.tileMatrixSetID) need('tileMatrixSetID', 'a WMTS layer needs `tileMatrixSetID`');
  for (const [field, kinds] of Object.entries(KIND_FIELDS)) {
    if ((l as Record<string, unknown>)[field] !== undefined && !kinds.includes(l.kind)) need(field, `\`${field}\` belongs to ${kinds.join(' / ')} layers, not ${l.kind}`);
  }
});
export type ContextLayer = z.infer<typeof ContextLayer>;

const ContextLayers = z.array(ContextLayer).max(MAX_CONTEXT_LAYERS, `at most ${MAX_CONTEXT_LAYERS} context layers`).superRefine((ls, ctx) => {
  const seen = new Set<string>();
  ls.forEach((l, i) => {
    if (seen.has(l.id)) ctx.addIssue({ code: 'custom', path: [i, 'id'], message: `layer id ${l.id} is used twice` });
    seen.add(l.id);
  });
});

/** How the workspace is drawn: the viewer's style, budgets and filters. */
export const RenderConfig = z.object({
  style: z.enum(['rgb', 'elevation', 'intensity', 'classification', 'returns', 'attribute']).optional(),
  ramp: z.string().max(40).optional(),
  attribute: z.string().max(200).optional(),
  valueRange: z.tuple([num, num]).nullable().optional(),
  clip: z.boolean().optional(),
  hiddenClasses: z.array(z.number().int().min(0).max(255)).max(256).optional(),
  pointSize: z.number().min(0.1).max(50).optional(),
  sizeMode: z.enum(['fixed', 'attenuated', 'adaptive']).optional(),
  edl: z.boolean().optional(),
  pointBudget: z.number().int().min(10_000).max(100_000_000).optional(),
  memoryMB: z.number().int().min(16).max(65_536).optional(),
  maxSSE: z.number().min(0.1).max(100).optional(),
  /** Map layers, overlays and tilesets of the globe view, drawn in this order (the first at the bottom). */
  contextLayers: ContextLayers.optional(),
}).strict();

export const WorkspaceCreate = z.object({
  name: Name,
  description: text(5_000).default(''),
  datasets: z.array(DatasetId).max(200).default([]),
  renderConfig: RenderConfig.default({}),
}).strict();

export const WorkspacePatch = z.object({
  version: z.number().int().positive(),
  name: Name.optional(),
  description: text(5_000).optional(),
  renderConfig: RenderConfig.optional(),
}).strict();

export const ElementCreate = z.object({ kind: z.enum(ELEMENT_KINDS), data: z.unknown() }).strict();
export const ElementUpdate = z.object({ version: z.number().int().positive(), data: z.unknown() }).strict();

export const Element = z.object({
  id: z.string(), workspaceId: z.string(), kind: z.enum(ELEMENT_KINDS), data: z.unknown(), result: z.unknown().optional(),
  version: z.number().int(), createdBy: z.string().nullable(), updatedBy: z.string().nullable(), created: z.string(), updated: z.string(),
});
export type ElementRecord = z.infer<typeof Element>;
