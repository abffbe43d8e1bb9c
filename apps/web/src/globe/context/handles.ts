/**
 * One context layer in Cesium: imagery (WMS, WMTS, XYZ) as an ImageryLayer, GeoJSON and KML as a data source,
 * 3D Tiles as a tileset primitive. Each handle shows, hides and fades its layer in place (no reload), and
 * reports what fails through `fail` (loading, or later tiles) instead of throwing: a broken layer must never
 * break the scene around it.
 */
import * as Cesium from 'cesium';
// Colours and time are @cesium/core's (the engine only re-exports them as deprecated proxies).
import { Color, JulianDate } from '@cesium/core';
import { authHeaders } from '../../api.ts';
import { describeError, tileErrorText } from './errors.ts';
import type { ContextLayer, GlobeViewer } from './types.ts';

export interface LayerHandle {
  /** Settles when the layer is loaded or has failed (never rejects). */
  ready: Promise<void>;
  apply(l: ContextLayer): void;
  destroy(): void;
  /** The imagery layer of a WMS / WMTS / XYZ layer (kept in the list's order). */
  imagery?: Cesium.ImageryLayer;
}

export type Report = (what: string, permanent?: boolean) => void;

const visibleOf = (l: ContextLayer) => l.visible !== false;
const opacityOf = (l: ContextLayer) => (typeof l.opacity === 'number' ? Math.min(1, Math.max(0, l.opacity)) : 1);

/**
 * The URL as Cesium fetches it: paths of this server carry the tab's share-link header (a guest's only
 * credential); other servers get nothing of ours.
 */
export function resourceOf(url: string): Cesium.Resource | string {
  return url.startsWith('/api/') ? new Cesium.Resource({ url, headers: authHeaders() }) : url;
}

/** What changes a layer's source: any of these is a new Cesium object; visibility and opacity are not. */
export function sourceKey(l: ContextLayer): string {
  return JSON.stringify([l.kind, l.url, l.layers, l.layer, l.style, l.tileMatrixSetID, l.format]);
}

function imageryProvider(l: ContextLayer): Cesium.ImageryProvider {
  const url = resourceOf(l.url);
  if (l.kind === 'wms') {
    return new Cesium.WebMapServiceImageryProvider({
      url, layers: l.layers ?? '', enablePickFeatures: false,
      parameters: { format: l.format ?? 'image/png', transparent: true },
    });
  }
  if (l.kind === 'wmts') {
    return new Cesium.WebMapTileServiceImageryProvider({
      url, layer: l.layer ?? '', style: l.style ?? 'default', tileMatrixSetID: l.tileMatrixSetID ?? '', format: l.format ?? 'image/png',
    });
  }
  return new Cesium.UrlTemplateImageryProvider({ url, enablePickFeatures: false });
}

/**
 * An imagery layer. A tile that fails is not retried (Cesium's default would ask again for a server that is
 * not there); the layer is reported broken while no tile has loaded, and well again once one does, so a
 * server that answers 404 outside its coverage is not called broken for the tiles it lacks.
 */
function imagery(viewer: GlobeViewer, l: ContextLayer, fail: Report, ok: () => void): LayerHandle {
  const provider = imageryProvider(l);
  let loaded = 0, failed = 0;
  const request = provider.requestImage.bind(provider);
  provider.requestImage = ((x: number, y: number, level: number, req?: Cesium.Request) => {
    const p = request(x, y, level, req);
    p?.then(() => { if (loaded++ === 0 && failed) ok(); }, () => { /* reported by errorEvent */ });
    return p;
  }) as typeof provider.requestImage;
  const off = provider.errorEvent.addEventListener((err: Cesium.TileProviderError) => {
    err.retry = false;
    failed++;
    if (!loaded) fail(`its map tiles do not load (${tileErrorText(err)})`);
  });
  const layer = viewer.imageryLayers.addImageryProvider(provider);
  return {
    ready: Promise.resolve(),
    imagery: layer,
    apply(x) { layer.show = visibleOf(x); layer.alpha = opacityOf(x); },
    destroy() {
      off();
      if (!viewer.isDestroyed()) viewer.imageryLayers.remove(layer, true);
    },
  };
}

/**
 * Fading a data source: every colour its entities have (fills, lines, points, markers) times the opacity,
 * from the colours they were loaded with, so fading is reversible.
 */
function fader(ds: Cesium.DataSource): (opacity: number) => void {
  const now = JulianDate.now();
  type Slot = { set: (c: Color) => void; base: Color };
  const slots: Slot[] = [];
  const colour = (p: Cesium.Property | undefined): Color | undefined => {
    const v = p?.getValue(now);
    return v instanceof Color ? v.clone() : undefined;
  };
  const material = (g: { material?: Cesium.MaterialProperty } | undefined) => {
    const m = g?.material;
    if (m instanceof Cesium.ColorMaterialProperty) {
      const base = colour(m.color);
      if (base) slots.push({ base, set: (c) => { m.color = new Cesium.ConstantProperty(c); } });
    }
  };
  for (const e of ds.entities.values) {
    material(e.polygon); material(e.polyline); material(e.ellipse); material(e.rectangle); material(e.wall);
    if (e.polygon?.outlineColor) { const g = e.polygon, base = colour(g.outlineColor); if (base) slots.push({ base, set: (c) => { g.outlineColor = new Cesium.ConstantProperty(c); } }); }
    if (e.point) { const g = e.point, base = colour(g.color) ?? Color.WHITE.clone(); slots.push({ base, set: (c) => { g.color = new Cesium.ConstantProperty(c); } }); }
    if (e.billboard) { const g = e.billboard, base = colour(g.color) ?? Color.WHITE.clone(); slots.push({ base, set: (c) => { g.color = new Cesium.ConstantProperty(c); } }); }
    if (e.label) { const g = e.label, base = colour(g.fillColor) ?? Color.WHITE.clone(); slots.push({ base, set: (c) => { g.fillColor = new Cesium.ConstantProperty(c); } }); }
  }
  let last = 1;
  return (opacity) => {
    if (opacity === last) return;
    last = opacity;
    for (const s of slots) s.set(s.base.withAlpha(s.base.alpha * opacity));
  };
}

