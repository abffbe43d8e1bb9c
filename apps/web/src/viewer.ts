/** The viewer: renderer, camera, one point cloud, render-on-demand loop, EDL, view state. */
import * as THREE from 'three';
import { AnnotationLayer } from './annotations.ts';
import { accessEndedLine, auth, followWorkspace, getDataset, getRegions, getWorkspace, listDatasets, openShare, selectableAttributes, type DatasetInfo, type SharedWorkspace, type Vec3 } from './api.ts';
import { HeightGrid, regionOutlines, type RegionOutline } from './core/regions.ts';
import { Navigation } from './controls.ts';
import { EyeDomeLighting } from './edl.ts';
import { PointMaterial, SIZE_MODES, STYLES } from './material.ts';
import { DecoderPool } from './core/decoder-pool.ts';
import { PRESETS, defaultValueRange, formatView, parseView, viewFromRenderConfig, type PresetName, type ViewState } from './state.ts';
import { PointCloud } from './three/pointcloud.ts';
import { RegionOutlines } from './three/regions.ts';

THREE.ColorManagement.enabled = false;

export const BACKGROUND = new THREE.Color(0x16181d);

export interface Stats {
  pointsDrawn: number; nodesDrawn: number; nodesLoaded: number; maxLevelDrawn: number; memoryBytes: number;
  frameMs: number; renderMs: number; requests: number; inFlight: number; bytesReceived: number; frames: number; settled: boolean; firstFrameMs: number;
}

export class Viewer {
  readonly renderer: THREE.WebGLRenderer;
  readonly scene = new THREE.Scene();
  /** Drawn after the points (and EDL), without depth test: the change-region outlines. */
  readonly overlay = new THREE.Scene();
  readonly regions = new RegionOutlines();
  /** The regions shown (layer@version), their outlines, and the loaded-node count they were draped over. */
  private regionsKey: string | null = null;
  private regionList: RegionOutline[] = [];
  private drapedAt = -1;
  regionsError: string | null = null;
  readonly camera = new THREE.PerspectiveCamera(60, 1, 0.1, 10000);
  readonly nav: Navigation;
  readonly material = new PointMaterial();
  readonly edl = new EyeDomeLighting();
  readonly pool = new DecoderPool(Math.max(2, Math.min(4, (navigator.hardwareConcurrency || 4) - 1)));
  cloud?: PointCloud;
  view: ViewState;
  private dirty = true;
  private lastMatrix = new THREE.Matrix4();
  private lastTime = performance.now();
  frameMs = 0;
  renderMs = 0;
  frames = 0;
  /** performance.now() of the first frame that drew the root. */
  firstFrameMs = 0;
  readonly ready: Promise<void>;
  private resolveReady!: () => void;
  private idleWaiters: (() => void)[] = [];
  private urlTimer = 0;
  private cameraPlaced = false;
  private lastRender = 0;
  private lastInteraction = 0;
  onFrame: () => void = () => {};
  /** A line the user should read (the workspace's live updates stopped, and why); `detail` is the server's word. */
  onNotice: (line: string, detail: string) => void = () => {};

  constructor(readonly container: HTMLElement) {
    this.view = parseView(location.hash);
    this.ready = new Promise((r) => (this.resolveReady = r));
    this.renderer = new THREE.WebGLRenderer({ antialias: false, powerPreference: 'high-performance' });
    this.renderer.setPixelRatio(Math.min(window.devicePixelRatio, 2));
    this.renderer.autoClear = true;
    container.appendChild(this.renderer.domElement);
    this.camera.up.set(0, 0, 1);
    this.overlay.matrixAutoUpdate = false;
    this.overlay.add(this.regions.group);
    this.nav = new Navigation(this.camera, this.renderer.domElement);
    this.nav.orbit.addEventListener('change', () => this.invalidate());
    this.scene.matrixAutoUpdate = false;
    new ResizeObserver(() => this.resize()).observe(container);
    this.resize();
    window.addEventListener('hashchange', () => { if (location.hash !== formatView(this.view)) this.applyView(parseView(location.hash), true); });
    requestAnimationFrame(this.tick);
  }

  /** The workspace a share link in the URL shows, when there is one, and its annotations and measurements. */
  workspace: SharedWorkspace | null = null;
  annotations: AnnotationLayer | null = null;

