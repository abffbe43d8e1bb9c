/**
 * The globe view (CesiumJS): the datasets of the three.js view as 3D Tiles at their geographic place, drawn
 * with the same styles, over the derived terrain and orthophoto, with the workspace's annotations and
 * measurements and its context layers. Loaded with a dynamic import (globe/load.ts) so that the three.js view
 * does not pay for Cesium.
 *
 * Offline and without Cesium ion: no ion token, no geocoder, no layer picker, the base imagery is what the
 * cesium package ships (NaturalEarthII, under CESIUM_BASE_URL), the terrain is the ellipsoid unless a
 * dataset has a DTM. A workspace frame without a CRS gets a globe-less viewer: the tilesets in their own
 * coordinates, with a notice.
 */
import {
  Cartesian3, Cartesian4, Cartographic, Matrix4, Math as CMath, Cesium3DTileset, Cesium3DTileStyle, EllipsoidTerrainProvider, ImageryLayer, Ion, PointCloudShading, Resource, CesiumWidget, SceneTransforms, TileMapServiceImageryProvider, buildModuleUrl,
} from 'cesium';
import { authHeaders, type Vec3 } from '../api.ts';
import type { Viewer } from '../viewer.ts';
import { cesiumToPose, setCesiumCamera, type Pose } from './camera.ts';
import { GlobeElements } from './entities.ts';
import { globeFrame, type GlobeFrame } from './frame.ts';
import { globeStyle, type HeightFrame } from './style.ts';
import { dtmTerrain, listRasters, orthoLayer, type RasterInfo } from './terrain.ts';
import { mountContext, type ContextHost } from './context-host.ts';

export const LOCAL_NOTICE = 'This dataset has no coordinate system: shown in a local frame, without the globe';

export interface GlobeHost extends ContextHost {
  /** The three.js viewer: its datasets (placement, frame), style state, camera and elements. */
  viewer: Viewer;
  /** Where the globe's canvas and its side panel go. */
  container: HTMLElement;
  side: HTMLElement;
}

interface Shown { id: string; tileset: Cesium3DTileset; style: string; heights: HeightFrame | null }

export class Globe {
  readonly cesium: CesiumWidget;
  readonly frame: GlobeFrame;
  readonly shown: Shown[] = [];
  /** Lines for the user (no CRS, a dataset left out, a style the tiles cannot give). */
  readonly notices: string[] = [];
  readonly ready: Promise<void>;
  elements: GlobeElements | null = null;
  private closeContext: (() => void) | null = null;
  private syncing = false;

  /**
   * The frame's CRS is one the server places (its tiles are on the globe) but proj4 here cannot use (the browser
   * has no EPSG table, core/placement.ts): the tilesets are shown where the server put them, the camera is
   * not carried between the views and the elements are not drawn.
   */
  readonly unplaced: boolean;

  private constructor(private readonly host: GlobeHost, unplaced: boolean) {
    const v = host.viewer;
    this.unplaced = unplaced;
    this.frame = globeFrame(v.points.frameDef, v.origin);
    const local = this.frame.local && !unplaced;
    // No ion: its default token would otherwise go along to any ion asset asked for by a default.
    Ion.defaultAccessToken = '';
    // CesiumWidget, not the widgets' Viewer: no geocoder, layer picker nor any other ion default, and no
    // knockout (its eval is refused by the server's CSP; vite.config.ts).
    this.cesium = new CesiumWidget(host.container, {
      baseLayer: local ? false : ImageryLayer.fromProviderAsync(TileMapServiceImageryProvider.fromUrl(buildModuleUrl('Assets/Textures/NaturalEarthII')), {}),
      terrainProvider: new EllipsoidTerrainProvider(),
      globe: local ? false : undefined, skyAtmosphere: local ? false : undefined, skyBox: local ? false : undefined,
      // Draw only when something changed (camera, tiles arriving): the machine's CPU stays free for the rest.
      requestRenderMode: true, maximumRenderTimeChange: Number.POSITIVE_INFINITY,
      // Points gain nothing from MSAA (EDL works on the resolved depth) nor from order-independent translucency;
      // both are full-screen passes: under SwiftShader a frame took ~1.5 s with them (800 × 520).
      msaaSamples: 1, orderIndependentTranslucency: false,
    });
    if (local) this.notices.push(LOCAL_NOTICE);
    if (unplaced) this.notices.push(`The coordinate system of ${v.datasets[0].info.name} is not known to the browser: shown where the server places it; the camera does not follow the 3D view and annotations are not drawn`);
    this.cesium.camera.moveEnd.addEventListener(() => this.syncBack());
    this.ready = this.load();
  }

