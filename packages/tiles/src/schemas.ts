/**
 * What the tile API accepts, as zod schemas: its route table validates requests with them and the OpenAPI
 * document shows them. Ids and keys are checked against strict patterns (dataset ids, versions and layer names
 * are the store's own rules) and only ever used as catalog lookups, so no request can name a file.
 */
import { z } from 'zod';
import { HttpError, type InputPart } from '@vantage/access/http';
import { DATASET_ID_RE, LAYER_NAME_RE, VERSION_RE, type Rect } from '@vantage/store';

export const NODE_KEY_RE = /^r[0-7]{0,30}$/;

const Id = z.string().regex(DATASET_ID_RE, 'a dataset id is lowercase letters, digits and "-", at most 64 characters');
const Key = z.string().regex(NODE_KEY_RE, 'a node key is "r" followed by at most 30 octant digits 0-7');
const Version = z.string().regex(VERSION_RE, 'a version is lowercase letters, digits and "-"');
const intIn = (lo: number, hi: number) =>
  z.string().regex(/^\d{1,3}$/, 'must be an integer').transform(Number).pipe(z.number().int().min(lo).max(hi));
const finite = z.string().trim().min(1, 'must be a number').transform(Number).pipe(z.number());
const LayerName = z.string().regex(LAYER_NAME_RE, 'a layer name is a lowercase letter followed by up to 63 lowercase letters, digits, "_" or "-"');

export const DatasetParams = z.object({ id: Id });
export const NodeParams = z.object({ id: Id, version: Version, key: Key });
export const LayerNodeParams = z.object({ id: Id, version: Version, layer: LayerName, key: Key });
export const LayerParams = z.object({ id: Id, version: Version, layer: LayerName });
export const HierarchyQuery = z.object({ root: Key.default('r'), depth: intIn(1, 8).default(4) });

const Bbox = z.string().transform((s, ctx): Rect => {
  const parts = s.split(',');
  const v = parts.map((p) => (p.trim() === '' ? NaN : Number(p)));
  if (parts.length !== 4 || v.some((x) => !Number.isFinite(x))) {
    ctx.addIssue({ code: 'custom', message: 'bbox must be 4 finite numbers: minx,miny,maxx,maxy' });
    return z.NEVER;
  }
  if (v[0] > v[2] || v[1] > v[3]) {
    ctx.addIssue({ code: 'custom', message: 'bbox min must not exceed max (minx,miny,maxx,maxy)' });
    return z.NEVER;
  }
  return v as Rect;
});
export const QueryParams = z.object({
  frame: z.enum(['wgs84', 'local']),
  bbox: Bbox,
  maxLevel: intIn(0, 30).optional(),
  minGeometricError: finite.pipe(z.number().min(0)).optional(),
}).refine((q) => q.frame !== 'wgs84' || (q.bbox[0] >= -180 && q.bbox[2] <= 180 && q.bbox[1] >= -90 && q.bbox[3] <= 90), {
  message: 'a wgs84 bbox is lon,lat,lon,lat within [-180,180] × [-90,90]', path: ['bbox'],
});

/** A response as the OpenAPI document describes it. */
export const described = (description: string) => ({ description });

/** The tile API's 400: every issue, named by its field (`invalid query: depth: …`). */
export function invalidInput(e: z.ZodError, what: InputPart): HttpError {
  const msg = e.issues.map((i) => `${i.path.length ? i.path.join('.') : what}: ${i.message}`).join('; ');
  return new HttpError(400, 'bad_request', `invalid ${what}: ${msg}`);
}

/** Validation outside the route table (the node fast path), with the same error. */
export function parse<T extends z.ZodType>(schema: T, value: unknown, what: InputPart): z.infer<T> {
  const r = schema.safeParse(value);
  if (r.success) return r.data;
  throw invalidInput(r.error, what);
}