  async open(): Promise<void> {
    if (this.view.share) {
      auth.share = this.view.share;
      this.workspace = await openShare(this.view.share);
      // As the owner left it: the workspace's render configuration, its first dataset.
      this.view = viewFromRenderConfig(this.view, this.workspace.workspace.renderConfig);
      this.view.ds ??= this.workspace.workspace.datasets[0] ?? null;
      document.title = `${this.workspace.workspace.name} – Vantage`;
      const full = await getWorkspace(this.workspace.workspace.id);
      this.annotations = new AnnotationLayer(this.container, (p) => this.project(p));
      this.annotations.set(full.elements);
      this.onFrame = () => this.annotations?.update();
      // Live: what others change in the workspace shows up here within a second, until the link or session ends.
      followWorkspace(full.id, full.changeSeq, (ev) => { this.annotations?.apply(ev); this.invalidate(); },
        (end) => this.onNotice(accessEndedLine(end), end.message));
    }
    let id = this.view.ds;
    if (!id) {
      const list = await listDatasets();
      if (!list.length) throw new Error('The store has no datasets');
      id = list[0].id;
      this.view.ds = id;
    }
    const info: DatasetInfo = await getDataset(id);
    const cloud = new PointCloud(info, this.pool, this.material);
    cloud.onChange = () => { this.refreshValueRange(); this.invalidate(); };
    this.cloud = cloud;
    this.scene.add(cloud.group);
    this.material.uniforms.uOriginZ.value = cloud.origin[2];
    this.material.uniforms.uAttScale.value = Math.max(...info.cube.size) / info.gridSize / 8;
    this.nav.speed = Math.max(...info.cube.size) / 10;
    await cloud.init();
    if (this.view.cam) this.setCamera(this.view.cam.slice(0, 3) as Vec3, this.view.cam.slice(3) as Vec3);
    else this.zoomToExtent();
    this.cameraPlaced = true;
    this.applyView(this.view, false);
  }

  /** Apply style / budgets / nav from a view state (camera too when `withCamera`). */
  applyView(v: ViewState, withCamera: boolean): void {
    this.view = { ...v, ds: this.view.ds ?? v.ds };
    const u = this.material.uniforms;
    const info = this.cloud?.info;
    u.uStyle.value = STYLES.indexOf(v.style);
    u.uSizeMode.value = SIZE_MODES.indexOf(v.sizeMode);
    u.uSize.value = v.size;
    u.uRound.value = v.round ? 1 : 0;
    this.material.setRamp(v.ramp);
    this.material.setHiddenClasses(v.hidden);
    const dim = (n: string) => info?.dimensions.find((d) => d.name === n);
    const ir = v.intensityRange ?? [dim('intensity')?.min ?? 0, dim('intensity')?.max ?? 65535];
    u.uIntensityRange.value.set(ir[0], ir[1]);
    const zr = v.elevRange ?? (info ? [info.min[2], info.max[2]] : [0, 1]);
    u.uElevRange.value.set(zr[0], zr[1]);
    if (this.cloud) {
      // Classes from another attribute than the dataset's own (a layer's new classification) come as values.
      // A class attribute this dataset lacks (a link made for another dataset) falls back to its own classes.
      const known = info ? selectableAttributes(info).some((x) => x.name === v.classAttr) : false;
      const classFrom = v.style === 'classification' && v.classAttr !== 'classification' && known ? v.classAttr : null;
      const a = v.style === 'attribute' ? v.attribute : classFrom;
      this.cloud.setValue(a);
      u.uClassFromValue.value = classFrom ? 1 : 0;
      if (a && !classFrom) {
        const base = this.cloud.valueBase(a);
        const r = this.valueRangeOf(a);
        u.uValueRange.value.set(r[0] - base, r[1] - base);
      }
      u.uClip.value = a && !classFrom && v.clip ? 1 : 0;
      this.cloud.setChannel('mask', v.mask);
      u.uMask.value = v.mask ? 1 : 0;
      this.showRegions(v.regions);
    }
    const e = this.edl.material.uniforms;
    e.uStrength.value = v.edlStrength; e.uRadius.value = v.edlRadius;
    this.nav.setMode(v.nav);
    if (withCamera && v.cam) this.setCamera(v.cam.slice(0, 3) as Vec3, v.cam.slice(3) as Vec3);
    this.invalidate();
    this.scheduleUrl();
  }

