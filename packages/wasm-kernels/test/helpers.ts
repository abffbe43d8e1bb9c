import { execFileSync } from 'node:child_process';
import { fileURLToPath } from 'node:url';
import path from 'node:path';

export const REPO_ROOT = path.resolve(path.dirname(fileURLToPath(import.meta.url)), '../../..');

/** Build the wasm kernels (idempotent; fast when up to date). */
export function ensureWasmBuilt(): void {
  execFileSync('bash', [path.join(REPO_ROOT, 'wasm/build.sh')], { cwd: REPO_ROOT, stdio: ['ignore', 'ignore', 'inherit'] });
}

/** Deterministic PRNG (mulberry32). */
export function rng(seed: number): () => number {
  let a = seed >>> 0;
  return () => {
    a = (a + 0x6d2b79f5) >>> 0;
    let t = a;
    t = Math.imul(t ^ (t >>> 15), t | 1);
    t ^= t + Math.imul(t ^ (t >>> 7), t | 61);
    return ((t ^ (t >>> 14)) >>> 0) / 4294967296;
  };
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
