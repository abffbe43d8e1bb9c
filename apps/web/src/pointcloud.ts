/**
 * One dataset's octree on the client: paged hierarchy, SSE-driven traversal under point and memory
 * budgets (Potree-style priority queue), loads through the worker pool, LRU eviction.
 */
import * as THREE from 'three';
import { authHeaders, getHierarchy, layerAttribute, layerNodeUrl, nodeUrl, type DatasetInfo, type HierarchyNode, type LayerInfo, type Vec3 } from './api.ts';
import { decodeLayer } from './layer-codec.ts';
import type { PointMaterial } from './material.ts';
import type { WorkerPool } from './pool.ts';
import type { LoadResult } from './worker.ts';

export interface Budgets { pointBudget: number; memoryBytes: number; maxSSE: number }

const enum S { None, Loading, Loaded, Failed }

/** What the `value` shader input holds for points without a layer value (drawn grey by the shader). */
export const NO_DATA_VALUE = -3.0e38;
const LAYER_FETCHES = 6;
/** A node or hierarchy page that failed is tried again after 1, 2, 4 s, then given up (drawn as a leaf). */
const RETRIES = 3;
const retryDelayMs = (attempt: number) => 1000 * 2 ** (attempt - 1);

export class OctreeNode {
  readonly children: (OctreeNode | undefined)[] = new Array(8);
  readonly cubeMin: Vec3; readonly cubeSize: Vec3; readonly centre: Vec3;
  readonly box = new THREE.Box3();
  readonly level: number;
  /** Children's hierarchy is on a page not fetched yet. */
  hierarchyPending = false;
  hierarchyLoading = false;
  /** Failed loads so far, of the points and of the child hierarchy page. */
  failures = 0;
  hierarchyFailures = 0;
  state = S.None;
  points?: THREE.Points;
  data?: LoadResult;
  /** Columns of attribute layers, fetched on demand by layer name (null: the layer has no values here). */
  readonly layers = new Map<string, Record<string, ArrayLike<number>> | null>();
  bytes = 0;
  lastVisible = -1;
  minDrawnSpacing = 0;
  readonly octSpacing = new Array<number>(8).fill(0);

  constructor(readonly info: HierarchyNode, readonly parent: OctreeNode | undefined, cloud: { cube: { min: Vec3; size: Vec3 }; origin: Vec3 }) {
    const key = info.key;
    this.level = key.length - 1;
    const min: Vec3 = [...cloud.cube.min];
    const size: Vec3 = [...cloud.cube.size];
    for (let i = 1; i < key.length; i++) {
      const d = key.charCodeAt(i) - 48;
      size[0] /= 2; size[1] /= 2; size[2] /= 2;
      if (d & 4) min[0] += size[0];
      if (d & 2) min[1] += size[1];
      if (d & 1) min[2] += size[2];
    }
    this.cubeMin = min; this.cubeSize = size;
    this.centre = [min[0] + size[0] / 2, min[1] + size[1] / 2, min[2] + size[2] / 2];
    const o = cloud.origin;
    this.box.min.set(info.min[0] - o[0], info.min[1] - o[1], info.min[2] - o[2]);
    this.box.max.set(info.max[0] - o[0], info.max[1] - o[1], info.max[2] - o[2]);
  }

  get key(): string { return this.info.key; }
  get loaded(): boolean { return this.state === S.Loaded; }
}

/** Binary max-heap keyed by priority. */
class Heap<T> {
  private a: { p: number; v: T }[] = [];
  get size() { return this.a.length; }
  push(v: T, p: number) {
    const a = this.a; a.push({ p, v });
    let i = a.length - 1;
    while (i > 0) { const j = (i - 1) >> 1; if (a[j].p >= a[i].p) break; [a[i], a[j]] = [a[j], a[i]]; i = j; }
  }
  pop(): T | undefined {
    const a = this.a; if (!a.length) return undefined;
    const top = a[0]; const last = a.pop()!;
    if (a.length) {
      a[0] = last; let i = 0;
      for (;;) {
        const l = 2 * i + 1, r = l + 1; let m = i;
        if (l < a.length && a[l].p > a[m].p) m = l;
        if (r < a.length && a[r].p > a[m].p) m = r;
        if (m === i) break; [a[i], a[m]] = [a[m], a[i]]; i = m;
      }
    }
    return top.v;
  }
}

