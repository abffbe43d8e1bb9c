// Whether an esbuild bundle may stand in for its sources: one check for every bundle of the repository (the
// CLI's, the worker threads'). The build (build.mjs here) records beside each bundle the files esbuild's
// metafile says went into it and when it started; a bundle is fresh while it exists and none of those files
// changed since. Nothing is listed by hand: an import added anywhere (another package, say) is in the next
// build's metafile, and a watched file that is edited makes the bundle stale at once.
// Plain JavaScript: the CLI launcher runs this before any TypeScript loader is registered.
import fs from 'node:fs';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

const pathOf = (f) => (f instanceof URL ? fileURLToPath(f) : String(f).startsWith('file:') ? fileURLToPath(String(f)) : String(f));

/** Where the bundle of an entry source is: `<package>/src/<name>.ts` → `<package>/dist/<name>.mjs`. */
export function bundleOf(source) {
  const file = pathOf(source);
  return path.join(path.dirname(path.dirname(file)), 'dist', `${path.basename(file).replace(/\.[cm]?[jt]s$/, '')}.mjs`);
}

/** The record of what a bundle was made from: `<name>.inputs.json` beside `<name>.mjs`. */
export function inputsFileOf(bundle) {
  return pathOf(bundle).replace(/\.[cm]?js$/, '') + '.inputs.json';
}

/**
 * Records the inputs of a build (esbuild's metafile, its paths relative to `workingDir`) for a bundle,
 * relative to the bundle's folder, and the time the build started.
 */
export function writeBundleInputs(bundle, metafile, workingDir, started) {
  const file = inputsFileOf(bundle);
  const dir = path.dirname(file);
  // Keys with a namespace ("virtual:…") are no files.
  const inputs = Object.keys(metafile.inputs).filter((k) => !/^[a-z][\w-]*:/.test(k)).map((k) => path.relative(dir, path.resolve(workingDir, k)));
  fs.writeFileSync(file, JSON.stringify({ started, inputs }));
}

/** True when the bundle and its inputs record exist and no input changed (or went away) since its build started. */
export function bundleIsFresh(bundle) {
  try {
    const file = inputsFileOf(bundle);
    const { started, inputs } = JSON.parse(fs.readFileSync(file, 'utf8'));
    if (typeof started !== 'number' || !Array.isArray(inputs) || !fs.existsSync(pathOf(bundle))) return false;
    const dir = path.dirname(file);
    for (const f of inputs) if (fs.statSync(path.resolve(dir, f)).mtimeMs > started) return false;
    return true;
  } catch {
    return false; // no bundle, no record, or an input moved away
  }
}