/**
 * Frames for a data source just added, while Cesium builds its geometry (in its workers). The globe draws on
 * demand (requestRenderMode) and geometry that arrives later asks for no frame by itself: without this an
 * uploaded file appeared only at the next camera move. Nothing public tells when an entity's primitive is
 * built: `dataSourceDisplay.ready` stays true once any source was ready, and the display's per-entity
 * bounding-sphere state (private) throws in this build. So: a frame every 100 ms for 3 s (in Chromium with
 * SwiftShader a one-feature file was drawn within 0.3 s of being added).
 */
function drawn(viewer: GlobeViewer): Promise<void> {
  const t0 = performance.now();
  return new Promise((resolve) => {
    const tick = () => {
      if (viewer.isDestroyed()) return resolve();
      viewer.scene.requestRender();
      if (performance.now() - t0 > 3000) return resolve();
      setTimeout(tick, 100);
    };
    tick();
  });
}

/** GeoJSON or KML: fetched and parsed by Cesium, added as a data source when (and if) it loads. */
function dataSource(viewer: GlobeViewer, l: ContextLayer, fail: Report): LayerHandle {
  let ds: Cesium.DataSource | null = null, fade: ((o: number) => void) | null = null, gone = false, current = l;
  const what = l.kind === 'kml' ? 'KML' : 'GeoJSON';
  const load = l.kind === 'kml'
    ? Cesium.KmlDataSource.load(resourceOf(l.url), { camera: viewer.scene.camera, canvas: viewer.scene.canvas })
    : Cesium.GeoJsonDataSource.load(resourceOf(l.url));
  const ready = (load as Promise<Cesium.DataSource>).then(async (d) => {
    if (gone || viewer.isDestroyed()) { d.entities.removeAll(); return; }
    ds = d;
    fade = fader(d);
    await viewer.dataSources.add(d);
    apply(current);
    await drawn(viewer);
  }, (e: unknown) => {
    if (!gone) fail(`the ${what} could not be loaded (${describeError(e)})`, true);
  });
  let faded = 1;
  function apply(x: ContextLayer): void {
    current = x;
    if (!ds) return;
    ds.show = visibleOf(x);
    const o = opacityOf(x);
    fade?.(o);
    // A colour going from opaque to translucent (or back) moves the geometry to another batch, built anew.
    if (o !== faded) { faded = o; void drawn(viewer); }
  }
  return {
    ready,
    apply,
    destroy() {
      gone = true;
      if (ds && !viewer.isDestroyed()) viewer.dataSources.remove(ds, true);
      ds = null;
    },
  };
}

/** A 3D Tiles tileset (a city model): faded through its style (HIGHLIGHT blending multiplies the tile colours). */
function tileset(viewer: GlobeViewer, l: ContextLayer, fail: Report): LayerHandle {
  let ts: Cesium.Cesium3DTileset | null = null, gone = false, current = l, fadedTo = 1;
  const ready = Cesium.Cesium3DTileset.fromUrl(resourceOf(l.url)).then((t) => {
    if (gone || viewer.isDestroyed()) { t.destroy(); return; }
    let told = false;
    t.tileFailed.addEventListener((e: { url?: string; message?: string }) => {
      if (told) return;
      told = true;
      fail(`some of its tiles do not load (${String(e.message ?? 'unknown error').slice(0, 160)})`);
    });
    ts = viewer.scene.primitives.add(t) as Cesium.Cesium3DTileset;
    apply(current);
  }, (e: unknown) => {
    if (!gone) fail(`the tileset could not be loaded (${describeError(e)})`, true);
  });
  function apply(x: ContextLayer): void {
    current = x;
    if (!ts) return;
    ts.show = visibleOf(x);
    const o = opacityOf(x);
    if (o !== fadedTo) {
      fadedTo = o;
      ts.style = o < 1 ? new Cesium.Cesium3DTileStyle({ color: `color('white', ${o.toFixed(3)})` }) : undefined;
    }
  }
  return {
    ready,
    apply,
    destroy() {
      gone = true;
      if (ts && !viewer.isDestroyed()) viewer.scene.primitives.remove(ts);
      ts = null;
    },
  };
}

/** The Cesium side of a layer; a constructor that throws (bad options) is reported like a failed load. */
export function createHandle(viewer: GlobeViewer, l: ContextLayer, fail: Report, ok: () => void): LayerHandle {
  try {
    if (l.kind === 'geojson' || l.kind === 'kml') return dataSource(viewer, l, fail);
    if (l.kind === '3dtiles') return tileset(viewer, l, fail);
    return imagery(viewer, l, fail, ok);
  } catch (e) {
    fail(`it could not be set up (${describeError(e)})`, true);
    return { ready: Promise.resolve(), apply() {}, destroy() {} };
  }
}

