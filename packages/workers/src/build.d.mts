import type { BuildOptions, BuildResult } from 'esbuild';
/** Bundles `entryPoints` ({ name: absolute source path }) into `outdir` (relative to `root`), recording each bundle's inputs. */
export function bundleForNode(root: string, entryPoints: Record<string, string>, outdir: string, extra?: BuildOptions): Promise<BuildResult<{ metafile: true }>>;
