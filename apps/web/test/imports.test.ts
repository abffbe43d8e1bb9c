/**
 * What the viewer's modules import, followed through relative imports and the workspace packages: the core
 * reaches no three.js (a CesiumJS or panorama client can reuse it), and nothing the web bundle pulls in is a
 * Node built-in (the codecs must stay browser-safe). Type-only imports count too: they would tie the core's
 * API to three's types.
 */
import fs from 'node:fs';
import { builtinModules } from 'node:module';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { describe, expect, it } from 'vitest';

const WEB = path.resolve(path.dirname(fileURLToPath(import.meta.url)), '..');
const REPO = path.resolve(WEB, '../..');
const BUILTINS = new Set(builtinModules.flatMap((m) => [m, `node:${m}`]));
// Static imports and re-exports, side-effect imports, dynamic import(), and workers (new URL('./x.ts', import.meta.url)).
const SPEC = /\bfrom\s*['"]([^'"]+)['"]|^\s*import\s*['"]([^'"]+)['"]|\bimport\s*\(\s*['"]([^'"]+)['"]\s*\)|new URL\(\s*['"](\.[^'"]+)['"]\s*,\s*import\.meta\.url/gm;

/** Where a workspace package's export lives (`@vantage/codec` → packages/codec/src/index.ts). */
function resolveWorkspace(spec: string): string | null {
  const [scope, name, ...sub] = spec.split('/');
  const dir = fs.realpathSync(path.join(REPO, 'node_modules', scope, name));
  const pkg = JSON.parse(fs.readFileSync(path.join(dir, 'package.json'), 'utf8'));
  const key = sub.length ? `./${sub.join('/')}` : '.';
  const target = typeof pkg.exports === 'string' ? pkg.exports : pkg.exports?.[key] ?? (key === '.' ? pkg.main : undefined);
  return target ? path.join(dir, target) : null;
}

/** Every module reachable from `entries`, and every bare specifier (npm package or built-in) any of them imports. */
function importGraph(entries: string[]): { files: Set<string>; bare: Map<string, string> } {
  const files = new Set<string>();
  const bare = new Map<string, string>(); // specifier → first importing file
  const todo = [...entries];
  while (todo.length) {
    const f = todo.pop()!;
    if (files.has(f)) continue;
    files.add(f);
    const text = fs.readFileSync(f, 'utf8').replace(/\/\*[\s\S]*?\*\//g, '').replace(/(^|[^:'"`\\])\/\/[^\n]*/g, '$1');
    for (const m of text.matchAll(SPEC)) {
      const spec = m[1] ?? m[2] ?? m[3] ?? m[4];
      if (spec.startsWith('.')) {
        // TypeScript sources may import './x.js' for './x.ts' (NodeNext style)
        const target = path.resolve(path.dirname(f), spec);
        todo.push(!fs.existsSync(target) && target.endsWith('.js') ? target.replace(/\.js$/, '.ts') : target);
      }
      else if (spec.startsWith('@vantage/')) {
        const target = resolveWorkspace(spec);
        if (target) todo.push(target); else bare.set(spec, path.relative(REPO, f));
      } else if (!bare.has(spec)) bare.set(spec, path.relative(REPO, f));
    }
  }
  return { files, bare };
}

const sources = (dir: string) => fs.readdirSync(dir).filter((f) => f.endsWith('.ts')).map((f) => path.join(dir, f));

describe('viewer imports', () => {
  it('the core reaches nothing of three.js', () => {
    const core = sources(path.join(WEB, 'src/core'));
    expect(core.length).toBeGreaterThan(5);
    const { files, bare } = importGraph(core);
    const three = [...bare].filter(([spec]) => spec === 'three' || spec.startsWith('three/'));
    expect(three.map(([spec, by]) => `${by} imports ${spec}`)).toEqual([]);
    // nor a module of the three.js layer (which would bring three along)
    expect([...files].filter((f) => f.startsWith(path.join(WEB, 'src/three')))).toEqual([]);
  });

  it('nothing the web bundle pulls in is a Node built-in; the worker decodes with @vantage/codec', () => {
    const { files, bare } = importGraph([path.join(WEB, 'src/main.ts')]);
    expect(files.has(path.join(WEB, 'src/core/worker.ts'))).toBe(true); // followed through new URL(…)
    expect(files.has(path.join(REPO, 'packages/codec/src/layer.ts'))).toBe(true);
    expect(files.has(path.join(REPO, 'packages/codec/src/codec.ts'))).toBe(true);
    const node = [...bare].filter(([spec]) => BUILTINS.has(spec));
    expect(node.map(([spec, by]) => `${by} imports ${spec}`)).toEqual([]);
    // only npm packages the web app declares (three, proj4 for placing datasets, the app shell's clients)
    const declared = Object.keys(JSON.parse(fs.readFileSync(path.join(WEB, 'package.json'), 'utf8')).dependencies);
    const root = (spec: string) => (spec.startsWith('@') ? spec.split('/').slice(0, 2).join('/') : spec.split('/')[0]);
    expect([...bare.keys()].filter((spec) => !declared.includes(root(spec)))).toEqual([]);
  });
});