  update(patch: Partial<ViewState>): void {
    const v = { ...this.view, ...patch };
    if (patch.preset && patch.preset !== 'custom') Object.assign(v, PRESETS[patch.preset as keyof typeof PRESETS]);
    else if (patch.pointBudget !== undefined || patch.memoryMB !== undefined || patch.maxSSE !== undefined) v.preset = 'custom' as PresetName;
    this.applyView(v, !!patch.cam);
  }

  /** Camera from real coordinates. */
  setCamera(pos: Vec3, target: Vec3): void {
    const o = this.cloud?.origin ?? [0, 0, 0];
    this.camera.position.set(pos[0] - o[0], pos[1] - o[1], pos[2] - o[2]);
    this.nav.orbit.target.set(target[0] - o[0], target[1] - o[1], target[2] - o[2]);
    this.camera.lookAt(this.nav.orbit.target);
    this.nav.orbit.update();
    this.invalidate();
  }

  getCamera(): { position: Vec3; target: Vec3 } {
    const o = this.cloud?.origin ?? [0, 0, 0];
    const p = this.camera.position, t = this.nav.orbit.target;
    return { position: [p.x + o[0], p.y + o[1], p.z + o[2]], target: [t.x + o[0], t.y + o[1], t.z + o[2]] };
  }

  zoomToExtent(): void {
    const c = this.cloud; if (!c) return;
    const i = c.info;
    const centre: Vec3 = [(i.min[0] + i.max[0]) / 2, (i.min[1] + i.max[1]) / 2, (i.min[2] + i.max[2]) / 2];
    // frame the footprint (not the bounding sphere): the data fills most of the view
    const r = Math.max(i.max[0] - i.min[0], i.max[1] - i.min[1], (i.max[2] - i.min[2]) * 2) / 2;
    const d = (r / Math.tan(THREE.MathUtils.degToRad(this.camera.fov) / 2)) * Math.max(1, 1.1 / Math.min(1, this.camera.aspect));
    const dir = new THREE.Vector3(0, -0.75, 0.66).normalize().multiplyScalar(d);
    this.setCamera([centre[0] + dir.x, centre[1] + dir.y, centre[2] + dir.z], centre);
  }

  invalidate(): void { this.dirty = true; }

  /**
   * The range the attribute style colours `name` over: the view's, else its recorded min..max — for the
   * diverging ramp symmetric about 0 and, once the root node's values are in, robust to a few extremes.
   */
  valueRangeOf(name: string): [number, number] {
    const v = this.view;
    if (v.valueRange) return v.valueRange;
    const info = this.cloud?.info;
    const d = info ? selectableAttributes(info).find((x) => x.name === name) : undefined;
    return defaultValueRange(d?.min ?? 0, d?.max ?? 1, v.ramp, v.ramp === 'diverging' ? this.cloud?.rootSample(name) : null);
  }

  /** A range that waited for the root's values (a layer arrives after the node) is set when they come. */
  private refreshValueRange(): void {
    const v = this.view, cloud = this.cloud;
    if (!cloud || v.style !== 'attribute' || v.valueRange || v.ramp !== 'diverging') return;
    const r = this.valueRangeOf(v.attribute), base = cloud.valueBase(v.attribute);
    const u = this.material.uniforms.uValueRange.value;
    if (u.x !== r[0] - base || u.y !== r[1] - base) { u.set(r[0] - base, r[1] - base); this.onRangeChange?.(); }
  }

  /** Called when the automatic value range changed (the panel shows it). */
  onRangeChange: (() => void) | null = null;

  /** Outline the change regions of a layer (null: none); fetched once per layer version. */
  private showRegions(name: string | null): void {
    const layer = name ? this.cloud?.info.layers?.find((l) => l.name === name) : undefined;
    const key = layer ? `${layer.name}@${layer.version}` : null;
    if (key === this.regionsKey) return;
    this.regionsKey = key;
    this.regionList = [];
    this.regions.clear();
    this.regionsError = name && !layer ? `no layer "${name}"` : null;
    this.invalidate();
    if (!layer) return;
    getRegions(layer).then((fc) => {
      if (this.regionsKey !== key) return;
      this.regionList = regionOutlines(fc);
      this.drapedAt = -1;
      this.drapeRegions();
    }).catch((e: unknown) => {
      if (this.regionsKey === key) this.regionsError = String((e as Error)?.message ?? e);
    });
  }

