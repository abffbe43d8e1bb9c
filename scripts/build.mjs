// Build outputs that are not committed, each rebuilt only when stale:
//  - packages/*/dist: the worker-thread entries bundled into plain JS, so workers start without the
//    TypeScript loader (tsx in every worker cost about a second of CPU per ingest);
//  - apps/cli/dist: the CLI bundled into one plain JS file (loading the TypeScript sources through tsx took
//    about a second before any command ran);
//  - apps/web/dist: the web viewer (vite build).
// Whether an esbuild bundle is stale is decided by the files its last build's metafile lists
// (packages/workers/src/fresh.mjs), the same check that decides at run time whether the bundle or the
// sources run: no list of source folders to keep in step with the imports.
import { execFileSync } from 'node:child_process';
import fs from 'node:fs';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { bundleForNode } from '../packages/workers/src/build.mjs';
import { bundleIsFresh, bundleOf } from '../packages/workers/src/fresh.mjs';

const root = path.resolve(path.dirname(fileURLToPath(import.meta.url)), '..');

function newest(paths) {
  let t = 0;
  for (const p of paths.map((x) => path.join(root, x))) {
    if (!fs.existsSync(p)) continue;
    const st = fs.statSync(p);
    t = Math.max(t, st.isDirectory() ? newest(fs.readdirSync(p).map((f) => path.relative(root, path.join(p, f)))) : st.mtimeMs);
  }
  return t;
}

function stale(outputs, sources) {
  const src = newest(sources);
  return outputs.some((o) => !fs.existsSync(path.join(root, o)) || fs.statSync(path.join(root, o)).mtimeMs < src);
}

// Worker threads started by a WorkerPool (@vantage/workers), which runs `dist/<name>.mjs` beside the source's
// `src/` while it is fresh.
const workerSources = ['packages/lod/src/worker.ts', 'packages/pipeline/src/kernel-worker.ts', 'packages/export/src/laz-worker.ts', 'packages/export/src/tiles3d-worker.ts', 'packages/panorama/src/worker.ts', 'packages/panorama/src/gzip-worker.ts'];
for (const src of workerSources) {
  const out = bundleOf(path.join(root, src));
  if (bundleIsFresh(out)) continue;
  await bundleForNode(root, { [path.basename(out, '.mjs')]: path.join(root, src) }, path.relative(root, path.dirname(out)));
}

// The CLI: workspace packages are bundled, npm dependencies stay external (native modules, their own files).
// bin/vantage.js runs the bundle while it is fresh.
const cliSource = 'apps/cli/src/main.ts';
if (!bundleIsFresh(bundleOf(path.join(root, cliSource)))) {
  fs.rmSync(path.join(root, 'apps/cli/dist'), { recursive: true, force: true }); // chunk names change between builds
  await bundleForNode(root, { main: path.join(root, cliSource) }, 'apps/cli/dist', {
    splitting: true, // the server and the scene generator load only for the commands that use them
    plugins: [{
      name: 'vantage-cli',
      setup(b) {
        b.onResolve({ filter: /^[^./]/ }, (args) => (args.path.startsWith('@vantage/') || path.isAbsolute(args.path) ? undefined : { path: args.path, external: true }));
      },
    }],
  });
}

if (!process.argv.includes('--workers-only') && fs.existsSync(path.join(root, 'apps/web/index.html')) &&
    stale(['apps/web/dist/index.html'], ['apps/web/src', 'apps/web/index.html', 'apps/web/vite.config.ts', 'packages/codec/src'])) {
  execFileSync(process.execPath, [path.join(root, 'node_modules/vite/bin/vite.js'), 'build', path.join(root, 'apps/web'), '--logLevel', 'warn'], { stdio: 'inherit' });
}
