/**
 * What `import … from 'cesium'` gives in the web app (vite.config.ts aliases it here; the types stay the
 * `cesium` package's): its engine, @cesium/engine, which is all the globe uses (CesiumWidget, not the
 * widgets' Viewer). The `cesium` package's own modules cannot be used: its prebuilt bundle carries the
 * widgets' knockout, whose eval at load the server's CSP refuses, and its Source/Cesium.js names exports
 * the installed engine (26.6, CesiumJS 1.148) no longer has. The engine re-exports the math classes that
 * moved to @cesium/core as deprecated proxies (a console warning each): those used here come from the core.
 */
export * from '@cesium/engine';
export {
  ArcType, Cartesian2, Cartesian3, Cartesian4, Cartographic, Color, Ellipsoid, Math, Matrix4, PolygonHierarchy, Rectangle,
} from '@cesium/core';
