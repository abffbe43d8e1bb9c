// Build outputs that are not committed, each rebuilt only when older than its sources:
//  - packages/lod/dist: the worker-thread entries bundled into plain JS, so workers start without the
//    TypeScript loader (tsx in every worker cost about a second of CPU per ingest);
//  - apps/web/dist: the web viewer (vite build).
import { build } from 'esbuild';
import { execFileSync } from 'node:child_process';
import fs from 'node:fs';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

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

const workers = ['worker'];
if (stale(workers.map((w) => `packages/lod/dist/${w}.mjs`), ['packages/lod/src', 'packages/las/src', 'packages/laz-encode/src', 'packages/codec/src'])) {
  await build({
    entryPoints: Object.fromEntries(workers.map((e) => [e, path.join(root, `packages/lod/src/${e}.ts`)])),
    outdir: path.join(root, 'packages/lod/dist'),
    outExtension: { '.js': '.mjs' },
    bundle: true,
    platform: 'node',
    format: 'esm',
    target: 'node20',
    sourcemap: 'linked',
    logLevel: 'warning',
  });
}

// The pipeline's kernel worker (packages/pipeline/src/pool.ts picks the bundle when it is fresh).
if (stale(['packages/pipeline/dist/kernel-worker.mjs'], ['packages/pipeline/src', 'packages/wasm-kernels/src', 'packages/las/src'])) {
  await build({
    entryPoints: { 'kernel-worker': path.join(root, 'packages/pipeline/src/kernel-worker.ts') },
    outdir: path.join(root, 'packages/pipeline/dist'),
    outExtension: { '.js': '.mjs' },
    bundle: true,
    platform: 'node',
    format: 'esm',
    target: 'node20',
    sourcemap: 'linked',
    logLevel: 'warning',
  });
}

if (!process.argv.includes('--workers-only') && fs.existsSync(path.join(root, 'apps/web/index.html')) &&
    stale(['apps/web/dist/index.html'], ['apps/web/src', 'apps/web/index.html', 'apps/web/vite.config.ts', 'packages/codec/src'])) {
  execFileSync(process.execPath, [path.join(root, 'node_modules/vite/bin/vite.js'), 'build', path.join(root, 'apps/web'), '--logLevel', 'warn'], { stdio: 'inherit' });
}
