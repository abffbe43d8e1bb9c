/**
 * The phone viewer (/thin): server-rendered panoramas of a dataset or a workspace, looked around by drag,
 * pinch, wheel or the device's orientation; tap picks a point; the map and "Walk" move to other viewpoints;
 * the workspace's annotations follow the view. Never downloads point payloads.
 */
import './thin.css';
import { AnnotationLayer } from '../annotations.ts';
import { accessEndedLine, followWorkspace } from '../api.ts';
import { fetchViewpoints, linkDatasets, workspaceStyle } from '../panorama/requests.ts';
import type { V3 } from './camera.ts';
import { PanoramaDisplay } from './display.ts';
import { parseHash } from './hash.ts';
import { attachInput, DeviceLook } from './input.ts';
import { MiniMap } from './minimap.ts';
import { PointSheet } from './sheet.ts';
import { ThinViewer } from './viewer.ts';

/** When this script began to run (ms since navigation): what the page's own code adds to the first image is after it. */
const scriptStart = performance.now();
const root = document.getElementById('thin')!;
const el = <K extends keyof HTMLElementTagNameMap>(tag: K, props: Partial<HTMLElementTagNameMap[K]> = {}): HTMLElementTagNameMap[K] =>
  Object.assign(document.createElement(tag), props);

const canvas = el('canvas', { id: 'thin-canvas' });
const message = el('div', { id: 'thin-message', hidden: true });
message.setAttribute('role', 'alert');
message.title = 'Tap to close';
message.addEventListener('click', () => showError(null));
const status = el('div', { id: 'thin-status', hidden: true, textContent: 'Loading…' });
const buttons = el('div', { id: 'thin-buttons' });
const walk = el('button', { id: 'thin-walk', type: 'button', textContent: 'Walk', title: 'Walk forward (or double-tap)' });
const motion = el('button', { id: 'thin-motion', type: 'button', textContent: 'Motion', title: 'Look around by moving the phone' });
motion.setAttribute('aria-pressed', 'false');
buttons.append(walk);
if (DeviceLook.available()) buttons.append(motion);
root.append(canvas, status, buttons, message);

let errorText: string | null = null;
const showError = (text: string | null) => {
  errorText = text;
  message.hidden = !text;
  message.textContent = text ?? '';
};
const errorOf = (e: unknown) => String((e as Error)?.message ?? e);

const { state, problems } = parseHash(location.hash);
// What to show, asked for before the WebGL context is made (that takes a few hundred ms on a slow GPU):
// the datasets and, without a position in the link, the viewpoints the first image needs.
// The requests start here, synchronously: a `.then` would wait for the GL set-up below (measured 0.5 s before
// the viewpoints request went out on SwiftShader).
const early = !state.share && !state.ws && state.ds.length
  ? (state.pos ? Promise.resolve(null) : fetchViewpoints(state.ds)).then((places) => ({ got: { ids: state.ds } as Awaited<ReturnType<typeof datasets>>, places }))
  : datasets().then(async (got) => ({ got, places: state.pos || !got.ids.length ? null : await fetchViewpoints(got.ids) }));
early.catch(() => {}); // open() reports it
let viewer: ThinViewer | null = null;
let display: PanoramaDisplay | null = null;
try {
  display = new PanoramaDisplay(canvas, () => viewer!.look());
  viewer = new ThinViewer(state, display);
} catch (e) { showError(errorOf(e)); }

const annotations = new AnnotationLayer(root, (p) => viewer?.project(p) ?? [0, 0, 2]);
root.insertBefore(annotations.root, status);
const sheet = new PointSheet(root);
const map = new MiniMap(root, (p) => move(p));

/** Point payload requests seen by this page (must stay 0: the server draws the points). */
let payloadRequests = 0;
new PerformanceObserver((list) => {
  for (const e of list.getEntries()) if (new URL(e.name, location.href).pathname.includes('/nodes/')) payloadRequests++;
}).observe({ type: 'resource', buffered: true });
performance.setResourceTimingBufferSize?.(10_000);

/** Runs a move and shows what went wrong (a move superseded by a later one is no error); rejects as the move did. */
const moveOrThrow = (p: V3): Promise<void> => {
  if (!viewer) return Promise.resolve();
  sheet.hide();
  return viewer.goTo(p).then(() => showError(null), (e: Error) => { if (e.name !== 'AbortError') showError(e.message); throw e; });
};
/** The same for the page's own buttons and taps: what went wrong is on screen already. */
const move = (p: V3): Promise<void> => moveOrThrow(p).catch(() => {});