export interface FrameStats { pointsDrawn: number; nodesDrawn: number; maxLevelDrawn: number; wanted: number }

export class PointCloud {
  readonly group = new THREE.Group();
  readonly nodes = new Map<string, OctreeNode>();
  root!: OctreeNode;
  readonly origin: Vec3;
  readonly cube: { min: Vec3; size: Vec3 };
  private frame = 0;
  private wanted: OctreeNode[] = [];
  private visible: OctreeNode[] = [];
  memoryBytes = 0;
  bytesReceived = 0;
  hierarchyInFlight = 0;
  readonly requested: string[] = [];
  readonly loadedOrder: string[] = [];
  /** Layer column requests (`<layer>/<key>`), in order: geometry is never refetched for them. */
  readonly layerRequested: string[] = [];
  private layerQueue: { node: OctreeNode; layer: LayerInfo }[] = [];
  private layerPending = new Set<string>();
  layerInFlight = 0;
  valueAttribute: string | null = null;
  lastStats: FrameStats = { pointsDrawn: 0, nodesDrawn: 0, maxLevelDrawn: 0, wanted: 0 };
  /** Called when something arrived that should trigger a new traversal and render. */
  onChange: () => void = () => {};
  private rgbShift: number;
  private base: Record<string, number> = {};
  private frustum = new THREE.Frustum();
  private m4 = new THREE.Matrix4();
  private v3 = new THREE.Vector3();

  constructor(readonly info: DatasetInfo, private pool: WorkerPool, readonly material: PointMaterial) {
    this.cube = info.cube;
    // Scene origin near the data: the centre of the data bounds, rounded to whole metres.
    this.origin = [0, 1, 2].map((i) => Math.round((info.min[i] + info.max[i]) / 2)) as Vec3;
    const dim = (n: string) => info.dimensions.find((d) => d.name === n);
    this.rgbShift = (dim('red')?.max ?? 65535) > 255 ? 8 : 0;
    for (const d of info.dimensions) if (/64/.test(d.type)) this.base[d.name] = d.min ?? 0;
    this.group.matrixAutoUpdate = false;
  }

  async init(): Promise<void> { await this.loadHierarchy('r'); }

  /** Retries waiting for their time: the cloud is not settled while one is due. */
  private retriesDue = 0;
  private later(ms: number, f: () => void): void {
    this.retriesDue++;
    setTimeout(() => { this.retriesDue--; f(); this.onChange(); }, ms);
  }

  private async loadHierarchy(key: string): Promise<void> {
    this.hierarchyInFlight++;
    const owner = this.nodes.get(key);
    if (owner) owner.hierarchyLoading = true;
    let retry = false;
    try {
      const page = await getHierarchy(this.info, key, 4);
      const sorted = [...page.nodes].sort((a, b) => a.key.length - b.key.length);
      for (const n of sorted) {
        if (this.nodes.has(n.key)) continue;
        const parent = this.nodes.get(n.key.slice(0, -1));
        const node = new OctreeNode(n, parent, this);
        this.nodes.set(n.key, node);
        if (parent) parent.children[n.key.charCodeAt(n.key.length - 1) - 48] = node;
        else if (n.key === 'r') this.root = node;
      }
      for (const k of page.more) { const n = this.nodes.get(k); if (n && n.info.childMask) n.hierarchyPending = true; }
      if (owner) owner.hierarchyPending = false;
    } catch (e) {
      console.warn(`hierarchy page ${key}: ${(e as Error).message}`);
      if (!owner) throw e;
      if (++owner.hierarchyFailures <= RETRIES) {
        // hierarchyLoading stays set until the retry is due, so the traversal does not ask again meanwhile
        retry = true;
        this.later(retryDelayMs(owner.hierarchyFailures), () => { owner.hierarchyLoading = false; });
      } else owner.hierarchyPending = false; // drawn as a leaf from now on
    } finally {
      if (owner && !retry) owner.hierarchyLoading = false;
      this.hierarchyInFlight--;
      this.onChange();
    }
  }

