/**
 * The headset viewer: an immersive-vr session through three.js's WebXRManager showing a server-rendered ODS
 * panorama one half per eye, controller-ray picks through the server's id buffer, and teleports between the
 * server's viewpoints. three.js only shows images here: every point is drawn by the server.
 */
import * as THREE from 'three';
import { DEFAULT_IPD, type PanoramaView } from '@vantage/panorama/projection';
import type { Vec3 } from '../api.ts';
import { panoramaUrl, viewSearch, type PanoramaLink } from '../panorama/link.ts';
import { fetchPick, fetchViewpoints, type PickedPoint, type Viewpoint } from '../panorama/requests.ts';
import { EquirectLayerView, EyeSpheres, layersAvailable, loadPanorama, type Panorama } from './panorama.ts';
import { TextPanel, pickLines } from './panel.ts';
import { leftEyePixel, worldToXr, xrToWorld } from './frame.ts';
import { readEyeSamples, type EyeSamples } from './samples.ts';

/** A teleport goes to the nearest viewpoint within this angle (degrees) of where the controller points. */
const TELEPORT_CONE = 60;

export class XrViewer {
  readonly renderer: THREE.WebGLRenderer;
  private scene = new THREE.Scene();
  private camera = new THREE.PerspectiveCamera(90, 1, 0.05, 500);
  private spheres = new EyeSpheres();
  private panel = new TextPanel();
  private layerView: EquirectLayerView | null = null;
  private viewpoints: Viewpoint[] | null = null;
  private loading: AbortController | null = null;
  private samplesWanted = false;
  private samples: EyeSamples | null = null;

  datasets: string[] = [];
  position: Vec3 | null = null;
  panorama: Panorama | null = null;
  session: XRSession | null = null;
  /** 'layer': an equirect composition layer; 'spheres': the two eye spheres; null before a session. */
  path: 'layer' | 'spheres' | null = null;
  lastPick: { u: number; v: number; point: PickedPoint | null } | null = null;
  loadedPanoramas = 0;
  error: string | null = null;
  onMessage: (text: string | null) => void = () => {};

  constructor(container: HTMLElement, private hash: PanoramaLink) {
    // no MSAA: the scene is a textured sphere and one panel; a weak headset's fill rate goes to the panorama
    this.renderer = new THREE.WebGLRenderer({ antialias: false, alpha: true });
    this.renderer.outputColorSpace = THREE.LinearSRGBColorSpace;
    this.renderer.setClearColor(0x000000, 0);
    this.renderer.setPixelRatio(Math.min(2, devicePixelRatio));
    this.renderer.xr.enabled = true;
    this.renderer.xr.setReferenceSpaceType('local-floor');
    container.appendChild(this.renderer.domElement);
    // the flat preview before a session shows the left eye (layer 1); XR eye cameras take 1 or 2 each
    this.camera.layers.enable(1);
    this.scene.add(this.spheres.group, this.panel.mesh);
    this.addControllers();
    const resize = () => {
      if (this.renderer.xr.isPresenting) return;
      const w = container.clientWidth || innerWidth, h = container.clientHeight || innerHeight;
      this.renderer.setSize(w, h, false);
      this.camera.aspect = w / h; this.camera.updateProjectionMatrix();
      this.renderer.render(this.scene, this.camera);
    };
    addEventListener('resize', resize);
    resize();
    this.renderer.setAnimationLoop((_t, frame) => this.frame(frame));
  }

  get heading(): number { return this.hash.heading; }

  /** The view the current panorama was asked with (projection.ts's terms). */
  view(p: Panorama = this.panorama!): PanoramaView {
    const ipd = this.hash.style.ipd !== undefined ? Number(this.hash.style.ipd) : DEFAULT_IPD;
    return { projection: 'ods', width: p.width, height: p.height, position: this.position!, heading: this.heading, ipd };
  }

  /** The view parameters at a position (default: the shown panorama's, what picks must be asked with). */
  private search(at: Vec3 = this.position!): string {
    return viewSearch({ datasets: this.datasets, position: at, heading: this.heading, projection: 'ods', style: this.hash.style });
  }

