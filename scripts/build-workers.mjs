// Bundles the worker-thread entries into plain JS (packages/lod/dist), so workers start without
// the TypeScript loader: tsx in every worker costs about a second of CPU per ingest.
import { build } from 'esbuild';
import fs from 'node:fs';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

const root = path.resolve(path.dirname(fileURLToPath(import.meta.url)), '..');
const out = path.join(root, 'packages/lod/dist');
const entries = ['worker', 'decode-worker'];
const sources = ['packages/lod/src', 'packages/las/src', 'packages/laz-encode/src'].flatMap((d) =>
  fs.readdirSync(path.join(root, d)).map((f) => path.join(root, d, f)));
const newest = Math.max(...sources.map((f) => fs.statSync(f).mtimeMs));
const stale = entries.some((e) => !fs.existsSync(path.join(out, `${e}.mjs`)) || fs.statSync(path.join(out, `${e}.mjs`)).mtimeMs < newest);
if (stale) {
  await build({
    entryPoints: Object.fromEntries(entries.map((e) => [e, path.join(root, `packages/lod/src/${e}.ts`)])),
    outdir: out,
    outExtension: { '.js': '.mjs' },
    bundle: true,
    platform: 'node',
    format: 'esm',
    target: 'node20',
    sourcemap: 'linked',
    logLevel: 'warning',
  });
}