  /** Traverse, choose what to draw and what to load; returns what is drawn this frame. */
  update(camera: THREE.PerspectiveCamera, viewportHeight: number, b: Budgets): FrameStats {
    this.frame++;
    if (!this.root) return this.lastStats;
    camera.updateMatrixWorld();
    this.m4.multiplyMatrices(camera.projectionMatrix, camera.matrixWorldInverse);
    this.frustum.setFromProjectionMatrix(this.m4);
    const proj = viewportHeight / (2 * Math.tan(THREE.MathUtils.degToRad(camera.fov) / 2));
    const eye = camera.position;
    const sse = (n: OctreeNode, err: number) => {
      const d = Math.max(n.box.distanceToPoint(eye), camera.near);
      return (err * proj) / d;
    };
    const heap = new Heap<OctreeNode>();
    const visible: OctreeNode[] = [];
    const wanted: OctreeNode[] = [];
    let points = 0;
    if (this.frustum.intersectsBox(this.root.box)) heap.push(this.root, Infinity);
    let maxLevel = 0;
    for (let n = heap.pop(); n; n = heap.pop()) {
      if (points + n.info.numPoints > b.pointBudget && visible.length > 0) break;
      points += n.info.numPoints;
      if (!n.loaded) { if (n.state === S.None) wanted.push(n); continue; }
      visible.push(n);
      n.lastVisible = this.frame;
      maxLevel = Math.max(maxLevel, n.level);
      if (!n.info.childMask || sse(n, n.info.geometricError) <= b.maxSSE) continue;
      if (n.hierarchyPending) { if (!n.hierarchyLoading) void this.loadHierarchy(n.key); continue; }
      for (const c of n.children) {
        if (c && this.frustum.intersectsBox(c.box)) heap.push(c, sse(c, c.info.spacing));
      }
    }
    // Show exactly the chosen nodes.
    for (const n of this.visible) if (n.points) n.points.visible = false;
    for (let i = visible.length - 1; i >= 0; i--) {
      const n = visible[i];
      n.points!.visible = true;
      // adaptive point size: the finest drawn spacing under each octant
      let m = n.info.spacing;
      for (let o = 0; o < 8; o++) {
        const c = n.children[o];
        const s = c && c.lastVisible === this.frame ? c.minDrawnSpacing : n.info.spacing;
        n.octSpacing[o] = s; m = Math.min(m, s);
      }
      n.minDrawnSpacing = m;
    }
    this.visible = visible;
    this.wanted = wanted; // already in priority order
    this.budgets = b;
    this.evict(b);
    this.dispatch(b);
    this.lastStats = { pointsDrawn: visible.reduce((s, n) => s + n.info.numPoints, 0), nodesDrawn: visible.length, maxLevelDrawn: maxLevel, wanted: wanted.length };
    return this.lastStats;
  }

  private evict(b: Budgets): void {
    if (this.memoryBytes <= b.memoryBytes) return;
    const candidates = [...this.nodes.values()].filter((n) => n.loaded && n.lastVisible !== this.frame).sort((x, y) => x.lastVisible - y.lastVisible);
    for (const n of candidates) {
      if (this.memoryBytes <= b.memoryBytes) break;
      this.unload(n);
    }
  }

  private unload(n: OctreeNode): void {
    if (n.points) { this.group.remove(n.points); n.points.geometry.dispose(); }
    n.points = undefined; n.data = undefined; n.layers.clear();
    this.memoryBytes -= n.bytes; n.bytes = 0;
    n.state = S.None;
  }

  memoryBlocked = false;
  private budgets: Budgets | null = null;