  /** Datasets and the first viewpoint, then its panorama (shown in the flat preview until a session starts). */
  async open(datasets: string[]): Promise<void> {
    this.datasets = datasets;
    let at = this.hash.pos;
    if (!at) {
      const vps = await this.loadViewpoints();
      const b = this.viewpointBounds!;
      const cx = (b[0] + b[2]) / 2, cy = (b[1] + b[3]) / 2;
      const near = vps.reduce<Viewpoint | null>((a, v) => (!a || Math.hypot(v.position[0] - cx, v.position[1] - cy) < Math.hypot(a.position[0] - cx, a.position[1] - cy) ? v : a), null);
      if (!near) throw new Error('viewpoints: the server found no place to stand in these datasets');
      at = near.position;
    }
    await this.goTo(at);
  }

  private viewpointBounds: [number, number, number, number] | null = null;
  private async loadViewpoints(): Promise<Viewpoint[]> {
    if (this.viewpoints) return this.viewpoints;
    const r = await fetchViewpoints(this.datasets);
    this.viewpointBounds = r.bounds;
    this.viewpoints = r.viewpoints;
    return r.viewpoints;
  }

  /**
   * Load the panorama at `position`; the one on screen stays until the new one is decoded, and `position`
   * (what picks are asked with) stays the shown one's until then.
   */
  async goTo(position: Vec3): Promise<void> {
    this.loading?.abort();
    const ctrl = new AbortController();
    this.loading = ctrl;
    let p: Panorama;
    try {
      p = await loadPanorama(panoramaUrl(this.search(position)), ctrl.signal);
    } catch (e) {
      if (ctrl.signal.aborted) return;
      throw e;
    } finally {
      if (this.loading === ctrl) this.loading = null;
    }
    if (ctrl.signal.aborted) { p.bitmap.close(); return; }
    const old = this.panorama;
    this.panorama = p;
    this.position = position;
    this.spheres.show(p);
    this.layerView?.show(p);
    old?.bitmap.close();
    this.loadedPanoramas++;
    this.panel.hide();
    if (!this.renderer.xr.isPresenting) this.renderer.render(this.scene, this.camera);
  }

  async enter(): Promise<void> {
    if (!navigator.xr) throw new Error('WebXR is not available in this browser');
    const session = await navigator.xr.requestSession('immersive-vr', { optionalFeatures: ['local-floor', 'layers'] });
    await this.renderer.xr.setSession(session);
    this.session = session;
    session.addEventListener('end', () => {
      this.session = null; this.path = null; this.layerView = null; this.spheres.group.visible = true;
      this.renderer.render(this.scene, this.camera);
    });
    this.path = this.tryLayer(session) ? 'layer' : 'spheres';
    this.spheres.group.visible = this.path === 'spheres';
  }

  /**
   * The equirect layer under three.js's projection layer (three.js makes one when the browser has layers).
   * A browser that has the API but did not grant 'layers' refuses to make the layer (in the first frame):
   * then the spheres (`layerFailed`).
   */
  private tryLayer(session: XRSession): boolean {
    const base = this.renderer.xr.getBaseLayer() as object | null;
    if (!layersAvailable() || !base || !('textureWidth' in base)) return false;
    const gl = this.renderer.getContext() as WebGL2RenderingContext;
    this.layerView = new EquirectLayerView(this.renderer.xr.getBinding(), this.renderer.xr.getReferenceSpace()!, gl,
      (l) => { session.updateRenderState({ layers: [...l, this.renderer.xr.getBaseLayer() as XRLayer] } as XRRenderStateInit); this.renderer.resetState(); });
    if (this.panorama) this.layerView.show(this.panorama);
    return true;
  }

  private layerFailed(e: unknown): void {
    console.warn(`WebXR layers: no equirect layer (${(e as Error).message}); showing the panorama on spheres`);
    this.layerView = null;
    this.path = 'spheres';
    this.spheres.group.visible = true;
    this.renderer.resetState();
  }

  /** Test hook: the samples of the last frame drawn after this was last asked (null until then). */
  eyeSamples(): EyeSamples | null {
    this.samplesWanted = true;
    return this.samples;
  }

