// Build outputs that are not committed, each rebuilt only when older than its sources:
//  - packages/lod/dist: the worker-thread entries bundled into plain JS, so workers start without the
//    TypeScript loader (tsx in every worker cost about a second of CPU per ingest);
//  - apps/cli/dist: the CLI bundled into one plain JS file (loading the TypeScript sources through tsx took
//    about a second before any command ran); bin/vantage.js falls back to tsx when a source is newer;
//  - apps/web/dist: the web viewer (vite build).
import { build } from 'esbuild';
import { execFileSync } from 'node:child_process';
import fs from 'node:fs';
import path from 'node:path';
import { fileURLToPath, pathToFileURL } from 'node:url';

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

// Each bundled source keeps its own import.meta.url, so paths relative to a source (wasm, worker bundles,
// the web build, createRequire) resolve as they do under tsx.
const sourceUrls = {
  name: 'vantage-source-urls',
  setup(b) {
    b.onLoad({ filter: /\/(apps|packages)\/.*\.ts$/ }, async (args) => {
      const text = await fs.promises.readFile(args.path, 'utf8');
      const url = JSON.stringify(pathToFileURL(args.path).href);
      return { contents: text.replaceAll('import.meta.url', url), loader: 'ts' };
    });
  },
};

/** esbuild for Node: one ESM bundle per entry point. */
function bundle(entryPoints, outdir, extra = {}) {
  return build({
    entryPoints, outdir: path.join(root, outdir), outExtension: { '.js': '.mjs' },
    bundle: true, platform: 'node', format: 'esm', target: 'node20', sourcemap: 'linked', logLevel: 'warning',
    absWorkingDir: root, // metafile paths are relative to this
    ...extra,
    plugins: [...(extra.plugins ?? []), sourceUrls],
  });
}

const workers = ['worker'];
if (stale(workers.map((w) => `packages/lod/dist/${w}.mjs`), ['packages/lod/src', 'packages/las/src', 'packages/laz-encode/src', 'packages/codec/src', 'packages/wasm-kernels/src'])) {
  await bundle(Object.fromEntries(workers.map((e) => [e, path.join(root, `packages/lod/src/${e}.ts`)])), 'packages/lod/dist');
}

// The pipeline's kernel worker (packages/pipeline/src/pool.ts picks the bundle when it is fresh).
if (stale(['packages/pipeline/dist/kernel-worker.mjs'], ['packages/pipeline/src', 'packages/wasm-kernels/src', 'packages/las/src'])) {
  await bundle({ 'kernel-worker': path.join(root, 'packages/pipeline/src/kernel-worker.ts') }, 'packages/pipeline/dist');
}

// The CLI: workspace packages are bundled, npm dependencies stay external (native modules, their own files).
const cliSources = ['apps/cli/src', 'apps/cli/bin', 'apps/server/src', 'packages'];
if (stale(['apps/cli/dist/main.mjs', 'apps/cli/dist/inputs.json'], cliSources)) {
  fs.rmSync(path.join(root, 'apps/cli/dist'), { recursive: true, force: true }); // chunk names change between builds
  const result = await bundle({ main: path.join(root, 'apps/cli/src/main.ts') }, 'apps/cli/dist', {
    splitting: true, // the server and the scene generator load only for the commands that use them
    metafile: true,
    plugins: [{
      name: 'vantage-cli',
      setup(b) {
        b.onResolve({ filter: /^[^./]/ }, (args) => (args.path.startsWith('@vantage/') || path.isAbsolute(args.path) ? undefined : { path: args.path, external: true }));
      },
    }],
  });
  // The files the bundle was made from: bin/vantage.js uses it only while none of them is newer.
  const inputs = Object.keys(result.metafile.inputs).map((f) => path.relative(root, path.resolve(root, f))).filter((f) => !f.startsWith('node_modules'));
  fs.writeFileSync(path.join(root, 'apps/cli/dist/inputs.json'), JSON.stringify(inputs));
}

if (!process.argv.includes('--workers-only') && fs.existsSync(path.join(root, 'apps/web/index.html')) &&
    stale(['apps/web/dist/index.html'], ['apps/web/src', 'apps/web/index.html', 'apps/web/vite.config.ts', 'packages/codec/src'])) {
  execFileSync(process.execPath, [path.join(root, 'node_modules/vite/bin/vite.js'), 'build', path.join(root, 'apps/web'), '--logLevel', 'warn'], { stdio: 'inherit' });
}