  private dispatch(b: Budgets): void {
    this.memoryBlocked = false;
    for (const n of this.wanted) {
      if (!this.pool.hasRoom) break;
      if (this.memoryBytes + n.info.numPoints * 40 > b.memoryBytes) { this.memoryBlocked = true; break; }
      if (n.state !== S.None) continue;
      n.state = S.Loading;
      this.requested.push(n.key);
      void this.pool.load({ url: nodeUrl(this.info, n.key), centre: n.centre, scale: this.info.scale, offset: this.info.offset, rgbShift: this.rgbShift, base: this.base, headers: authHeaders() })
        .then((r) => this.onLoaded(n, r));
    }
  }

  private onLoaded(n: OctreeNode, r: LoadResult): void {
    if (r.error) {
      console.warn(`node ${n.key}: ${r.error}`);
      n.state = S.Failed;
      if (++n.failures <= RETRIES) this.later(retryDelayMs(n.failures), () => { if (n.state === S.Failed) n.state = S.None; });
      if (this.budgets) this.dispatch(this.budgets);
      this.onChange();
      return;
    }
    this.bytesReceived += r.bytes;
    const g = new THREE.BufferGeometry();
    g.setAttribute('position', new THREE.BufferAttribute(r.positions, 3));
    g.setAttribute('rgb', new THREE.BufferAttribute(r.rgb, 3, true));
    const zeros = () => new Uint8Array(r.count);
    for (const name of ['intensity', 'classification', 'returnNumber', 'numberOfReturns']) {
      g.setAttribute(name, new THREE.BufferAttribute((r.attrs[name] as Uint8Array) ?? zeros(), 1));
    }
    n.data = r;
    const half = Math.max(...n.cubeSize) * 0.87;
    g.boundingSphere = new THREE.Sphere(new THREE.Vector3(), half);
    const pts = new THREE.Points(g, this.material);
    pts.frustumCulled = false;
    pts.matrixAutoUpdate = false;
    pts.position.set(n.centre[0] - this.origin[0], n.centre[1] - this.origin[1], n.centre[2] - this.origin[2]);
    pts.updateMatrix();
    pts.visible = false;
    pts.onBeforeRender = () => {
      this.material.uniforms.uOctSpacing.value = n.octSpacing;
      this.material.uniformsNeedUpdate = true;
    };
    n.points = pts;
    n.bytes = r.positions.byteLength + r.rgb.byteLength + Object.values(r.attrs).reduce((s, a) => s + a.byteLength, 0);
    this.memoryBytes += n.bytes;
    if (this.valueAttribute) this.setValueAttribute(n, g);
    n.state = S.Loaded;
    this.loadedOrder.push(n.key);
    this.group.add(pts);
    // keep the workers busy without waiting for the next traversal (frames can be slow)
    if (this.budgets) this.dispatch(this.budgets);
    this.onChange();
  }

  /**
   * The generic `value` shader input: one Float32 GPU buffer per node, created the first time an attribute style
   * is used and refilled in place from the node's own arrays when the attribute changes (no refetch, no leak).
   * A layer attribute (`<layer>.<attribute>`) comes from the layer's columns of the node, fetched once per node
   * and layer (never the geometry again); until they arrive, and for points without a value, the buffer holds
   * NO_DATA_VALUE.
   */
  private setValueAttribute(n: OctreeNode, g: THREE.BufferGeometry): void {
    const name = this.valueAttribute;
    const la = name ? layerAttribute(this.info, name) : undefined;
    let src: ArrayLike<number> | undefined;
    let noData: number | null = null;
    if (la) {
      const cols = n.layers.get(la.layer.name);
      if (cols === undefined) this.requestLayer(n, la.layer);
      src = cols?.[la.attribute.name];
      noData = la.attribute.noData === 'NaN' ? NaN : la.attribute.noData;
    } else src = name ? (n.data?.attrs[name] as unknown as ArrayLike<number> | undefined) : undefined;
    let attr = g.getAttribute('value') as THREE.BufferAttribute | undefined;
    if (!src && !la) { if (attr) { (attr.array as Float32Array).fill(0); attr.needsUpdate = true; } return; }
    if (!attr) {
      attr = new THREE.BufferAttribute(new Float32Array(n.data!.count), 1);
      g.setAttribute('value', attr);
      n.bytes += attr.array.byteLength; this.memoryBytes += attr.array.byteLength;
    }
    const dst = attr.array as Float32Array;
    if (!src) dst.fill(NO_DATA_VALUE);
    else if (noData === null) dst.set(src);
    else {
      const isNaN = noData !== noData;
      for (let i = 0; i < dst.length; i++) { const v = src[i]; dst[i] = v !== v || (!isNaN && v === noData) ? NO_DATA_VALUE : v; }
    }
    attr.needsUpdate = true;
  }