  /** (Re)draw the outlines at the height of the points loaded now (vertices without z). */
  private drapeRegions(): void {
    const c = this.cloud;
    if (!c || !this.regionList.length) return;
    this.drapedAt = c.loadedCount;
    const i = c.info;
    const grid = new HeightGrid([i.min[0], i.min[1]], [i.max[0], i.max[1]]);
    for (const n of c.nodes.values()) {
      const d = n.data;
      if (!d) continue;
      const cls = d.attrs.classification as unknown as ArrayLike<number> | undefined;
      for (let k = 0; k < d.count; k++) {
        if (cls && (cls[k] === 7 || cls[k] === 18)) continue; // noise would lift an outline into the air
        grid.add(d.positions[3 * k] + n.centre[0], d.positions[3 * k + 1] + n.centre[1], d.positions[3 * k + 2] + n.centre[2]);
      }
    }
    const mid = (i.min[2] + i.max[2]) / 2;
    this.regions.set(this.regionList, c.origin, (x, y) => grid.at(x, y, mid));
    this.invalidate();
  }

  /** What the region outlines show (for the panel and the test hook). */
  regionStats(): { layer: string | null; regions: number; vertices: number; error: string | null } {
    return { layer: this.regionsKey, regions: this.regionList.length, vertices: this.regions.vertices, error: this.regionsError };
  }

  private resize(): void {
    const w = Math.max(1, this.container.clientWidth), h = Math.max(1, this.container.clientHeight);
    this.renderer.setSize(w, h, false);
    this.renderer.domElement.style.width = '100%'; this.renderer.domElement.style.height = '100%';
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
    const b = this.renderer.getDrawingBufferSize(new THREE.Vector2());
    this.edl.setSize(b.x, b.y);
    this.invalidate();
  }

  private scheduleUrl(): void {
    clearTimeout(this.urlTimer);
    this.urlTimer = window.setTimeout(() => this.writeUrl(), 250);
  }

  writeUrl(): void {
    // Before open() has placed the camera it still sits at the default pose: recording that would replace the
    // link's camera (or the fit to the extent) once the hierarchy arrives.
    if (this.cloud && this.cameraPlaced) {
      const c = this.getCamera();
      this.view.cam = [...c.position, ...c.target];
    }
    const h = formatView(this.view);
    if (h !== location.hash) history.replaceState(null, '', h);
  }

  private updateClipping(): void {
    const c = this.cloud; if (!c) return;
    const i = c.info, o = c.origin;
    const centre = new THREE.Vector3((i.min[0] + i.max[0]) / 2 - o[0], (i.min[1] + i.max[1]) / 2 - o[1], (i.min[2] + i.max[2]) / 2 - o[2]);
    const r = Math.hypot(i.max[0] - i.min[0], i.max[1] - i.min[1], i.max[2] - i.min[2]) / 2;
    const d = this.camera.position.distanceTo(centre);
    const far = d + r * 1.1;
    const near = Math.max(far / 20000, (d - r) * 0.9, 0.05);
    if (near !== this.camera.near || far !== this.camera.far) { this.camera.near = Math.min(near, far / 2); this.camera.far = far; this.camera.updateProjectionMatrix(); }
  }

  /** Traverse and draw one frame now. */
  renderNow(): void {
    const t0 = performance.now();
    this.updateClipping();
    if (this.cloud) {
      const h = this.renderer.getDrawingBufferSize(new THREE.Vector2()).y;
      this.material.uniforms.uProj.value = h / (2 * Math.tan(THREE.MathUtils.degToRad(this.camera.fov) / 2));
      this.cloud.updateView(this.camera, h, { pointBudget: this.view.pointBudget, memoryBytes: this.view.memoryMB * 2 ** 20, maxSSE: this.view.maxSSE });
    }
    if (this.view.edl) this.edl.render(this.renderer, this.scene, this.camera, BACKGROUND);
    else { this.renderer.setRenderTarget(null); this.renderer.setClearColor(BACKGROUND, 1); this.renderer.render(this.scene, this.camera); }
    if (this.regions.group.children.length) {
      this.renderer.autoClear = false;
      this.renderer.render(this.overlay, this.camera);
      this.renderer.autoClear = true;
    }
    this.renderMs = performance.now() - t0;
    this.frames++;
    if (this.cloud?.root?.loaded && this.cloud.lastStats.nodesDrawn > 0 && !this.firstFrameMs) { this.firstFrameMs = performance.now(); this.resolveReady(); }
  }

