/**
 * The elements the tools make (measurements, annotations, selections): saved in the open workspace through
 * the versioned API when there is one and the user may edit it (everyone in it sees them, live), else kept in
 * this tab. The workspace's AnnotationLayer holds the list (its labels, the stream's changes); the tools
 * read it and write through here. A write that finds the element changed by someone else (409) opens the
 * conflict dialog: keep mine (write again over the current version) or take theirs.
 */
import { angleAt, heightDifference, polygonArea, polylineLength, type V3 } from '@vantage/measure/geometry';
import type { AnnotationLayer } from '../annotations.ts';
import type { WorkspaceElement } from '../api.ts';
import { ApiError, api } from '../app/session.ts';
import { resolveConflict } from './conflict.ts';

export type Kind = WorkspaceElement['kind'];

export interface WorkspaceRef { id: string; canEdit: boolean }

let localSeq = 0;

/** What the server would compute for a measurement that needs no points (volumes and profiles do). */
export function localResult(data: Record<string, any>): unknown { // eslint-disable-line @typescript-eslint/no-explicit-any
  if (data.type === 'point') return { position: data.position };
  if (data.type === 'height') return heightDifference(data.points[0] as V3, data.points[1] as V3);
  if (data.type === 'angle') return angleAt(data.points[0] as V3, data.points[1] as V3, data.points[2] as V3);
  if (data.type === 'distance') return polylineLength(data.points as V3[]);
  if (data.type === 'area') return polygonArea(data.polygon as V3[]);
  throw new Error(`the server computes ${data.type} measurements from the stored points: open a workspace that holds the dataset`);
}

export class Elements {
  constructor(readonly layer: AnnotationLayer, public workspace: WorkspaceRef | null) {}

  /** Saved in a workspace (shown to everyone in it), rather than only in this tab. */
  get shared(): boolean { return !!this.workspace?.canEdit; }

  list(kind?: Kind): WorkspaceElement[] {
    return this.layer.elements.filter((e) => !kind || e.kind === kind);
  }

  get(id: string): WorkspaceElement | undefined { return this.layer.elements.find((e) => e.id === id); }

  private url(id?: string): string {
    return `/api/workspaces/${encodeURIComponent(this.workspace!.id)}/elements${id ? `/${encodeURIComponent(id)}` : ''}`;
  }

  async create(kind: Kind, data: unknown): Promise<WorkspaceElement> {
    let out: WorkspaceElement;
    if (this.shared) out = await api<WorkspaceElement>(this.url(), { method: 'POST', body: { kind, data } });
    else out = { id: `local${++localSeq}`, kind, data, version: 1, ...(kind === 'measurement' ? { result: localResult(data as Record<string, unknown>) } : {}) };
    this.layer.apply({ type: 'element.created', element: out });
    return out;
  }

  /**
   * Replace an element's data at the version I read. On a conflict the user decides: keep mine (written over
   * the current version) or discard mine (theirs is shown). Resolves to the element as it is now.
   */
  async update(el: WorkspaceElement, data: unknown): Promise<WorkspaceElement> {
    if (!this.isShared(el)) {
      const out = { ...el, data, version: el.version + 1, ...(el.kind === 'measurement' ? { result: localResult(data as Record<string, unknown>) } : {}) };
      this.layer.apply({ type: 'element.updated', element: out });
      return out;
    }
    let version = el.version;
    for (;;) {
      try {
        const out = await api<WorkspaceElement>(this.url(el.id), { method: 'PUT', body: { version, data } });
        this.layer.apply({ type: 'element.updated', element: out });
        return out;
      } catch (e) {
        const current = conflictCurrent(e);
        if (!current) throw e;
        this.layer.apply({ type: 'element.updated', element: current });
        if (await resolveConflict(data, current, 'edit') === 'theirs') return current;
        version = current.version;
      }
    }
  }

  async remove(el: WorkspaceElement): Promise<boolean> {
    if (!this.isShared(el)) {
      this.layer.apply({ type: 'element.deleted', element: el });
      return true;
    }
    let version = el.version;
    for (;;) {
      try {
        await api(`${this.url(el.id)}?version=${version}`, { method: 'DELETE' });
        this.layer.apply({ type: 'element.deleted', element: { ...el, version } });
        return true;
      } catch (e) {
        const current = conflictCurrent(e);
        if (!current) throw e;
        this.layer.apply({ type: 'element.updated', element: current });
        if (await resolveConflict(null, current, 'delete') === 'theirs') return false;
        version = current.version;
      }
    }
  }

  private isShared(el: WorkspaceElement): boolean { return this.shared && !el.id.startsWith('local'); }
}

/** The current element a 409 answer carries (error.current), when the error is one. */
function conflictCurrent(e: unknown): WorkspaceElement | null {
  if (!(e instanceof ApiError) || e.status !== 409) return null;
  const cur = (e.body as { error?: { current?: WorkspaceElement } } | null)?.error?.current;
  return cur && typeof cur.id === 'string' ? cur : null;
}
