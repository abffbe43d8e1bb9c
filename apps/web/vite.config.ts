import { defineConfig, type Plugin } from 'vite';
import fs from 'node:fs';
import path from 'node:path';
import { createRequire } from 'node:module';
import { fileURLToPath } from 'node:url';

/**
 * CesiumJS (the globe view) runs its workers, the NaturalEarthII imagery, its textures and its widget CSS
 * from static files next to the app: `<app>/cesium/` (CESIUM_BASE_URL = './cesium/', set before the dynamic
 * import in globe/load.ts). They are copied into dist/cesium at build time and served by the dev server from
 * node_modules, without a copy plugin from npm.
 *
 * `cesium` is aliased to its engine (src/globe/cesium.ts: CesiumWidget, no Viewer widgets): the widgets
 * bundle knockout, whose `(0, eval)("this")` at load is refused by the server's CSP (script-src without
 * 'unsafe-eval'). The static files are the engine's own build, so its workers match its code.
 */
const CESIUM_BUILD = path.join(path.dirname(createRequire(import.meta.url).resolve('@cesium/engine/package.json')), 'Build');
const CESIUM_DIRS = ['Workers', 'Assets', 'ThirdParty', 'Widgets'];
const TYPES: Record<string, string> = {
  '.js': 'text/javascript', '.css': 'text/css', '.json': 'application/json', '.wasm': 'application/wasm', '.png': 'image/png',
  '.jpg': 'image/jpeg', '.svg': 'image/svg+xml', '.xml': 'application/xml', '.glb': 'model/gltf-binary', '.gif': 'image/gif',
};

function cesiumStatic(): Plugin {
  let outDir = '';
  return {
    name: 'vantage-cesium-static',
    configResolved(c) { outDir = path.resolve(c.root, c.build.outDir); },
    writeBundle() {
      for (const d of CESIUM_DIRS) fs.cpSync(path.join(CESIUM_BUILD, d), path.join(outDir, 'cesium', d), { recursive: true });
    },
    configureServer(server) {
      server.middlewares.use('/cesium', (req, res, next) => {
        const rel = decodeURIComponent((req.url ?? '/').split('?')[0]).replace(/^\/+/, '');
        const file = path.resolve(CESIUM_BUILD, rel);
        // Only the four folders Cesium reads at run time, and nothing outside them.
        if (!CESIUM_DIRS.includes(rel.split('/')[0]) || !file.startsWith(CESIUM_BUILD + path.sep) || !fs.existsSync(file) || !fs.statSync(file).isFile()) return next();
        res.setHeader('Content-Type', TYPES[path.extname(file).toLowerCase()] ?? 'application/octet-stream');
        fs.createReadStream(file).pipe(res);
      });
    },
  };
}

/**
 * The app's pages: the viewer (index.html), the phone viewer of server-rendered panoramas (thin.html, served
 * at /thin) and the WebXR headset viewer (xr.html, at /xr). The thin pages never load three.js's point
 * pipeline or Cesium; each page is its own entry, so they share only the chunks they import.
 */
const root = fileURLToPath(new URL('.', import.meta.url));
const pages = Object.fromEntries(['index', 'thin', 'xr'].filter((p) => fs.existsSync(path.join(root, `${p}.html`))).map((p) => [p, path.join(root, `${p}.html`)]));

export default defineConfig({
  root,
  base: './',
  // `cesium` → the engine (globe/cesium.ts says why).
  resolve: { alias: [{ find: /^cesium$/, replacement: fileURLToPath(new URL('./src/globe/cesium.ts', import.meta.url)) }] },
  plugins: [cesiumStatic()],
  server: { proxy: { '/api': 'http://127.0.0.1:8080' } },
  worker: { format: 'es' },
  build: { outDir: 'dist', emptyOutDir: true, target: 'es2022', chunkSizeWarningLimit: 6000, rollupOptions: { input: pages } },
});
