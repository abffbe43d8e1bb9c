/**
 * Measuring, annotating, selecting and presence over the viewer: mounted once the viewer has opened. In a
 * workspace (a share link, `#ws=`) everything is saved there and others' changes and cameras show live;
 * without one, measurements and annotations stay in this tab.
 */
import './tools.css';
import { AnnotationLayer } from '../annotations.ts';
import { authHeaders, followWorkspace, getWorkspace } from '../api.ts';
import { toast } from '../app/dialog.ts';
import { button, h } from '../app/dom.ts';
import type { Viewer } from '../viewer.ts';
import { AnnotateTool } from './annotate.ts';
import { angle } from './angle.ts';
import { area } from './area.ts';
import { ToolBar } from './bar.ts';
import { download } from './csv.ts';
import { distance } from './distance.ts';
import { DrawnElements } from './drawn.ts';
import { Elements } from './elements.ts';
import { height } from './height.ts';
import { toolHost, type ToolHost } from './host.ts';
import { ElementList } from './list.ts';
import { MeasureTool } from './measure.ts';
import { ResultPanel } from './panel.ts';
import { point } from './point.ts';
import { PresenceView } from './presence.ts';
import { profile } from './profile.ts';
import { SelectTool } from './select.ts';
import type { MeasureSpec } from './spec.ts';
import { volume } from './volume.ts';

export const SPECS: MeasureSpec[] = [point, distance, area, height, angle, volume, profile];

export interface Tools {
  host: ToolHost;
  bar: ToolBar;
  elements: Elements;
  panel: ResultPanel;
  list: ElementList;
  drawn: DrawnElements;
  measures: Map<string, MeasureTool>;
  annotate: AnnotateTool;
  annotateArea: AnnotateTool;
  select: SelectTool;
  presence: PresenceView | null;
  workspaceId: string | null;
}

/** The workspace the viewer shows, if any, and whether I may edit it. */
async function workspaceOf(viewer: Viewer): Promise<{ id: string; canEdit: boolean; elements?: import('../api.ts').WorkspaceElement[]; changeSeq?: number } | null> {
  const id = viewer.workspace?.workspace.id ?? (viewer.view as { ws?: string | null }).ws ?? null;
  if (!id) return null;
  const w = await getWorkspace(id);
  return { id, canEdit: w.level === 'edit' || w.level === 'owner', elements: w.elements, changeSeq: w.changeSeq };
}

export async function mountTools(viewer: Viewer, container: HTMLElement): Promise<Tools> {
  const host = toolHost(viewer);
  const ws = await workspaceOf(viewer).catch(() => null);
  let layer = viewer.annotations;
  if (!layer) {
    // No workspace layer from the viewer: this one holds the tab's own (or the #ws workspace's) elements.
    layer = new AnnotationLayer(container, (p) => viewer.project(p));
    viewer.annotations = layer;
    host.onFrame(() => layer!.update());
    if (ws) {
      layer.set(ws.elements ?? []);
      followWorkspace(ws.id, ws.changeSeq ?? -1, (e) => { layer!.apply(e); viewer.invalidate(); }, (end) => viewer.onNotice(end.message, end.message));
    }
  }
  // Labels of measurements that name their dataset are pinned through its placement (mixed-CRS workspaces).
  layer.toFrame = (d, p) => host.toFrame(d, p);
  layer.set(layer.elements);
  const elements = new Elements(layer, ws ? { id: ws.id, canEdit: ws.canEdit } : null);
  const specs = new Map(SPECS.map((s) => [s.id, s]));
  const side = h('div', { className: 'vt-side', id: 'tools-side' });
  const panel = new ResultPanel(container);
  const measures = new Map<string, MeasureTool>();
  let bar: ToolBar;
  const done = () => bar.stop();
  for (const s of SPECS) measures.set(s.id, new MeasureTool(host, s, elements, panel, done));
  const annotate = new AnnotateTool(host, elements, false, (t) => panel.error(t), done);
  const annotateArea = new AnnotateTool(host, elements, true, (t) => panel.error(t), done);
  const select = new SelectTool(host, elements);
  const list = new ElementList(host, elements, specs, panel);
  const phone = () => window.matchMedia('(max-width: 600px)').matches;
  let listChosen = false; // the user opened or closed the list: it is theirs from then on
  const listToggle = button('List', () => {
    listChosen = true;
    side.hidden = !side.hidden;
    // On a phone the list's sheet takes the bottom where the bar is: the bar folds under it.
    if (!side.hidden && phone()) bar.fold(true);
  }, { id: 'tool-list', title: 'Annotations, measurements and who is here' });
  const extra = [listToggle];
  if (ws) {
    extra.push(button('GeoJSON', () => {
      // A fetch (the share-link header goes along), then a file: annotations and measurements are small.
      fetch(`/api/workspaces/${encodeURIComponent(ws.id)}/elements.geojson`, { headers: authHeaders() })
        .then(async (r) => { if (!r.ok) throw new Error(`GeoJSON export: HTTP ${r.status}`); download(`${ws.id}.geojson`, await r.text(), 'application/geo+json'); })
        .catch((e: Error) => toast(e.message, 'error'));
    }, { id: 'export-geojson', title: 'Annotations and measurements as GeoJSON' }));
  }
  bar = new ToolBar(container, [...measures.values(), annotate, annotateArea, select], extra);
  list.onHint((t) => bar.hint(t));
  const presence = ws ? new PresenceView(host, ws.id, layer) : null;
  // On a phone the list is a bottom sheet: it says how to close it (tools.css shows this row there only).
  const close = button('×', () => { listChosen = true; side.hidden = true; }, { id: 'tools-side-close', title: 'Close the list' });
  close.setAttribute('aria-label', 'Close the list');
  side.append(h('div', { className: 'vt-side-head' }, close), ...(presence ? [presence.root] : []), list.root);
  // The list starts folded where it would only cover the view (the List button opens it): on a phone (the
  // view is small enough), and without a workspace while it is empty (nobody else is here, nothing listed:
  // "None yet." over the left of the view). The first elements to arrive open it, unless the user chose.
  const small = window.matchMedia('(max-width: 700px)').matches;
  side.hidden = small || (!presence && !list.size);
  if (side.hidden && !small) {
    const off = layer.onElements(() => {
      if (!listChosen && list.size) side.hidden = false;
      if (listChosen || list.size) off?.();
    });
  }
  container.append(side);
  const drawn = new DrawnElements(host, elements, specs);
  if (!ws) bar.hint('Measurements and notes stay in this tab: open a workspace to save and share them.');
  return { host, bar, elements, panel, list, drawn, measures, annotate, annotateArea, select, presence, workspaceId: ws?.id ?? null };
}
