/**
 * User context layers of a workspace on the globe (issue 15): WMS, WMTS and XYZ imagery, GeoJSON and KML
 * overlays (by URL or uploaded), 3D Tiles of city models, from the render configuration's `contextLayers`.
 * The globe (globe/context-host.ts) creates a ContextLayers when it opens on a workspace, calls
 * `set(renderConfig.contextLayers ?? [])`, and mounts the panel in its side panel.
 */
export { ContextLayers } from './layers.ts';
export { mountContextPanel, type ContextPanelContext } from './panel.ts';
export type { ContextLayer, ContextLayerKind, GlobeViewer, LayerStatus } from './types.ts';
