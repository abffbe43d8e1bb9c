/**
 * The viewer: renderer, camera, the scene of one or several datasets (a workspace), render-on-demand loop,
 * EDL and SSAO, picking, view state. Coordinates it exchanges are real ones in the workspace frame (the
 * first dataset's CRS unless the workspace names one); the scene's floats are offsets from `origin`.
 */
import * as THREE from 'three';
import { AnnotationLayer } from './annotations.ts';
import {
  accessEndedLine, auth, authHeaders, followWorkspace, getDataset, getWorkspace, layerNodeUrl, listDatasets, nodeUrl, openShare,
  selectableAttributes, type DatasetInfo, type SharedWorkspace, type Vec3,
} from './api.ts';
import { crsFromConfig, type PickResult } from './core/index.ts';
import { Navigation } from './controls.ts';
import { EyeDomeLighting } from './edl.ts';
import { AmbientOcclusion } from './ssao.ts';
import { DecoderPool } from './core/decoder-pool.ts';
import {
  DATASET_STYLE_KEYS, PRESETS, defaultValueRange, formatView, parseView, viewFromRenderConfig, type DatasetStyle, type PresetName, type StyleState, type ViewState,
} from './state.ts';
import type { PointCloud } from './three/pointcloud.ts';
import { PointScene, type SceneDataset } from './three/scene.ts';
import { PickPass } from './three/pick.ts';
import { clipPlanes, frameBox, freeRect, type Rect } from './three/fit.ts';
import { CameraMotion } from './three/motion.ts';
import { RegionsView } from './three/regions-view.ts';
import { applyStyle } from './three/style.ts';

THREE.ColorManagement.enabled = false;

export const BACKGROUND = new THREE.Color(0x16181d);

export interface Stats {
  pointsDrawn: number; nodesDrawn: number; nodesLoaded: number; maxLevelDrawn: number; memoryBytes: number;
  frameMs: number; renderMs: number; requests: number; inFlight: number; bytesReceived: number; frames: number; settled: boolean; firstFrameMs: number;
}

/** What `openWorkspace` shows: a workspace's datasets and, optionally, its render configuration. */
export interface WorkspaceScene { id: string; datasets: string[]; renderConfig?: unknown }

/** Camera changes are reported at most this often (presence heartbeats need no more). */
const CAMERA_THROTTLE_MS = 200;

export class Viewer {
  readonly renderer: THREE.WebGLRenderer;
  readonly scene = new THREE.Scene();
  /** Drawn after the points (and EDL / SSAO), without depth test: change-region outlines, tool graphics. */
  readonly overlay = new THREE.Scene();
  /** The change regions outlined: a layer's, of every dataset of the scene that has it. */
  readonly regionsView = new RegionsView(() => this.invalidate());
  readonly camera = new THREE.PerspectiveCamera(60, 1, 0.1, 10000);
  readonly nav: Navigation;
  readonly edl = new EyeDomeLighting();
  readonly ssao = new AmbientOcclusion();
  private readonly pickPass = new PickPass();
  readonly pool = new DecoderPool(Math.max(2, Math.min(4, (navigator.hardwareConcurrency || 4) - 1)));
  points: PointScene;
  /** Per-dataset style overrides over the view's style (`datasetStyle`). */
  readonly styles = new Map<string, Partial<StyleState>>();
  /** Datasets of the workspace that could not be opened, and why. */
  readonly failed: { id: string; message: string }[] = [];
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
  private motion = new CameraMotion<{ position: Vec3; target: Vec3 }>(CAMERA_THROTTLE_MS);
  onFrame: () => void = () => {};
  /** A line the user should read (the workspace's live updates stopped, and why); `detail` is the server's word. */
  onNotice: (line: string, detail: string) => void = () => {};
  /** The datasets of the scene changed (opened, shown, hidden): the panel lists them. */
  onScene: () => void = () => {};
  /** The part of the canvas a panel covers (CSS px, canvas-relative), if any: zoom to extent frames the rest. */
  coveredBy: () => Rect | null = () => null;