  /** Opens the globe on the three.js view's scene (asks the first tileset whether it is on the globe when the frame has no CRS here). */
  static async open(host: GlobeHost): Promise<Globe> {
    const v = host.viewer;
    let unplaced = false;
    if (!v.points.frameDef && v.datasets.length) {
      const res = await fetch(tilesetUrl(v.datasets[0].id), { headers: authHeaders() }).catch(() => null);
      const json = res?.ok ? await res.json().catch(() => null) as { asset?: { extras?: { frame?: string } } } | null : null;
      unplaced = json?.asset?.extras?.frame === 'enu';
    }
    return new Globe(host, unplaced);
  }

  /** Whether tilesets are drawn in the local frame (no globe). */
  private get local(): boolean { return this.frame.local && !this.unplaced; }

  private async load(): Promise<void> {
    const v = this.host.viewer;
    const loads = v.datasets.map(async (d) => {
      const url = tilesetUrl(d.id);
      try {
        const tileset = await Cesium3DTileset.fromUrl(new Resource({ url, headers: authHeaders() }), {
          maximumScreenSpaceError: Math.max(1, v.view.maxSSE), cacheBytes: v.view.memoryMB * 2 ** 20,
          ...(this.local ? { modelMatrix: this.frame.modelMatrix } : {}),
        });
        const kind = (tileset.asset as { extras?: { frame?: string } }).extras?.frame;
        if ((kind === 'local') !== this.local) {
          tileset.destroy();
          this.notices.push(this.local ? `${d.info.name} has a coordinate system: not shown in the local frame` : `${d.info.name} has no coordinate system: not shown on the globe`);
          return;
        }
        this.cesium.scene.primitives.add(tileset);
        this.shown.push({ id: d.id, tileset, style: '', heights: heightFrame(tileset, d.info, !this.local, this.frame.zUnit) });
        // Unplaced: the camera starts over the first tileset instead of at the three.js view's pose.
        if (this.unplaced && this.shown.length === 1) { this.cesium.camera.viewBoundingSphere(tileset.boundingSphere); this.cesium.camera.lookAtTransform(Matrix4.IDENTITY); }
        await new Promise<void>((r) => { tileset.initialTilesLoaded.addEventListener(() => r()); setTimeout(r, 60_000); });
      } catch (e) {
        this.notices.push(`${d.info.name}: its 3D tiles could not be loaded (${(e as Error).message})`);
      }
    });
    this.restyle();
    if (!this.local) void this.loadRasters();
    const layer = v.annotations;
    if (layer && !this.unplaced) this.elements = new GlobeElements(this.cesium.entities, this.frame, layer, (ds, p) => v.datasets.find((x) => x.id === ds)?.placement.toFrame(p) ?? p);
    this.closeContext = await mountContext(this.cesium, this.host, (m) => this.notify(m));
    await Promise.all(loads);
    this.restyle();
    this.onChange();
    this.cesium.scene.requestRender();
  }

  /** Terrain from the first DTM with heightmap tiles, every orthophoto as imagery. */
  private async loadRasters(): Promise<void> {
    const all: RasterInfo[] = [];
    for (const d of this.host.viewer.datasets) {
      try { all.push(...await listRasters(d.id)); } catch (e) { this.notify(`${d.info.name}: its rasters could not be listed (${(e as Error).message})`); }
    }
    const dtms = all.filter((r) => r.name === 'dtm' && r.terrain && r.wgs84);
    if (dtms.length) this.cesium.terrainProvider = dtmTerrain(dtms, (m) => this.notify(m));
    for (const r of all.filter((x) => x.name === 'ortho' && x.wgs84)) this.cesium.imageryLayers.add(orthoLayer(r));
    this.terrain = dtms.length ? 'dtm' : 'ellipsoid';
    this.cesium.scene.requestRender();
  }

  /** 'dtm' once the derived terrain is in use, 'ellipsoid' without one (null: not decided yet). */
  terrain: 'dtm' | 'ellipsoid' | null = null;

  /** Each dataset's style from the three.js view's style state (called after every change of it). */
  restyle(): void {
    const v = this.host.viewer, b = v.points.bounds();
    const notes = new Set<string>();
    for (const s of this.shown) {
      const d = v.datasets.find((x) => x.id === s.id);
      if (!d) continue;
      const g = globeStyle({
        style: v.styleOf(d.id), info: d.info, heights: s.heights,
        elevation: b ? [b.min[2], b.max[2]] : [d.info.min[2], d.info.max[2]], valueRange: (name) => v.valueRangeOf(name, d),
      });
      const text = JSON.stringify(g.json);
      if (text !== s.style) { s.tileset.style = new Cesium3DTileStyle(g.json); s.style = text; }
      s.tileset.pointCloudShading = new PointCloudShading(g.shading);
      s.tileset.show = d.member.visible;
      if (g.note) notes.add(g.note);
    }
    this.styleNotes = [...notes];
    this.onChange();
    this.cesium.scene.requestRender();
  }