  private frame(frame: XRFrame | undefined): void {
    if (!this.renderer.xr.isPresenting) return;
    // the panorama is at infinity: the spheres go where the head is
    this.spheres.group.position.copy(this.renderer.xr.getCamera().position);
    if (frame && this.layerView) {
      try { this.layerView.frame(frame); } catch (e) { this.layerFailed(e); }
    }
    this.renderer.render(this.scene, this.camera);
    if (this.samplesWanted && this.panorama && (this.path === 'spheres' || this.layerView?.layer)) {
      this.samplesWanted = false;
      const gl = this.renderer.getContext() as WebGL2RenderingContext;
      // (a microtask runs before the next frame moves these cameras)
      const cams = this.renderer.xr.getCamera().cameras as THREE.PerspectiveCamera[];
      const url = this.path === 'layer' ? this.layerView!.shown : this.panorama.url;
      const read = (fb: WebGLFramebuffer | null) => { this.samples = readEyeSamples(gl, fb, cams, this.heading, url); };
      // Spheres: the eyes are in the frame's framebuffer now. A layer is composited after this callback: an
      // emulator that composites into the page's canvas (iwer's layers polyfill) has done so by the next microtask.
      if (this.path === 'spheres') read(this.session?.renderState.baseLayer?.framebuffer ?? null);
      else queueMicrotask(() => read(null));
    }
  }

  private addControllers(): void {
    const geom = new THREE.BufferGeometry().setFromPoints([new THREE.Vector3(0, 0, 0), new THREE.Vector3(0, 0, -3)]);
    for (const i of [0, 1]) {
      const c = this.renderer.xr.getController(i);
      c.add(new THREE.Line(geom, new THREE.LineBasicMaterial({ color: 0xffd54a })));
      c.addEventListener('select', () => { void this.run(this.pick(this.rayOf(c))); });
      c.addEventListener('squeeze', () => { void this.run(this.teleport(this.rayOf(c))); });
      this.scene.add(c);
    }
  }

  private rayOf(c: THREE.Object3D): THREE.Vector3 {
    c.updateMatrixWorld(true);
    return new THREE.Vector3(0, 0, -1).transformDirection(c.matrixWorld);
  }

  private async run(p: Promise<unknown>): Promise<void> {
    try { await p; this.error = null; this.onMessage(null); } catch (e) {
      this.error = (e as Error).message;
      this.onMessage(this.error);
      this.showPanel([this.error], new THREE.Vector3(0, 0, -1));
    }
  }

  private showPanel(lines: string[], dir: THREE.Vector3): void {
    this.panel.show(lines);
    this.panel.place(this.renderer.xr.getCamera().position.clone(), dir);
  }

  /** The controller ray's direction → the left-eye pixel for it → the server's id buffer → the panel. */
  async pick(dirXr: THREE.Vector3): Promise<void> {
    if (!this.panorama || !this.position) return;
    const view = this.view();
    const px = leftEyePixel(view, xrToWorld([dirXr.x, dirXr.y, dirXr.z], this.heading));
    const point = await fetchPick(this.search(), px.u, px.v);
    this.lastPick = { u: px.u, v: px.v, point };
    this.showPanel(pickLines(point), dirXr);
  }

  /** To the nearest other viewpoint where the controller points (else the nearest one); its panorama streams in. */
  async teleport(dirXr: THREE.Vector3): Promise<void> {
    if (!this.position) return;
    const vps = await this.loadViewpoints();
    const w = xrToWorld([dirXr.x, dirXr.y, dirXr.z], this.heading);
    const here = this.position;
    const others = vps.filter((v) => Math.hypot(v.position[0] - here[0], v.position[1] - here[1]) > 0.5);
    if (!others.length) throw new Error('No other viewpoint to go to');
    const dist = (v: Viewpoint) => Math.hypot(v.position[0] - here[0], v.position[1] - here[1]);
    const ahead = others.filter((v) => {
      const dx = v.position[0] - here[0], dy = v.position[1] - here[1];
      const cos = (dx * w[0] + dy * w[1]) / (Math.hypot(dx, dy) * (Math.hypot(w[0], w[1]) || 1));
      return cos >= Math.cos(TELEPORT_CONE * Math.PI / 180);
    });
    const next = (ahead.length ? ahead : others).reduce((a, b) => (dist(b) < dist(a) ? b : a));
    await this.goTo(next.position);
  }

  /** For the test hook: what the panel in the scene says (null when hidden). */
  panelLines(): string[] | null { return this.panel.mesh.visible ? [...this.panel.lines] : null; }

  /** For the test hook: a world direction in the XR frame (where to point a controller). */
  xrDirection(world: Vec3): Vec3 { return worldToXr(world, this.heading); }
}