  constructor(readonly container: HTMLElement) {
    this.view = parseView(location.hash);
    this.ready = new Promise((r) => (this.resolveReady = r));
    this.renderer = new THREE.WebGLRenderer({ antialias: false, powerPreference: 'high-performance' });
    this.renderer.setPixelRatio(Math.min(window.devicePixelRatio, 2));
    this.renderer.autoClear = true;
    container.appendChild(this.renderer.domElement);
    this.camera.up.set(0, 0, 1);
    this.overlay.matrixAutoUpdate = false;
    this.overlay.add(this.regionsView.group);
    this.points = this.newScene();
    this.nav = new Navigation(this.camera, this.renderer.domElement);
    this.nav.orbit.addEventListener('change', () => this.invalidate());
    this.scene.matrixAutoUpdate = false;
    new ResizeObserver(() => this.resize()).observe(container);
    this.resize();
    window.addEventListener('hashchange', () => { if (location.hash !== formatView(this.view)) this.applyView(parseView(location.hash), true); });
    requestAnimationFrame(this.tick);
  }

  private newScene(): PointScene {
    const s = new PointScene(this.pool);
    s.onChange = () => { this.refreshValueRange(); this.invalidate(); };
    this.scene.add(s.group);
    return s;
  }

  /** The first dataset's cloud (a single-dataset view's only one). */
  get cloud(): PointCloud | undefined { return this.points.datasets[0]?.cloud; }
  get datasets(): readonly SceneDataset[] { return this.points.datasets; }
  /** Real coordinates (workspace frame) of the scene's (0, 0, 0). */
  get origin(): Vec3 { return this.points.origin; }

  /** The workspace a share link in the URL shows, when there is one, and its annotations and measurements. */
  workspace: SharedWorkspace | null = null;
  annotations: AnnotationLayer | null = null;

  /** Opens what the URL names: a share link's workspace, a workspace (`#ws=`), a dataset (`#ds=`), else the store's first. */
  async open(): Promise<void> {
    if (this.view.share) {
      auth.share = this.view.share;
      this.workspace = await openShare(this.view.share);
      const w = this.workspace.workspace;
      document.title = `${w.name} – Vantage`;
      await this.followElements(w.id);
      return this.openWorkspace(w);
    }
    if (this.view.ws) {
      const full = await getWorkspace(this.view.ws);
      this.workspace = { workspace: full, scope: full.level === 'edit' || full.level === 'owner' ? 'edit' : 'view' };
      document.title = `${full.name} – Vantage`;
      await this.followElements(full.id, full);
      return this.openWorkspace(full);
    }
    let id = this.view.ds;
    if (!id) {
      const list = await listDatasets();
      if (!list.length) throw new Error('The store has no datasets');
      id = list[0].id;
      this.view.ds = id;
    }
    await this.openDatasets([id]);
  }

  /** The workspace's annotations and measurements, pinned over the cloud and followed live. */
  private async followElements(id: string, got?: Awaited<ReturnType<typeof getWorkspace>>): Promise<void> {
    const full = got ?? await getWorkspace(id);
    this.annotations = new AnnotationLayer(this.container, (p) => this.project(p));
    this.annotations.set(full.elements);
    this.onFrame = () => this.annotations?.update();
    // Live: what others change in the workspace shows up here within a second, until the link or session ends.
    followWorkspace(full.id, full.changeSeq, (ev) => { this.annotations?.apply(ev); this.invalidate(); },
      (end) => this.onNotice(accessEndedLine(end), end.message));
  }

  /**
   * Shows every dataset of a workspace together in one scene (replacing what is shown): one traversal and
   * one point / memory budget across them, each placed in the workspace frame (its render configuration's
   * `crs`, else the first dataset's CRS). The render configuration sets the style, as the owner left it.
   */
  async openWorkspace(ws: WorkspaceScene): Promise<void> {
    const rc = ws.renderConfig && typeof ws.renderConfig === 'object' ? ws.renderConfig as Record<string, unknown> : null;
    if (rc) this.view = viewFromRenderConfig(this.view, rc);
    if (!this.view.share) this.view.ws = ws.id;
    this.view.ds = ws.datasets[0] ?? null;
    await this.openDatasets(ws.datasets, crsFromConfig(rc?.crs));
  }

