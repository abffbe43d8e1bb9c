/** Where the bundle of an entry source is: `<package>/src/<name>.ts` → `<package>/dist/<name>.mjs`. */
export function bundleOf(source: URL | string): string;
/** The record of what a bundle was made from: `<name>.inputs.json` beside `<name>.mjs`. */
export function inputsFileOf(bundle: URL | string): string;
/** Records the inputs of a build (esbuild's metafile) for a bundle, and the time the build started. */
export function writeBundleInputs(bundle: URL | string, metafile: { inputs: Record<string, unknown> }, workingDir: string, started: number): void;
/** True when the bundle and its inputs record exist and no input changed (or went away) since its build started. */
export function bundleIsFresh(bundle: URL | string): boolean;