if (viewer) {
  const v = viewer;
  v.onChange = () => { annotations.update(); map.update(v.state.pos, v.look()); };
  display!.onFrame = () => annotations.update();
  v.onError = (m) => showError(m);
  v.onBusy = (b) => { status.hidden = !b; };
  new ResizeObserver(() => v.scheduleUpgrade()).observe(canvas);
  const input = attachInput(canvas, {
    look: () => v.look(),
    setLook: (l) => v.setLook(l),
    tap: (x, y) => { v.pickAt(x, y).then((p) => sheet.show(p), (e: Error) => showError(e.message)); },
    doubleTap: () => walk.click(),
  });
  walk.addEventListener('click', () => {
    walk.disabled = true;
    v.walkForward().then(() => showError(null), (e: Error) => { if (e.name !== 'AbortError') showError(e.message); })
      .finally(() => { walk.disabled = false; });
  });
  motion.addEventListener('click', () => {
    input.orientation.toggle().then((on) => motion.setAttribute('aria-pressed', String(on)), (e: Error) => showError(e.message));
  });
}

/** The datasets the hash names: a share link's or a workspace's (and its elements), else `ds=`. */
async function datasets() {
  const got = await linkDatasets(state);
  if (!got) throw new Error('Name a dataset (#ds=<id>) or a workspace (#ws=<id>) in the address');
  return got;
}

async function open(): Promise<void> {
  if (!viewer) return;
  const { got, places } = await early;
  if (!got.ids.length) throw new Error('The workspace has no datasets');
  viewer.datasets = got.ids;
  if (got.workspace) {
    const w = got.workspace;
    workspaceStyle(state.style, w.renderConfig);
    annotations.set(w.elements);
    followWorkspace(w.id, w.changeSeq, (ev) => { annotations.apply(ev); annotations.update(); }, (end) => showError(accessEndedLine(end)));
  }
  // The first image needs a position: the link's, else the first viewpoint (the grid is the map's too).
  if (places) { viewer.places = places; map.set(places); }
  const start = state.pos ?? places?.viewpoints[0]?.position;
  if (!start) throw new Error('No viewpoint: the datasets hold no points to stand on');
  await moveOrThrow(start);
  // after the first image (a move that worked clears the message line)
  if (problems.length) showError(`Left out of the address: ${problems.join('; ')}`);
  if (!places) viewer.loadViewpoints().then((p) => { map.set(p); map.update(viewer!.state.pos, viewer!.look()); }, (e: Error) => showError(e.message));
}

// A link pasted into this tab (the hash changed by hand, not by our replaceState): open it afresh.
window.addEventListener('hashchange', () => location.reload());

const ready = open().catch((e: unknown) => { if ((e as Error)?.name !== 'AbortError') showError(errorOf(e)); });

const hook = {
  ready,
  view: () => ({ position: viewer?.state.pos ?? null, heading: state.heading, pitch: state.pitch, fov: state.fov }),
  /** The /api/panoramas request of the image on screen (absolute URL), and the content-addressed one it led to. */
  panoramaUrl: () => viewer?.shown?.request ?? null,
  imageUrl: () => viewer?.shown?.url ?? null,
  shownSize: () => (viewer?.shown ? [viewer.shown.width, viewer.shown.height] : null),
  lastPick: () => viewer?.lastPick,
  loadedImages: () => viewer?.loadedImages ?? 0,
  pointPayloadRequests: () => payloadRequests,
  /** performance.now() (ms since navigation) when the first image was on screen. */
  firstImageMs: () => viewer?.firstImageAt ?? null,
  scriptStartMs: () => scriptStart,
  error: () => errorText,
  datasets: () => viewer?.datasets.slice() ?? [],
  viewpoints: () => viewer?.places ?? null,
  /** Map CSS pixel of a world position, relative to the map canvas. */
  mapPixel: (p: V3) => map.mapPixel(p),
  /** The panorama pixel under a CSS pixel of the canvas (what a tap sends to the pick API). */
  pixelAt: (x: number, y: number) => viewer?.pixelAt(x, y) ?? null,
  /** Screen position of a world point on the panorama on screen ([x, y, 0]; z = 2 where not shown). */
  project: (p: V3) => viewer?.project(p) ?? [0, 0, 2],
  setLook: (l: { heading?: number; pitch?: number; fov?: number }) => viewer?.setLook(l),
  /** Moves there (and turns to `heading`); resolves when the full panorama is on screen, `ms` from the call. */
  goTo: async (position: V3, heading?: number): Promise<{ ms: number }> => {
    const t0 = performance.now();
    if (heading !== undefined) viewer?.setLook({ heading });
    await moveOrThrow(position);
    await new Promise((r) => requestAnimationFrame(r));
    return { ms: performance.now() - t0 };
  },
};
(window as unknown as { __vantage: { thin: typeof hook } }).__vantage = { thin: hook };