  private requestLayer(n: OctreeNode, layer: LayerInfo): void {
    const id = `${layer.name}/${n.key}`;
    if (this.layerPending.has(id)) return;
    this.layerPending.add(id);
    this.layerQueue.push({ node: n, layer });
    this.pumpLayers();
  }

  private pumpLayers(): void {
    while (this.layerInFlight < LAYER_FETCHES && this.layerQueue.length) {
      // Drawn nodes first.
      let best = 0;
      for (let i = 1; i < this.layerQueue.length && this.layerQueue[best].node.lastVisible !== this.frame; i++) if (this.layerQueue[i].node.lastVisible === this.frame) best = i;
      const { node, layer } = this.layerQueue.splice(best, 1)[0];
      const id = `${layer.name}/${node.key}`;
      if (!node.data) { this.layerPending.delete(id); continue; } // evicted while queued
      this.layerInFlight++;
      this.layerRequested.push(id);
      void this.fetchLayer(node, layer).finally(() => {
        this.layerInFlight--;
        this.layerPending.delete(id);
        this.pumpLayers();
        this.onChange();
      });
    }
  }

  private async fetchLayer(n: OctreeNode, layer: LayerInfo): Promise<void> {
    let cols: Record<string, ArrayLike<number>> | null = null;
    try {
      const res = await fetch(layerNodeUrl(layer, n.key), { headers: authHeaders() });
      if (res.status !== 204) {
        if (!res.ok) throw new Error(`HTTP ${res.status}`);
        const buf = await res.arrayBuffer();
        const d = decodeLayer(buf);
        if (d.count !== n.info.numPoints) throw new Error(`${d.count} values for ${n.info.numPoints} points`);
        cols = d.columns;
        if (n.data) { n.bytes += buf.byteLength; this.memoryBytes += buf.byteLength; }
      }
    } catch (e) {
      console.warn(`layer ${layer.name} node ${n.key}: ${(e as Error).message}`);
    }
    if (!n.data || !n.points) return; // evicted meanwhile
    n.layers.set(layer.name, cols);
    this.setValueAttribute(n, n.points.geometry);
  }

  /** Select which attribute feeds the generic `value` shader input. */
  setValue(name: string | null): void {
    if (name === this.valueAttribute) return;
    this.valueAttribute = name;
    for (const q of this.layerQueue) this.layerPending.delete(`${q.layer.name}/${q.node.key}`);
    this.layerQueue = [];
    for (const n of this.nodes.values()) if (n.points) this.setValueAttribute(n, n.points.geometry);
  }

  valueBase(name: string): number { return this.base[name] ?? 0; }

  get loading(): number { let k = 0; for (const n of this.nodes.values()) if (n.state === S.Loading) k++; return k; }
  get loadedCount(): number { let k = 0; for (const n of this.nodes.values()) if (n.loaded) k++; return k; }
  /** Nothing in flight and nothing wanted that the budgets allow. */
  get settled(): boolean {
    return this.hierarchyInFlight === 0 && this.retriesDue === 0 && this.loading === 0 && this.layerInFlight === 0 && this.layerQueue.length === 0
      && (this.wantedCount === 0 || this.memoryBlocked);
  }
  get wantedCount(): number { return this.wanted.filter((n) => n.state === S.None).length; }
  drawnKeys(): string[] { return this.visible.map((n) => n.key); }
  boundsCentre(): THREE.Vector3 { return this.v3.set((this.info.min[0] + this.info.max[0]) / 2 - this.origin[0], (this.info.min[1] + this.info.max[1]) / 2 - this.origin[1], (this.info.min[2] + this.info.max[2]) / 2 - this.origin[2]).clone(); }
}
