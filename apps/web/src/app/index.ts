/**
 * The app shell around the viewer: the top bar, the library page and the routes between them and the viewer.
 *
 * Routes (URL hash): `#ds=…` and `#share=…` open the viewer as before (the viewer reads its own parameters);
 * `#ws=<id>` opens a workspace; `#library`, or no dataset or workspace while signed in, shows the library.
 * Signed out with nothing named, the viewer opens the first dataset it may show, as it always did.
 */
import '../app.css';
import type { Viewer } from '../viewer.ts';
import { parseView, viewFromRenderConfig, type ViewState } from '../state.ts';
import { toast } from './dialog.ts';
import { LibraryPage } from './library.ts';
import { api, refreshSession, session } from './session.ts';
import { buildTopBar } from './topbar.ts';
import type { AppContext, Workspace } from './types.ts';
import { uploadJobs, uploadSettings } from './uploader.ts';

/** Opens the viewer on what its view names (a dataset, a workspace, a share link); main.ts adds the panel. */
export type OpenViewer = () => Promise<void>;

const hashParams = () => new URLSearchParams(location.hash.replace(/^#/, ''));

export function startApp(viewer: Viewer, root: HTMLElement, openViewer: OpenViewer): AppContext {
  let opened = false;
  let renderBar = () => {};
  const open = async () => {
    opened = true;
    library.hide();
    await openViewer();
    // What the viewer opened: a share link's workspace (and its scope), or the one the library fetched.
    const w = viewer.workspace?.workspace as Workspace | undefined;
    if (w && ctx.workspace?.id !== w.id) ctx.workspace = w;
    if (viewer.view.share && viewer.workspace) ctx.shareScope = viewer.workspace.scope;
    renderBar();
  };
  /** The viewer shows one scene per page: another dataset or workspace after the first is a fresh page. */
  const navigate = (hash: string) => {
    if (opened) { location.hash = hash; location.reload(); return false; }
    history.pushState(null, '', hash);
    return true;
  };
  /** The view as the library found it, restored when the user comes back to the same dataset. */
  let saved: ViewState | null = null;
  const ctx: AppContext = {
    viewer, root, workspace: null, shareScope: null,
    dataset: () => (library.shown || !opened ? null : viewer.view.ds ?? null),
    openDataset(id, extra) {
      if (opened && viewer.view.ds === id && !extra && !ctx.workspace) {
        library.hide();
        if (saved) viewer.applyView(saved, false);
        viewer.writeUrl();
        renderBar();
        return;
      }
      if (!navigate(`#ds=${encodeURIComponent(id)}${extra ? `&${extra}` : ''}`)) return;
      viewer.view = parseView(location.hash);
      void open();
    },
    openWorkspace(id) {
      if (!navigate(`#ws=${encodeURIComponent(id)}`)) return;
      void openWorkspace(id);
    },
    showLibrary() {
      if (opened && !library.shown) saved = { ...viewer.view };
      // pushState, not location.hash: a hashchange would make the viewer apply "#library" as its view.
      if (location.hash !== '#library') history.pushState(null, '', '#library');
      library.show();
      renderBar();
    },
    refresh() {
      renderBar();
      if (library.shown) void library.load();
    },
  };
  const library = new LibraryPage(ctx);
  renderBar = buildTopBar(ctx);
  // The viewer writes its view into the URL (camera moves, style changes): not while the library is shown,
  // nor before it shows anything, where it would replace #library with an empty view.
  // What it wrote last is the view to come back to from the library (a Back to #library makes the viewer
  // apply "#library" as its view first).
  const writeUrl = viewer.writeUrl.bind(viewer);
  viewer.writeUrl = () => { if (opened && !library.shown) { writeUrl(); saved = { ...viewer.view }; } };

  /** A workspace: the viewer shows all its datasets (it reads `ws` from its view and follows the elements). */
  async function openWorkspace(id: string): Promise<void> {
    try {
      const ws = await api<Workspace>(`/api/workspaces/${encodeURIComponent(id)}`);
      ctx.workspace = ws;
      if (!ws.datasets.length) { toast(`The workspace ${ws.name} has no datasets yet`, 'error'); ctx.showLibrary(); return; }
      const v = parseView(`#ws=${encodeURIComponent(id)}`) as ViewState & { ws?: string | null };
      // A viewer without workspace scenes shows the first dataset, drawn as the workspace says.
      viewer.view = v.ws === id ? v : viewFromRenderConfig({ ...v, ds: ws.datasets[0] }, ws.renderConfig);
      await open();
    } catch (e) {
      toast(`Could not open the workspace: ${(e as Error).message}`, 'error');
      ctx.showLibrary();
    }
  }

  window.addEventListener('hashchange', () => {
    const p = hashParams();
    if (p.has('library')) { library.show(); renderBar(); return; }
    if (!library.shown && opened) return; // the viewer's own parameters (camera, style): its business
    const ds = p.get('ds'), ws = p.get('ws');
    if (ws) ctx.openWorkspace(ws);
    else if (ds && opened && viewer.view.ds === ds) ctx.openDataset(ds);
    else if (ds || p.has('share')) { if (opened) location.reload(); else { viewer.view = parseView(location.hash); void open(); } }
  });

  // Leaving the page stops the uploads of this tab (they resume when the file is picked again): ask first.
  window.addEventListener('beforeunload', (e) => {
    if (uploadJobs().some((j) => ['waiting', 'uploading', 'offline'].includes(j.phase))) e.preventDefault();
  });

  // Test and debugging hook beside the viewer's.
  const hook = (window as unknown as { __vantage?: Record<string, unknown> }).__vantage;
  if (hook) hook.app = { ctx, session, uploads: () => uploadJobs().map((j) => ({ file: j.file.name, phase: j.phase, sent: j.sent, id: j.id, error: j.error, state: j.state, resumedAt: j.resumedAt })), uploadSettings };

  void (async () => {
    const p = hashParams();
    if (p.has('ds') && !p.has('share')) {
      // A dataset link opens at once (as before); who is signed in arrives meanwhile.
      void open();
      await refreshSession();
      renderBar();
      return;
    }
    // A share link needs the session first: opening an edit link signed in joins the workspace (a POST with the CSRF token).
    await refreshSession();
    if (p.has('share')) return void open();
    const ws = p.get('ws');
    if (ws) return void openWorkspace(ws);
    if (p.has('library') || session.user) return ctx.showLibrary();
    void open();
  })();
  return ctx;
}