  private async openDatasets(ids: string[], frameCrs?: ReturnType<typeof crsFromConfig>): Promise<void> {
    if (!ids.length) throw new Error('The workspace has no datasets');
    if (this.points.datasets.length) this.clearScene();
    this.failed.length = 0;
    const got = await Promise.allSettled(ids.map((id) => getDataset(id)));
    const infos: DatasetInfo[] = [];
    got.forEach((g, i) => { if (g.status === 'fulfilled') infos.push(g.value); else this.failed.push({ id: ids[i], message: String((g.reason as Error)?.message ?? g.reason) }); });
    if (!infos.length) throw new Error(this.failed[0].message);
    const added = this.points.add(infos, frameCrs);
    const inits = await Promise.allSettled(added.map((d) => d.cloud.init()));
    inits.forEach((r, i) => {
      if (r.status === 'rejected') { this.failed.push({ id: added[i].id, message: String((r.reason as Error)?.message ?? r.reason) }); this.points.setVisible(added[i].id, false); }
    });
    if (inits.every((r) => r.status === 'rejected')) throw new Error(this.failed[0].message);
    const b = this.points.bounds();
    this.nav.speed = b ? Math.max(b.max[0] - b.min[0], b.max[1] - b.min[1], b.max[2] - b.min[2]) / 10 : 20;
    if (this.view.cam) this.setCamera(this.view.cam.slice(0, 3) as Vec3, this.view.cam.slice(3) as Vec3);
    else this.zoomToExtent(); // before the panel exists: the whole view (as links made earlier expect)
    this.cameraPlaced = true;
    this.applyView(this.view, false);
    this.onScene();
  }

  /** Frees every dataset of the scene (another workspace is opened). */
  private clearScene(): void {
    for (const d of this.points.datasets) for (const n of d.cloud.nodes.values()) if (n.loaded) d.cloud.unload(n);
    this.scene.remove(this.points.group);
    this.points = this.newScene();
    this.regionsView.clear();
  }

  /** Shows or hides one dataset of the scene (hidden ones are neither drawn nor loaded). */
  datasetVisible(id: string, on: boolean): void {
    this.points.setVisible(id, on);
    this.invalidate();
    this.onScene();
  }

  /**
   * Style overrides for one dataset (over the view's style; `{}` clears them, a key set to undefined clears
   * that one). Colour style, point size and attribute go into the view (the link: `dstyle=`); the rest is kept
   * for this page only.
   */
  datasetStyle(id: string, patch: Partial<StyleState>): void {
    const linked: DatasetStyle = { ...this.view.dsStyles[id] }, own: Partial<StyleState> = { ...this.styles.get(id) };
    if (!Object.keys(patch).length) { for (const k of Object.keys(linked)) delete linked[k as keyof DatasetStyle]; for (const k of Object.keys(own)) delete own[k as keyof StyleState]; }
    for (const [k, val] of Object.entries(patch) as [keyof StyleState, unknown][]) {
      const inLink = (DATASET_STYLE_KEYS as readonly string[]).includes(k);
      delete linked[k as keyof DatasetStyle]; delete own[k];
      if (val === undefined) continue;
      if (inLink) (linked as Record<string, unknown>)[k] = val; else (own as Record<string, unknown>)[k] = val;
    }
    const all = { ...this.view.dsStyles };
    if (Object.keys(linked).length) all[id] = linked; else delete all[id];
    this.view = { ...this.view, dsStyles: all };
    if (Object.keys(own).length) this.styles.set(id, own); else this.styles.delete(id);
    this.applyView(this.view, false);
    this.onScene();
  }

  /** The style a dataset is drawn with: the view's, with its overrides (the link's, then this page's). */
  styleOf(id: string): StyleState { return { ...this.view, ...this.view.dsStyles[id], ...this.styles.get(id) }; }

