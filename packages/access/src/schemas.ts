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