  private tick = (now: number): void => {
    requestAnimationFrame(this.tick);
    const dt = (now - this.lastTime) / 1000;
    this.lastTime = now;
    let moved = this.nav.update(dt);
    this.camera.updateMatrixWorld();
    if (!samePose(this.lastMatrix, this.camera.matrixWorld)) { this.lastMatrix.copy(this.camera.matrixWorld); moved = true; this.scheduleUrl(); }
    if (moved) { this.dirty = true; this.lastInteraction = now; }
    // While only loads arrive (no interaction), redraw at most every few frame-times so slow GPUs keep up.
    const throttled = !moved && now - this.lastInteraction > 500 && (this.cloud?.loading ?? 0) > 0
      && now - this.lastRender < Math.max(150, this.renderMs * 4);
    if (this.dirty && !throttled) {
      this.lastRender = now;
      this.dirty = false;
      this.renderNow();
      this.frameMs = this.frameMs ? this.frameMs * 0.8 + Math.min(dt * 1000, 1000) * 0.2 : dt * 1000;
    }
    // Outlines without z follow the surface as more of it loads: redraped once loading settles.
    if (this.regionList.length && this.cloud?.settled && this.cloud.loadedCount !== this.drapedAt) this.drapeRegions();
    if (this.cloud?.settled && !this.dirty && this.idleWaiters.length && this.frames > 0) {
      const w = this.idleWaiters; this.idleWaiters = []; w.forEach((f) => f());
    }
    this.onFrame();
  };

  /** Resolves once nothing is loading or wanted and the last arrival has been drawn. */
  idle(): Promise<void> { return new Promise((r) => this.idleWaiters.push(r)); }

  /** Mean wall time of n synchronous frames (traversal + draw + GPU finish via a 1-pixel read). */
  benchFrames(n: number): number {
    const gl = this.renderer.getContext();
    const px = new Uint8Array(4);
    this.renderNow(); gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, px);
    const t0 = performance.now();
    for (let i = 0; i < n; i++) { this.renderNow(); gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, px); }
    return (performance.now() - t0) / n;
  }

  stats(): Stats {
    const c = this.cloud;
    return {
      pointsDrawn: c?.lastStats.pointsDrawn ?? 0, nodesDrawn: c?.lastStats.nodesDrawn ?? 0, nodesLoaded: c?.loadedCount ?? 0,
      maxLevelDrawn: c?.lastStats.maxLevelDrawn ?? 0, memoryBytes: c?.memoryBytes ?? 0, frameMs: this.frameMs, renderMs: this.renderMs,
      requests: c?.requested.length ?? 0, inFlight: this.pool.inFlight, bytesReceived: c?.bytesReceived ?? 0, frames: this.frames, settled: c?.settled ?? false, firstFrameMs: this.firstFrameMs,
    };
  }

  /** Real coordinates → CSS pixels in the canvas. */
  /** Screen position (CSS px) of a point in dataset coordinates, and its depth (NDC z: -1…1 in front of the camera). */
  project(p: Vec3): [number, number, number] {
    const o = this.cloud?.origin ?? [0, 0, 0];
    const v = new THREE.Vector3(p[0] - o[0], p[1] - o[1], p[2] - o[2]).project(this.camera);
    const r = this.renderer.domElement.getBoundingClientRect();
    return [r.left + ((v.x + 1) / 2) * r.width, r.top + ((1 - v.y) / 2) * r.height, v.z];
  }
}

/**
 * OrbitControls recomputes the pose from spherical coordinates every tick, which moves it by a few ulps: an exact
 * comparison would redraw forever while the user does nothing. A micrometre / microradian is no motion.
 */
function samePose(a: THREE.Matrix4, b: THREE.Matrix4): boolean {
  const x = a.elements, y = b.elements;
  for (let i = 0; i < 16; i++) if (Math.abs(x[i] - y[i]) > 1e-6) return false;
  return true;
}
