/**
 * The "Globe" / "3D" switch and what it loads: the only part of the globe view in the main bundle. The first
 * switch to the globe sets CESIUM_BASE_URL (Cesium's static files are served under `<app>/cesium/`, see
 * vite.config.ts), adds Cesium's widget CSS and imports globe/index.ts (and with it Cesium) dynamically.
 * Switching keeps the workspace: the three.js viewer keeps the datasets, the style state and the camera
 * (suspended while the globe is shown, its camera following the globe's), and `view=globe` goes in the URL.
 */
import './globe.css';
import type { Viewer } from '../viewer.ts';
import type { Globe, GlobeHost } from './index.ts';

/** The test hook `window.__vantage.globe` (the agreed interface of issue 15). */
export interface GlobeHook {
  ready: Promise<void>;
  /** The globe's Cesium widget (a CesiumWidget: scene, camera, entities, imageryLayers, dataSources). */
  readonly viewer: import('cesium').CesiumWidget | null;
  tilesLoaded(): boolean;
  tilesets(): { dataset: string; loaded: boolean; style: string }[];
  camera(): { lon: number; lat: number; height: number; heading: number; pitch: number } | null;
  readonly localFrame: boolean;
  readonly notice: string | null;
  /** Elements drawn as entities; whether the derived terrain is used ('dtm') or the ellipsoid. */
  readonly entities: number;
  readonly terrain: 'dtm' | 'ellipsoid' | null;
  /** Page pixel (CSS px) of a workspace-frame point on the globe (Cesium's SceneTransforms), null behind the camera. */
  project(p: [number, number, number]): [number, number] | null;
  /** The globe's surface height (frame z) under a workspace-frame point (the derived terrain when used), null without. */
  groundHeight(p: [number, number, number]): number | null;
  /** Switch views from a test (what the button does). */
  show(on: boolean): Promise<void>;
}

export interface GlobeApp {
  workspace: GlobeHost['workspace'];
  canEdit(): boolean;
  onSaved?: GlobeHost['onSaved'];
}

/** Mounts the globe's container and side panel; `button` is the switch, for the top bar. */
export function mountGlobeSwitch(viewer: Viewer, root: HTMLElement, app: GlobeApp, onError: (message: string) => void): { hook: GlobeHook; button: HTMLButtonElement } {
  const container = Object.assign(document.createElement('div'), { id: 'globe', className: 'vt-globe', hidden: true });
  const side = Object.assign(document.createElement('aside'), { id: 'globe-side', className: 'vt-globe-side', hidden: true });
  const noticeEl = Object.assign(document.createElement('div'), { id: 'globe-notice', className: 'vt-globe-notice' });
  side.append(noticeEl);
  const button = Object.assign(document.createElement('button'), { id: 'view-switch', className: 'vt-view-switch', textContent: 'Globe', title: 'Show the datasets on the globe (CesiumJS)' });
  root.append(container, side);
  let globe: Globe | null = null, opening: Promise<Globe> | null = null, on = false;
  let resolveReady!: () => void;
  const ready = new Promise<void>((r) => (resolveReady = r));

  const open = (): Promise<Globe> => opening ??= (async () => {
    (window as unknown as { CESIUM_BASE_URL: string }).CESIUM_BASE_URL = './cesium/';
    const css = Object.assign(document.createElement('link'), { rel: 'stylesheet', href: './cesium/Widgets/CesiumWidget/CesiumWidget.css' });
    document.head.append(css);
    const m = await import('./index.ts');
    const g = await m.Globe.open({ viewer, container, side, workspace: app.workspace, canEdit: app.canEdit, onSaved: app.onSaved });
    g.onChange = () => { noticeEl.textContent = g.notice ?? ''; noticeEl.hidden = !g.notice; };
    g.onChange();
    globe = g;
    void g.ready.then(resolveReady, resolveReady);
    return g;
  })();

  const show = async (want: boolean): Promise<void> => {
    if (want === on) return;
    if (want) {
      let g: Globe;
      container.hidden = false;
      try { g = await open(); } catch (e) {
        container.hidden = true;
        opening = null;
        // The three.js view stays (it may have been held back for a globe link).
        viewer.suspended = false;
        viewer.invalidate();
        console.error(e);
        onError(`The globe view could not be opened: ${(e as Error).message}`);
        return;
      }
      on = true;
      viewer.suspended = true;
      g.show(viewer.getCamera());
    } else {
      on = false;
      const pose = globe!.hide();
      if (!globe!.unplaced) viewer.setCamera(pose.position, pose.target);
      viewer.suspended = false;
      viewer.invalidate();
    }
    container.hidden = side.hidden = !on;
    root.classList.toggle('vt-globe-on', on);
    button.textContent = on ? '3D' : 'Globe';
    button.title = on ? 'Back to the three.js view' : 'Show the datasets on the globe (CesiumJS)';
    viewer.view.globe = on;
    viewer.writeUrl();
  };
  button.onclick = () => void show(!on);

  // The globe follows the style state: every change the panel (or a link) makes to the view.
  const apply = viewer.applyView.bind(viewer);
  viewer.applyView = (v, withCamera) => { apply({ ...v, globe: on }, withCamera); globe?.restyle(); };
  // …and the datasets shown or hidden (the panel's list; it set onScene before this).
  const scene = viewer.onScene;
  viewer.onScene = () => { scene(); globe?.restyle(); };

  const hook: GlobeHook = {
    ready,
    get viewer() { return globe?.cesium ?? null; },
    tilesLoaded: () => !!globe?.tilesLoaded(),
    tilesets: () => globe?.shown.map((s) => ({ dataset: s.id, loaded: s.tileset.tilesLoaded, style: s.style })) ?? [],
    camera: () => globe?.camera() ?? null,
    project: (p) => globe?.project(p) ?? null,
    groundHeight: (p) => globe?.groundHeight(p) ?? null,
    get localFrame() { return !!globe && globe.frame.local && !globe.unplaced; },
    get notice() { return globe?.notice ?? null; },
    get entities() { return globe?.elements?.count ?? 0; },
    get terrain() { return globe?.terrain ?? null; },
    show,
  };
  return { hook, button };
}
