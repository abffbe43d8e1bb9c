#!/usr/bin/env node
// Fails when a workspace's manifest disagrees with its imports: a package imported by its sources
// (src/, bin/, scripts/) that its package.json does not declare, or a dependency declared that no
// source imports. Tests may also use the root devDependencies (vitest, playwright-core, pcl.js, …).
// Why: npm's hoisting makes an undeclared import work here and break for anyone who installs one
// package alone; an unused declaration hides the real dependency floor (apps → packages → wasm).
import { readFileSync, readdirSync, statSync, existsSync } from 'node:fs';
import { builtinModules } from 'node:module';
import path from 'node:path';

const root = path.resolve(path.dirname(new URL(import.meta.url).pathname), '..');
const rootPkg = JSON.parse(readFileSync(path.join(root, 'package.json'), 'utf8'));
const builtins = new Set(builtinModules.flatMap((m) => [m, `node:${m}`]));
const SOURCE = /\.(?:[cm]?[jt]sx?)$/;
// Static imports/exports, dynamic import() and require() of a string literal.
const SPEC = /(?:(?:^|[\s}*])from\s*|\bimport\s*\(\s*|^\s*import\s+|\brequire(?:\.resolve)?\s*\(\s*)['"`]([^'"`]+)['"`]/gm;
// Declared for a reason no import shows (a binary a script runs, types only used by tsc).
const IMPLICIT = new Set(['tsx']);

function files(dir) {
  if (!existsSync(dir)) return [];
  const out = [];
  for (const name of readdirSync(dir)) {
    if (name === 'node_modules' || name === 'dist' || name === 'build') continue;
    const p = path.join(dir, name);
    if (statSync(p).isDirectory()) out.push(...files(p));
    else if (SOURCE.test(name) && !name.endsWith('.d.ts')) out.push(p);
  }
  return out;
}

function packageOf(spec) {
  if (spec.startsWith('.') || spec.startsWith('/') || builtins.has(spec) || spec.startsWith('node:')) return null;
  if (spec.startsWith('virtual:') || spec.includes('?')) return null; // bundler-only specifiers
  const parts = spec.split('/');
  return spec.startsWith('@') ? parts.slice(0, 2).join('/') : parts[0];
}

function importsIn(list) {
  const found = new Map(); // package → first file importing it
  for (const f of list) {
    // Comments out first: prose like "coded as differences from 'green'" is no import.
    const text = readFileSync(f, 'utf8').replace(/\/\*[\s\S]*?\*\//g, '').replace(/(^|[^:'"`\\])\/\/[^\n]*/g, '$1');
    for (const m of text.matchAll(SPEC)) {
      const pkg = packageOf(m[1]);
      if (pkg && !found.has(pkg)) found.set(pkg, path.relative(root, f));
    }
  }
  return found;
}

const problems = [];
const rootDev = new Set(Object.keys(rootPkg.devDependencies ?? {}));
for (const ws of ['packages', 'apps']) {
  for (const name of readdirSync(path.join(root, ws))) {
    const dir = path.join(root, ws, name);
    const manifestPath = path.join(dir, 'package.json');
    if (!existsSync(manifestPath)) continue;
    const pkg = JSON.parse(readFileSync(manifestPath, 'utf8'));
    const deps = new Set([...Object.keys(pkg.dependencies ?? {}), ...Object.keys(pkg.peerDependencies ?? {}), ...Object.keys(pkg.optionalDependencies ?? {})]);
    const dev = new Set(Object.keys(pkg.devDependencies ?? {}));
    const main = importsIn(['src', 'bin', 'scripts'].flatMap((d) => files(path.join(dir, d))).concat(files(dir).filter((f) => path.dirname(f) === dir)));
    const tests = importsIn(files(path.join(dir, 'test')));
    const rel = path.relative(root, manifestPath);
    for (const [dep, file] of main) {
      if (dep === pkg.name) continue;
      if (!deps.has(dep) && !dev.has(`@types/${dep}`) && !dev.has(dep)) problems.push(`${rel}: "${dep}" is imported by ${file} but not declared in dependencies`);
      else if (!deps.has(dep) && dev.has(dep) && !file.includes(`${path.sep}scripts${path.sep}`) && !/vite\.config/.test(file)) problems.push(`${rel}: "${dep}" is imported by ${file} but declared only as a devDependency`);
    }
    for (const [dep, file] of tests) {
      if (dep === pkg.name || deps.has(dep) || dev.has(dep) || rootDev.has(dep)) continue;
      problems.push(`${rel}: "${dep}" is imported by ${file} (a test) but declared neither here nor in the root devDependencies`);
    }
    for (const dep of deps) {
      if (!main.has(dep) && !IMPLICIT.has(dep)) problems.push(`${rel}: "${dep}" is declared in dependencies but no source imports it`);
    }
  }
}

if (problems.length) {
  for (const p of problems) process.stderr.write(`check-deps: ${p}\n`);
  process.stderr.write(`check-deps: ${problems.length} manifest problem(s)\n`);
  process.exit(1);
}
process.stdout.write('check-deps: every workspace manifest matches its imports\n');