  /** Apply style / budgets / nav from a view state (camera too when `withCamera`). */
  applyView(v: ViewState, withCamera: boolean): void {
    this.view = { ...v, ds: this.view.ds ?? v.ds, ws: this.view.ws ?? v.ws };
    const b = this.points.bounds();
    for (const d of this.points.datasets) {
      applyStyle(d, this.styleOf(d.id), b ? [b.min[2], b.max[2]] : [d.info.min[2], d.info.max[2]], (name) => this.valueRangeOf(name, d));
    }
    this.regionsView.show(v.regions, this.points.datasets);
    const e = this.edl.material.uniforms;
    e.uStrength.value = v.edlStrength; e.uRadius.value = v.edlRadius;
    const a = this.ssao.material.uniforms;
    a.uStrength.value = v.ssaoStrength; a.uRadius.value = v.ssaoRadius;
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

  /** Workspace-frame real coordinates → the scene's floats. */
  toScene(p: Vec3): THREE.Vector3 { const o = this.origin; return new THREE.Vector3(p[0] - o[0], p[1] - o[1], p[2] - o[2]); }
  /** The scene's floats → workspace-frame real coordinates. */
  fromScene(v: { x: number; y: number; z: number }): Vec3 { const o = this.origin; return [v.x + o[0], v.y + o[1], v.z + o[2]]; }

  /** Camera from real coordinates (workspace frame). */
  setCamera(pos: Vec3, target: Vec3): void {
    this.motion.stop();
    this.camera.position.copy(this.toScene(pos));
    this.nav.orbit.target.copy(this.toScene(target));
    this.camera.lookAt(this.nav.orbit.target);
    this.nav.orbit.update();
    this.invalidate();
  }

  /** Moves the camera there smoothly (0.6 s); real coordinates, workspace frame. */
  flyTo(position: Vec3, target: Vec3): void {
    this.motion.fly([this.camera.position, this.nav.orbit.target], [this.toScene(position), this.toScene(target)]);
    this.invalidate();
  }

  getCamera(): { position: Vec3; target: Vec3 } {
    return { position: this.fromScene(this.camera.position), target: this.fromScene(this.nav.orbit.target) };
  }

  /** Calls `cb` with the camera (real coordinates) when it moves, at most every 200 ms and once after it stops; returns the unsubscribe. */
  onCamera(cb: (c: { position: Vec3; target: Vec3 }) => void): () => void { return this.motion.listen(cb); }

  /** Frames every visible dataset (or one) in the part of the view no panel covers (datasets without a CRS only when alone). */
  zoomToExtent(only?: string): void {
    const b = this.points.bounds(only, true);
    if (!b) return;
    const r = this.renderer.domElement.getBoundingClientRect();
    const w = r.width || this.container.clientWidth || 1, h = r.height || this.container.clientHeight || 1;
    if (this.coveredBy()) {
      const f = frameBox(this.camera, this.toScene(b.min), this.toScene(b.max), this.freeRect(w, h), w, h);
      return this.setCamera(this.fromScene(f.position), this.fromScene(f.target));
    }
    // Nothing covers the view (the panel is not up yet): the overview links made so far open with.
    const centre: Vec3 = [(b.min[0] + b.max[0]) / 2, (b.min[1] + b.max[1]) / 2, (b.min[2] + b.max[2]) / 2];
    const rad = Math.max(b.max[0] - b.min[0], b.max[1] - b.min[1], (b.max[2] - b.min[2]) * 2) / 2;
    const d = (rad / Math.tan(THREE.MathUtils.degToRad(this.camera.fov) / 2)) * Math.max(1, 1.1 / Math.min(1, this.camera.aspect));
    const dir = new THREE.Vector3(0, -0.75, 0.66).normalize().multiplyScalar(d);
    this.setCamera([centre[0] + dir.x, centre[1] + dir.y, centre[2] + dir.z], centre);
  }

  /** The largest rectangle of the view beside (or above) what the panel covers. */
  freeRect(w: number, h: number): Rect { return freeRect(this.coveredBy(), w, h); }

  invalidate(): void { this.dirty = true; }

  /**
   * The range the attribute style colours `name` over: the view's, else its recorded min..max — for the
   * diverging ramp symmetric about 0 and, once the root node's values are in, robust to a few extremes.
   */
  valueRangeOf(name: string, d: SceneDataset | undefined = this.points.datasets[0]): [number, number] {
    const v = d ? this.styleOf(d.id) : this.view;
    if (v.valueRange) return v.valueRange;
    const a = d ? selectableAttributes(d.info).find((x) => x.name === name) : undefined;
    return defaultValueRange(a?.min ?? 0, a?.max ?? 1, v.ramp, v.ramp === 'diverging' ? d?.cloud.rootSample(name) : null);
  }

  /** A range that waited for the root's values (a layer arrives after the node) is set when they come. */
  private refreshValueRange(): void {
    let changed = false;
    for (const d of this.points.datasets) {
      const v = this.styleOf(d.id);
      if (v.style !== 'attribute' || v.valueRange || v.ramp !== 'diverging') continue;
      const r = this.valueRangeOf(v.attribute, d), base = d.cloud.valueBase(v.attribute);
      const u = d.material.uniforms.uValueRange.value;
      if (u.x !== r[0] - base || u.y !== r[1] - base) { u.set(r[0] - base, r[1] - base); changed = true; }
    }
    if (changed) this.onRangeChange?.();
  }

  /**
   * The globe view is shown instead (globe/): no traversal, loading nor drawing here meanwhile; the camera, the
   * view state and the URL still follow (the globe moves this camera so that switching back lands there).
   */
  suspended = false;

  /** Called when the automatic value range changed (the panel shows it). */
  onRangeChange: (() => void) | null = null;

  /** What the region outlines show (for the panel and the test hook). */
  regionStats(): ReturnType<RegionsView['stats']> { return this.regionsView.stats(); }

  private resize(): void {
    const w = Math.max(1, this.container.clientWidth), h = Math.max(1, this.container.clientHeight);
    this.renderer.setSize(w, h, false);
    this.renderer.domElement.style.width = '100%'; this.renderer.domElement.style.height = '100%';
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
    const b = this.renderer.getDrawingBufferSize(new THREE.Vector2());
    this.edl.setSize(b.x, b.y);
    this.ssao.setSize(b.x, b.y);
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
    const b = this.points.bounds(); if (!b) return;
    const boxes = this.points.datasets.filter((d) => d.member.visible).map((d) => d.box);
    const [near, far] = clipPlanes(this.camera.position, this.toScene(b.min), this.toScene(b.max), this.fromScene(this.camera.position), boxes);
    if (near !== this.camera.near || far !== this.camera.far) { this.camera.near = near; this.camera.far = far; this.camera.updateProjectionMatrix(); }
  }

  /** Pixels per metre at 1 m of the drawing buffer (the point sizes' and SSAO radius' scale). */
  private pixelsPerUnit(): number {
    const h = this.renderer.getDrawingBufferSize(new THREE.Vector2()).y;
    return h / (2 * Math.tan(THREE.MathUtils.degToRad(this.camera.fov) / 2));
  }

  /** Traverse and draw one frame now. */
  renderNow(): void {
    const t0 = performance.now();
    this.updateClipping();
    const ppu = this.pixelsPerUnit();
    if (this.points.datasets.length) {
      for (const d of this.points.datasets) d.material.uniforms.uProj.value = ppu;
      const h = this.renderer.getDrawingBufferSize(new THREE.Vector2()).y;
      this.points.updateView(this.camera, h, { pointBudget: this.view.pointBudget, memoryBytes: this.view.memoryMB * 2 ** 20, maxSSE: this.view.maxSSE });
    }
    const v = this.view;
    if (v.edl || v.ssao) {
      this.edl.renderScene(this.renderer, this.scene, this.camera, BACKGROUND);
      if (v.ssao) {
        let color: THREE.Texture = this.edl.target.texture;
        if (v.edl) { this.edl.composite(this.renderer, this.camera, BACKGROUND, this.ssao.intermediate); color = this.ssao.intermediate.texture; }
        this.ssao.render(this.renderer, this.camera, color, this.edl.target.depthTexture!, ppu, BACKGROUND);
      } else this.edl.composite(this.renderer, this.camera, BACKGROUND, null);
    } else { this.renderer.setRenderTarget(null); this.renderer.setClearColor(BACKGROUND, 1); this.renderer.render(this.scene, this.camera); }
    if (this.overlay.children.some((c) => c.visible && (c !== this.regionsView.group || this.regionsView.vertices > 0))) {
      this.renderer.autoClear = false;
      this.renderer.render(this.overlay, this.camera);
      this.renderer.autoClear = true;
    }
    this.renderMs = performance.now() - t0;
    this.frames++;
    if (this.points.datasets.some((d) => d.cloud.root?.loaded) && this.points.core.lastStats.nodesDrawn > 0 && !this.firstFrameMs) { this.firstFrameMs = performance.now(); this.resolveReady(); }
  }

  /**
   * The stored point drawn under the cursor (client px), or null: the id pass is drawn now (not every frame),
   * with what the last frame drew, and the point read back from its node's payload (every attribute, the
   * position in float64). Works under EDL and SSAO (they are not in the id pass) and at any LOD depth.
   */
  /** The last pick's time (ms): the id pass (draw + read back), and reading the point from its payload. */
  lastPickMs = { idPass: 0, read: 0 };

  async pick(clientX: number, clientY: number): Promise<PickResult | null> {
    const r = this.renderer.domElement.getBoundingClientRect();
    if (clientX < r.left || clientY < r.top || clientX >= r.right || clientY >= r.bottom) return null;
    const buf = this.renderer.getDrawingBufferSize(new THREE.Vector2());
    const x = ((clientX - r.left) / r.width) * buf.x, y = ((clientY - r.top) / r.height) * buf.y;
    const clouds = this.points.datasets.map((d) => d.cloud);
    const t0 = performance.now();
    const got = this.pickPass.pick(this.renderer, this.scene, this.camera, clouds, x, y);
    this.lastPickMs = { idPass: performance.now() - t0, read: 0 };
    if (!got) return null;
    const d = this.points.datasets.find((x) => x.cloud === got.cloud)!;
    const info = d.info, key = got.node.key;
    const p = await this.pool.loadPoint({
      url: nodeUrl(info, key), index: got.hit.index, scale: info.scale, offset: info.offset,
      layers: (info.layers ?? []).map((l) => ({ name: l.name, url: layerNodeUrl(l, key) })), headers: authHeaders(),
    });
    this.lastPickMs.read = performance.now() - t0 - this.lastPickMs.idPass;
    if (p.error) throw new Error(`picking in ${info.id}/${key}: ${p.error}`);
    return { dataset: info.id, node: key, index: got.hit.index, position: p.position, scene: d.placement.toFrame(p.position), attributes: p.attributes };
  }

  private tick = (now: number): void => {
    requestAnimationFrame(this.tick);
    const dt = (now - this.lastTime) / 1000;
    this.lastTime = now;
    let moved = this.nav.update(dt);
    if (this.motion.step(this.camera, this.nav.orbit.target)) this.nav.orbit.update();
    this.camera.updateMatrixWorld();
    if (!samePose(this.lastMatrix, this.camera.matrixWorld)) { this.lastMatrix.copy(this.camera.matrixWorld); moved = true; this.scheduleUrl(); this.motion.moved(() => this.getCamera()); }
    if (moved) { this.dirty = true; this.lastInteraction = now; }
    // While only loads arrive (no interaction), redraw at most every few frame-times so slow GPUs keep up.
    const throttled = !moved && now - this.lastInteraction > 500 && this.points.core.loading > 0
      && now - this.lastRender < Math.max(150, this.renderMs * 4);
    if (this.dirty && !throttled && !this.suspended) {
      this.lastRender = now;
      this.dirty = false;
      this.renderNow();
      this.frameMs = this.frameMs ? this.frameMs * 0.8 + Math.min(dt * 1000, 1000) * 0.2 : dt * 1000;
    }
    this.regionsView.follow();
    if (this.points.core.settled && !this.dirty && this.idleWaiters.length && this.frames > 0) {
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
    const s = this.points.core, ds = this.points.datasets;
    return {
      pointsDrawn: s.lastStats.pointsDrawn, nodesDrawn: s.lastStats.nodesDrawn, nodesLoaded: s.loadedCount,
      maxLevelDrawn: s.lastStats.maxLevelDrawn, memoryBytes: s.memoryBytes, frameMs: this.frameMs, renderMs: this.renderMs,
      requests: s.queue.requested.length, inFlight: this.pool.inFlight, bytesReceived: ds.reduce((a, d) => a + d.cloud.bytesReceived, 0),
      frames: this.frames, settled: ds.length > 0 && s.settled, firstFrameMs: this.firstFrameMs,
    };
  }

  /** Screen position (CSS px) of a point in real coordinates (workspace frame), and its depth (NDC z: -1…1 in front of the camera). */
  project(p: Vec3): [number, number, number] {
    const v = this.toScene(p).project(this.camera);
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
