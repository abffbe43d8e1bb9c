/** Entry point: open the dataset named in the URL (or the store's first), the panel, and the test hook. */
import { buildPanel, buildStats, showNotice } from './ui.ts';
import { Viewer } from './viewer.ts';
import type { ViewState } from './state.ts';
import type { Vec3 } from './api.ts';
import { mountTools, type Tools } from './tools/index.ts';
import { startApp, type OpenViewer } from './app/index.ts';
import { mountGlobeSwitch, type GlobeHook } from './globe/load.ts';
import type { AppContext } from './app/types.ts';

const app = document.getElementById('app')!;
const viewer = new Viewer(app);

const hook = {
  ready: viewer.ready,
  viewer,
  stats: () => viewer.stats(),
  nodesLoaded: () => viewer.cloud?.loadedOrder.slice() ?? [],
  nodesRequested: () => viewer.cloud?.requested.slice() ?? [],
  nodesDrawn: () => viewer.cloud?.drawnKeys() ?? [],
  /** Layer column requests so far (`<layer>/<key>`). */
  layerRequests: () => viewer.cloud?.layerRequested.slice() ?? [],
  idle: () => viewer.idle(),
  setStyle: (p: Partial<ViewState>) => { viewer.update(p); refreshPanel?.(); },
  setBudgets: (p: Pick<Partial<ViewState>, 'pointBudget' | 'memoryMB' | 'maxSSE' | 'preset'>) => { viewer.update(p); refreshPanel?.(); },
  view: () => ({ ...viewer.view }),
  url: () => { viewer.writeUrl(); return location.href; },
  project: (p: Vec3) => viewer.project(p),
  /** The stored point under client pixel (x, y) (id-buffer picking), or null. */
  pick: (x: number, y: number) => viewer.pick(x, y),
  benchFrames: (n: number) => viewer.benchFrames(n),
  camera: {
    get: () => viewer.getCamera(),
    set: (position: Vec3, target: Vec3) => viewer.setCamera(position, target),
  },
  origin: () => viewer.cloud?.origin,
  /** The change-region outlines drawn: layer@version, regions, line vertices, the fetch error if any. */
  regions: () => viewer.regionStats(),
  error: null as string | null,
  /** The notice line shown, if any (e.g. the share link was revoked). */
  notice: null as string | null,
  /** Measuring, annotating, selecting, presence (apps/web/src/tools), once mounted. */
  tools: null as Tools | null,
  toolsReady: null as Promise<Tools> | null,
  /** The globe view (globe/load.ts), once the viewer is open. */
  globe: null as GlobeHook | null,
};
(window as unknown as { __vantage: typeof hook }).__vantage = hook;

viewer.onNotice = (line, detail) => { hook.notice = line; showNotice(app, line, detail); };

let refreshPanel: (() => void) | undefined;
// A link to the globe view (`view=globe`) opens it once the datasets are known (the app shell may rewrite the hash before).
const startGlobe = new URLSearchParams(location.hash.replace(/^#/, '')).get('view') === 'globe';
// …and the three.js view then neither loads nor draws points it does not show (its camera still places the globe's).
viewer.suspended = startGlobe;
let ctx: AppContext | undefined;
/** Called by the app shell (app/index.ts) once the viewer is to show what its view names (ds, ws, share). */
const openViewer: OpenViewer = () => {
  return viewer.open().then(() => {
    refreshPanel = buildPanel(viewer, app);
    buildStats(viewer, app);
    hook.toolsReady ??= mountTools(viewer, app).then((t) => (hook.tools = t));
    if (!hook.globe) {
      const g = mountGlobeSwitch(viewer, app, {
        workspace: () => (ctx?.workspace ? { id: ctx.workspace.id, version: ctx.workspace.version, renderConfig: ctx.workspace.renderConfig ?? {} } : null),
        canEdit: () => viewer.workspace?.scope === 'edit',
        onSaved: (ws) => { if (ctx?.workspace?.id === ws.id) ctx.workspace = { ...ctx.workspace, version: ws.version, renderConfig: ws.renderConfig }; },
      }, (line) => { hook.notice = line; showNotice(app, line, ''); });
      hook.globe = g.hook;
      if (ctx) { ctx.viewSwitch = g.button; ctx.refresh(); }
      if (startGlobe) void g.hook.show(true);
    }
  }).catch((e: unknown) => {
    hook.error = String((e as Error)?.message ?? e);
    const m = document.createElement('div');
    m.className = 'error'; m.textContent = `Could not open the point cloud: ${hook.error}`;
    app.append(m);
    console.error(e);
  });
};
// The top bar, sign-in, the library and the dialogs; it decides whether the viewer opens now.
ctx = startApp(viewer, app, openViewer);
