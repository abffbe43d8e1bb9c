/** Where a stored element's vertices lie in the workspace frame (drawing, flying to it). */
import type { Vec3, WorkspaceElement } from '../api.ts';
import type { ToolHost } from './host.ts';
import type { MeasureSpec } from './spec.ts';

/** The vertices an element is drawn through, as stored (its dataset's CRS when it names one, else the workspace frame). */
export function storedVertices(e: WorkspaceElement, specs: Map<string, MeasureSpec>): Vec3[] {
  const d = e.data as Record<string, any>; // eslint-disable-line @typescript-eslint/no-explicit-any
  if (e.kind === 'annotation') return d.target.type === 'point' ? [d.target.position] : d.target.polygon;
  if (e.kind === 'measurement') return specs.get(d.type)?.vertices(d) ?? [];
  if (e.kind === 'selection') return d.polygon ?? (d.box ? [d.box.min, d.box.max] : []);
  return [];
}

/** The same in the workspace frame: measurements that name a dataset are carried from its CRS. */
export function frameVertices(host: ToolHost, e: WorkspaceElement, specs: Map<string, MeasureSpec>): Vec3[] {
  const pts = storedVertices(e, specs);
  const ds = e.kind === 'measurement' ? (e.data as { dataset?: string }).dataset : undefined;
  return ds ? pts.map((p) => host.toFrame(ds, p)) : pts;
}
