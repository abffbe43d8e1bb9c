// How the repository bundles TypeScript for Node (scripts/build.mjs, and the tests of the freshness check):
// esbuild, one ESM bundle per entry point, and beside each bundle the record of its inputs that fresh.mjs
// checks before anything runs the bundle instead of the sources.
import { build } from 'esbuild';
import fs from 'node:fs';
import path from 'node:path';
import { pathToFileURL } from 'node:url';
import { writeBundleInputs } from './fresh.mjs';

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

/**
 * Bundles `entryPoints` ({ name: absolute source path }) into `outdir` (relative to `root`) as `<name>.mjs`,
 * and records each bundle's inputs. `extra` goes to esbuild (splitting, plugins, …).
 */
export async function bundleForNode(root, entryPoints, outdir, extra = {}) {
  const started = Date.now();
  const result = await build({
    entryPoints, outdir: path.join(root, outdir), outExtension: { '.js': '.mjs' },
    bundle: true, platform: 'node', format: 'esm', target: 'node20', sourcemap: 'linked', logLevel: 'warning',
    absWorkingDir: root, // metafile paths are relative to this
    ...extra,
    metafile: true,
    plugins: [...(extra.plugins ?? []), sourceUrls],
  });
  const entries = new Set(Object.values(entryPoints).map((e) => path.resolve(root, e)));
  for (const [out, o] of Object.entries(result.metafile.outputs)) {
    // Every input of the build, not only the entry's own: with splitting, code the entry loads sits in
    // chunks (the chunks of dynamic imports count as entry points of their own in the metafile).
    if (o.entryPoint && entries.has(path.resolve(root, o.entryPoint))) writeBundleInputs(path.resolve(root, out), result.metafile, root, started);
  }
  return result;
}
