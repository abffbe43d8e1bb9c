/**
 * What `import … from 'cesium'` gives in the web app (vite.config.ts aliases it here): the engine, which is
 * all the globe uses. The `cesium` package's own modules cannot be used: its prebuilt bundle carries the
 * widgets' knockout, whose eval at load the server's CSP refuses, and its Source/Cesium.js names exports the
 * installed @cesium/engine (26.6) no longer has. The engine's math re-exports are deprecated proxies of
 * @cesium/core's classes (a one-time console warning): the globe's own modules import @cesium/core.
 */
export * from '@cesium/engine';
