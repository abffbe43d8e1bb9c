/**
 * The phone viewer's state and what it asks the server: where the user stands and looks, the panorama on
 * screen (what picks and labels are measured against), progressive loading (a small image first, then one
 * sized to the screen), picks, walking, and the hash.
 */
import { headingAxes, pixelRay, projectPoint, type PanoramaView } from '@vantage/panorama/projection';
import { panoramaUrl, viewSearch, wrap360 } from '../panorama/link.ts';
import { ApiError, fetchPanorama, fetchPick, fetchViewpoints, type PickedPoint, type Viewpoints } from '../panorama/requests.ts';
import { directionToScreen, panoramaWidth, screenRay, type Look, type V3 } from './camera.ts';
import type { PanoramaDisplay } from './display.ts';
import { formatHash, type ThinState } from './hash.ts';

/** The fast first image: 1024 × 512 (0.5 M pixels, a few tenths of a second to render and ~100 kB of JPEG). */
const SMALL_WIDTH = 1024;
/** Largest panorama asked for (16 M pixels ÷ 2 of the API's limit; the texture most phones take). */
const MAX_WIDTH = 4096;

/** A panorama on screen: the query it answered (`search`, what its picks are asked with) and its size. */
interface Shown { position: V3; width: number; height: number; search: string; request: string; url: string }

export class ThinViewer {
  datasets: string[] = [];
  /** The viewpoints of the datasets (bounds and grid), once known. */
  places: Viewpoints | null = null;
  shown: Shown | null = null;
  lastPick: PickedPoint | null | undefined = undefined;
  loadedImages = 0;
  /** performance.now() of the first image on screen. */
  firstImageAt: number | null = null;
  /** Called when anything the overlays show changed (look, panorama, position). */
  onChange: () => void = () => {};
  onError: (message: string) => void = () => {};
  onBusy: (busy: boolean) => void = () => {};
  private loading: { ctrl: AbortController; position: V3 } | null = null;
  private upgrading: AbortController | null = null;
  private hashTimer = 0;
  private upgradeTimer = 0;

  constructor(readonly state: ThinState, readonly display: PanoramaDisplay) {}

  look(): Look { return { heading: this.state.heading, pitch: this.state.pitch, fov: this.state.fov }; }

  setLook(l: Partial<Look>): void {
    if (l.heading !== undefined) this.state.heading = wrap360(l.heading);
    if (l.pitch !== undefined) this.state.pitch = l.pitch;
    if (l.fov !== undefined && l.fov !== this.state.fov) { this.state.fov = l.fov; this.scheduleUpgrade(); }
    this.display.draw();
    this.writeHashSoon();
    this.onChange();
  }

  /** The panorama width that matches the screen now. */
  wantedWidth(): number {
    const c = this.display.canvas;
    return panoramaWidth(this.look(), c.clientHeight || 1, window.devicePixelRatio || 1, SMALL_WIDTH, Math.min(MAX_WIDTH, this.display.maxTexture));
  }

  /** The view (projection.ts) of the panorama on screen. */
  shownView(): PanoramaView | null {
    const s = this.shown;
    return s ? { projection: 'equirect', width: s.width, height: s.height, position: s.position, heading: 0, ipd: 0 } : null;
  }

  /**
   * Goes to a position: a small panorama first, then the one sized to the screen (both asked at once: the
   * server renders them in turn). The old image stays until the new one is decoded. Resolves when the full
   * one is on screen; a later move makes it reject (AbortError).
   */
  async goTo(position: V3): Promise<void> {
    this.loading?.ctrl.abort();
    this.upgrading?.abort();
    const ctrl = new AbortController();
    this.loading = { ctrl, position };
    this.state.pos = position;
    this.writeHashSoon();
    this.onChange();
    this.onBusy(true);
    const full = this.wantedWidth();
    const sizes = full > SMALL_WIDTH ? [SMALL_WIDTH, full] : [full];
    let rank = -1;
    try {
      await Promise.all(sizes.map(async (w, i) => {
        const search = this.search(position, w), request = panoramaUrl(search);
        const got = await fetchPanorama(request, ctrl.signal);
        if (ctrl.signal.aborted || i < rank) { got.image.close(); return; }
        rank = i;
        this.put(got.image, { position, width: w, height: w / 2, search, request, url: got.url });
      }));
    } catch (e) {
      if (ctrl.signal.aborted) throw e;
      ctrl.abort(); // the other size is of no use either
      throw e;
    } finally {
      if (this.loading?.ctrl === ctrl) { this.loading = null; this.onBusy(false); }
    }
  }

  /** A mono equirect panorama `width` wide at `position`, heading 0 (the client turns the image). */
  private search(position: V3, width: number): string {
    return viewSearch({ datasets: this.datasets, position, heading: 0, projection: 'equirect', width, height: width / 2, style: this.state.style });
  }

