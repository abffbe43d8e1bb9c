import { execFileSync } from 'node:child_process';
import { fileURLToPath } from 'node:url';
import path from 'node:path';
export { rng } from '../../../tests/random.ts';

export const REPO_ROOT = path.resolve(path.dirname(fileURLToPath(import.meta.url)), '../../..');

/** Build the wasm kernels (idempotent; fast when up to date). */
export function ensureWasmBuilt(): void {
  execFileSync('bash', [path.join(REPO_ROOT, 'wasm/build.sh')], { cwd: REPO_ROOT, stdio: ['ignore', 'ignore', 'inherit'] });
}


export function randomInts(n: number, lo: number, hi: number, rand: () => number): Int32Array {
  const a = new Int32Array(n);
  for (let i = 0; i < n; i++) a[i] = lo + Math.floor(rand() * (hi - lo));
  return a;
}

export function expectArraysEqual(a: ArrayLike<number | bigint>, b: ArrayLike<number | bigint>): void {
  if (a.length !== b.length) throw new Error(`length ${a.length} !== ${b.length}`);
  for (let i = 0; i < a.length; i++) {
    if (a[i] !== b[i]) throw new Error(`arrays differ at ${i}: ${a[i]} !== ${b[i]}`);
  }
}