  private styleNotes: string[] = [];

  /** Every line for the user now. */
  get notice(): string | null {
    const all = [...this.notices, ...this.styleNotes];
    return all.length ? all.join(' · ') : null;
  }

  /** The panel redraws its notice. */
  onChange: () => void = () => {};

  private notify(message: string): void { this.notices.push(message); this.onChange(); }

  /** Shows the globe from the three.js view's camera. */
  show(pose: Pose): void {
    this.syncing = true;
    if (!this.unplaced) setCesiumCamera(this.cesium.camera, this.frame, pose);
    this.syncing = false;
    this.cesium.useDefaultRenderLoop = true;
    this.cesium.resize();
    this.cesium.scene.requestRender();
  }

  /** Stops drawing (the three.js view is back); returns the camera as a three.js pose. */
  hide(): Pose {
    this.cesium.useDefaultRenderLoop = false;
    return this.pose();
  }

  pose(): Pose {
    const c = this.cesium.camera, b = this.host.viewer.points.bounds();
    const centre: Vec3 = b ? [0, 1, 2].map((k) => (b.min[k] + b.max[k]) / 2) as Vec3 : this.host.viewer.origin;
    return cesiumToPose(this.frame, c.positionWC, c.directionWC, centre);
  }

  /** The globe camera moved: the three.js camera follows (so the link and a switch back keep the view). */
  private syncBack(): void {
    if (this.syncing || this.unplaced || !this.cesium.useDefaultRenderLoop) return;
    const p = this.pose();
    this.host.viewer.setCamera(p.position, p.target);
  }

  /** Page pixel (CSS px) of a workspace-frame point, or null behind the camera. */
  project(p: Vec3): [number, number] | null {
    const w = SceneTransforms.worldToWindowCoordinates(this.cesium.scene, this.frame.toEcef(p));
    if (!w) return null;
    const r = this.cesium.canvas.getBoundingClientRect();
    return [r.left + w.x, r.top + w.y];
  }

  /** The globe's surface height (frame z) under a frame point, from the terrain tiles loaded; null without. */
  groundHeight(p: Vec3): number | null {
    const globe = this.cesium.scene.globe;
    if (!globe) return null;
    const [lon, lat] = this.frame.toWgs84(p);
    const h = globe.getHeight(Cartographic.fromDegrees(lon, lat));
    return h === undefined ? null : h / this.frame.zUnit;
  }

  tilesLoaded(): boolean {
    const globe = this.cesium.scene.globe;
    return this.shown.length > 0 && this.shown.every((s) => s.tileset.tilesLoaded) && (!globe || (globe.tilesLoaded && this.terrain !== null));
  }

  camera(): { lon: number; lat: number; height: number; heading: number; pitch: number } {
    const c = this.cesium.camera, g = c.positionCartographic;
    return { lon: CMath.toDegrees(g.longitude), lat: CMath.toDegrees(g.latitude), height: g.height, heading: CMath.toDegrees(c.heading), pitch: CMath.toDegrees(c.pitch) };
  }

  destroy(): void {
    this.closeContext?.();
    this.elements?.destroy();
    this.cesium.destroy();
  }
}

/**
 * Where a tileset's heights are measured from: its root's origin (the dataset's box centre, at the centre's
 * height) and up axis, in ECEF. `curved`: on the globe (the local frame is flat).
 */
const tilesetUrl = (id: string) => new URL(`/api/datasets/${encodeURIComponent(id)}/3dtiles/tileset.json`, location.href).href;

function heightFrame(tileset: Cesium3DTileset, info: { min: Vec3; max: Vec3 }, curved: boolean, unit: number): HeightFrame {
  // The tileset's model matrix (the local frame's) times the root's transform (ENU → ECEF, or the shift back).
  const m = Matrix4.multiply(tileset.modelMatrix, tileset.root.transform, new Matrix4());
  const origin = Matrix4.getTranslation(m, new Cartesian3());
  const c = Matrix4.getColumn(m, 2, new Cartesian4());
  const up = Cartesian3.normalize(new Cartesian3(c.x, c.y, c.z), new Cartesian3());
  return { origin: [origin.x, origin.y, origin.z], up: [up.x, up.y, up.z], z0: (info.min[2] + info.max[2]) / 2, unit, curved };
}