  private put(image: ImageBitmap, s: Shown): void {
    this.display.show(image, 0);
    image.close();
    this.shown = s;
    this.loadedImages++;
    this.firstImageAt ??= performance.now();
    this.onChange();
  }

  /** After a zoom (or a resize), a sharper panorama of the same place when the screen now needs one. */
  scheduleUpgrade(): void {
    clearTimeout(this.upgradeTimer);
    this.upgradeTimer = window.setTimeout(() => {
      const s = this.shown, w = this.wantedWidth();
      if (!s || this.loading || w <= s.width) return;
      this.upgrading?.abort();
      const ctrl = new AbortController();
      this.upgrading = ctrl;
      const search = this.search(s.position, w), request = panoramaUrl(search);
      fetchPanorama(request, ctrl.signal).then((got) => {
        if (ctrl.signal.aborted || this.shown?.position !== s.position) { got.image.close(); return; }
        this.put(got.image, { position: s.position, width: w, height: w / 2, search, request, url: got.url });
      }).catch((e: Error) => { if (!ctrl.signal.aborted) this.onError(e.message); });
    }, 350);
  }

  /** The panorama pixel (column u, row v; x, y its fractional position) under CSS pixel (x, y) of the canvas, by the projection rules. */
  pixelAt(x: number, y: number): { u: number; v: number; x: number; y: number } | null {
    const view = this.shownView();
    if (!view) return null;
    const c = this.display.canvas;
    const d = screenRay(this.look(), c.clientWidth, c.clientHeight, x, y);
    const p = view.position;
    const hit = projectPoint(view, [p[0] + d[0], p[1] + d[1], p[2] + d[2]])[0];
    if (!hit) return null;
    return { u: Math.min(view.width - 1, Math.max(0, Math.floor(hit.x))), v: Math.min(view.height - 1, Math.max(0, Math.floor(hit.y))), x: hit.x, y: hit.y };
  }

  /** Picks the point under CSS pixel (x, y): the pick API on the panorama on screen. */
  async pickAt(x: number, y: number): Promise<PickedPoint | null> {
    const px = this.pixelAt(x, y);
    if (!px || !this.shown) return null;
    const p = await fetchPick(this.shown.search, px.u, px.v);
    this.lastPick = p;
    return p;
  }

  /** Screen position (CSS px) of a world point on the panorama on screen: [x, y, 0] in front, z = 2 when not shown. */
  project(p: V3): [number, number, number] {
    const view = this.shownView();
    if (!view) return [0, 0, 2];
    const hit = projectPoint(view, p)[0];
    if (!hit) return [0, 0, 2];
    const c = this.display.canvas;
    const s = directionToScreen(this.look(), c.clientWidth, c.clientHeight, pixelRay(view, hit.x, hit.y).direction);
    return s ? [s[0], s[1], 0] : [0, 0, 2];
  }

  /** The viewpoint grid of the datasets (bounds, positions). */
  async loadViewpoints(): Promise<Viewpoints> {
    this.places = await fetchViewpoints(this.datasets);
    return this.places;
  }

  /**
   * One step along the heading: half the viewpoint grid's spacing (so a step or two reaches the next dot on
   * the map whatever the scene's size), the ground height there from the server.
   */
  stepLength(): number {
    const v = this.places?.viewpoints ?? [];
    if (v.length < 2) return 5;
    const a = v[0].position;
    let best = Infinity;
    for (const w of v.slice(1, 400)) { const d = Math.hypot(w.position[0] - a[0], w.position[1] - a[1]); if (d > 1e-6 && d < best) best = d; }
    return Number.isFinite(best) ? Math.max(1, best / 2) : 5;
  }

  async walkForward(): Promise<void> {
    const from = this.state.pos;
    if (!from) return;
    const { f } = headingAxes(this.state.heading), s = this.stepLength();
    const x = from[0] + f[0] * s, y = from[1] + f[1] * s;
    // Beyond the data the server answers 400 (the position must lie near some dataset): the user reads that as "no further".
    const got = await fetchViewpoints(this.datasets, [x, y]).catch((e: unknown) => {
      throw e instanceof ApiError && e.status === 400 ? new ApiError(400, e.code, `No data ahead to walk to (${e.message})`) : e;
    });
    if (!got.viewpoints.length) throw new ApiError(400, 'no_ground', 'No data ahead to walk to: no points to stand on there');
    await this.goTo(got.viewpoints[0].position);
  }

  writeHashSoon(): void {
    clearTimeout(this.hashTimer);
    this.hashTimer = window.setTimeout(() => history.replaceState(null, '', formatHash(this.state)), 250);
  }
}
