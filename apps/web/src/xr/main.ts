/**
 * /xr: the WebXR headset viewer of server-rendered ODS panoramas. Without an immersive-vr device it says so
 * and sends the browser to the phone viewer (/thin) with the same hash.
 */
import { STYLE_PARAMS } from '@vantage/panorama/names';
import { listDatasets } from '../api.ts';
import { parseLink, thinUrl, type PanoramaLink } from '../panorama/link.ts';
import { linkDatasets, workspaceStyle } from '../panorama/requests.ts';
import { XrViewer } from './viewer.ts';
import type { EyeSamples } from './samples.ts';

/** How long the "no headset" message stays before the phone viewer opens (long enough to read it). */
const FALLBACK_MS = 2500;
/** isSessionSupported with no runtime answers at once; one that never answers is taken as "no". */
const SUPPORT_TIMEOUT_MS = 4000;

export interface XrHook {
  ready: Promise<void>;
  supported(): boolean; session(): boolean;
  eyeSamples(): EyeSamples | null; lastPick(): unknown; viewpoint(): [number, number, number] | null;
  /** Added: 'layer' | 'spheres' | null (which way the panorama is shown), the panorama's URL, panoramas decoded, the error shown. */
  path(): 'layer' | 'spheres' | null; panoramaUrl(): string | null; loadedPanoramas(): number; error(): string | null;
  /** Added: the panorama's heading (degrees) and a world direction in the XR frame (to aim a controller). */
  heading(): number; xrDirection(world: [number, number, number]): [number, number, number] | null;
  /** Added: the lines of the text panel in the scene when it is shown, else null. */
  panel(): string[] | null;
}

const $ = <T extends HTMLElement>(id: string) => document.getElementById(id) as T;
const status = $<HTMLParagraphElement>('xr-status'), button = $<HTMLButtonElement>('xr-enter'), link = $<HTMLAnchorElement>('xr-thin');

function say(text: string | null, isError = false): void {
  status.textContent = text ?? '';
  status.hidden = !text;
  status.classList.toggle('error', isError);
}

async function xrSupported(): Promise<boolean> {
  if (!navigator.xr) return false;
  const timeout = new Promise<boolean>((r) => setTimeout(() => r(false), SUPPORT_TIMEOUT_MS));
  return Promise.race([navigator.xr.isSessionSupported('immersive-vr').catch(() => false), timeout]);
}

/** The hash's parameters this page passes to the API: the style names, and the image's size. */
const XR_PARAMS = [...STYLE_PARAMS, 'width', 'height'] as const;

/** The link's datasets (a workspace's style where the link sets none), else the store's first. */
async function datasetsOf(h: PanoramaLink): Promise<string[]> {
  const got = await linkDatasets(h);
  if (got) { if (got.workspace) workspaceStyle(h.style, got.workspace.renderConfig); return got.ids; }
  const all = await listDatasets();
  if (!all.length) throw new Error('This server has no dataset you can see');
  return [all[0].id];
}

let supported = false;
let viewer: XrViewer | null = null;
let error: string | null = null;

async function start(): Promise<void> {
  const raw = location.hash;
  link.href = thinUrl(raw);
  const { link: hash, problems } = parseLink(raw, XR_PARAMS);
  if (problems.length) { error = `This link is not valid: ${problems.join('; ')}`; say(error, true); link.hidden = false; return; }
  supported = await xrSupported();
  if (!supported) {
    say(navigator.xr ? 'No VR headset found. Opening the phone viewer…' : 'This browser has no WebXR (no VR headset). Opening the phone viewer…');
    link.hidden = false;
    setTimeout(() => location.assign(thinUrl(raw)), FALLBACK_MS);
    return;
  }
  viewer = new XrViewer($('xr-view'), hash);
  viewer.onMessage = (m) => { if (m) say(m, true); };
  button.hidden = false; button.disabled = true;
  say('Loading the panorama…');
  try {
    const datasets = await datasetsOf(hash);
    if (hash.share) document.title = 'Shared view – Vantage headset viewer';
    await viewer.open(datasets);
  } catch (e) {
    error = (e as Error).message; say(error, true); link.hidden = false; return;
  }
  say('Put on the headset and press Enter VR. Trigger: show the point there. Grip: go to the next viewpoint.');
  button.disabled = false;
  button.onclick = () => {
    button.disabled = true;
    viewer!.enter().then(() => {
      say('In VR');
      viewer!.session!.addEventListener('end', () => { button.disabled = false; say('Left VR. Press Enter VR to go back.'); });
    }).catch((e: Error) => { button.disabled = false; say(`Could not start VR: ${e.message}`, true); });
  };
}

const ready = start().catch((e: Error) => { error = e.message; say(`Something went wrong: ${e.message}`, true); });

const hook: XrHook = {
  ready,
  supported: () => supported,
  session: () => !!viewer?.session,
  eyeSamples: () => viewer?.eyeSamples() ?? null,
  lastPick: () => viewer?.lastPick ?? null,
  viewpoint: () => viewer?.position ?? null,
  path: () => viewer?.path ?? null,
  panoramaUrl: () => viewer?.panorama?.url ?? null,
  loadedPanoramas: () => viewer?.loadedPanoramas ?? 0,
  error: () => error ?? viewer?.error ?? null,
  heading: () => viewer?.heading ?? 0,
  xrDirection: (w) => viewer?.xrDirection(w) ?? null,
  panel: () => viewer?.panelLines() ?? null,
};
const w = window as unknown as { __vantage?: Record<string, unknown> };
w.__vantage = { ...(w.__vantage ?? {}), xr: hook };
