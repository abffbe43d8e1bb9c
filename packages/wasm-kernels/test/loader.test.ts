import { spawnSync } from 'node:child_process';
import { readFileSync } from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { pathToFileURL } from 'node:url';
import { beforeAll, describe, expect, it } from 'vitest';
import {
  compileKernel,
  defaultKernelUrl,
  instantiateKernel,
  KernelNotBuiltError,
  loadKernel,
  WasmExitError,
  type BaseExports,
} from '../src/index.ts';
import { ensureWasmBuilt, REPO_ROOT } from './helpers.ts';

beforeAll(() => ensureWasmBuilt());

describe('loadKernel', () => {
  it('resolves the default location to wasm/build/<name>.wasm', () => {
    expect(defaultKernelUrl('lod').pathname).toBe(pathToFileURL(path.join(REPO_ROOT, 'wasm/build/lod.wasm')).pathname);
  });

  it('explains how to build when the wasm file is missing', async () => {
    const missing = pathToFileURL(path.join(os.tmpdir(), `vantage-missing-${process.pid}`, 'lod.wasm'));
    const err = await loadKernel('lod', { url: missing }).catch((e: unknown) => e);
    expect(err).toBeInstanceOf(KernelNotBuiltError);
    expect((err as Error).message).toMatch(/not built/);
    expect((err as Error).message).toContain('npm run build:wasm');
    expect((err as Error).message).toContain(missing.pathname);
  });

  it('accepts wasmBytes (Uint8Array and ArrayBuffer) and a compiled module', async () => {
    const bytes = readFileSync(path.join(REPO_ROOT, 'wasm/build/knn.wasm'));
    const a = await loadKernel('knn', { wasmBytes: new Uint8Array(bytes) });
    const b = await loadKernel('knn', { wasmBytes: bytes.buffer.slice(bytes.byteOffset, bytes.byteOffset + bytes.byteLength) });
    const c = await loadKernel('knn', { module: await compileKernel('knn') });
    for (const k of [a, b, c]) expect(k.sorMeanDistances(new Float32Array([0, 0, 0, 1, 0, 0]), 1)).toEqual(new Float32Array([1, 1]));
    // every instance has its own memory
    expect(a.memory).not.toBe(c.memory);
  });

  it('rejects a module that is not the named kernel and unknown names', async () => {
    const bytes = readFileSync(path.join(REPO_ROOT, 'wasm/build/knn.wasm'));
    await expect(loadKernel('lod', { wasmBytes: bytes })).rejects.toThrow(/does not export gather_fields/);
    await expect(loadKernel('nope' as 'lod')).rejects.toThrow();
  });

  it('routes WASI fd_write output, implements clock_time_get and turns proc_exit into an error', async () => {
    // Hand-written module (binaryen wasm-as) importing fd_write/proc_exit/clock_time_get:
    //   say(): fd_write(2, "hello\nwor") -> nwritten; now(): realtime ns; die(): proc_exit(3)
    const STUB =
      'AGFzbQEAAAABJAdgAX8AYAABf2AEf39/fwF/YAN/fn8Bf2ABfwF/YAABfmAAAAJuAxZ3YXNpX3NuYXBzaG90X3ByZXZpZXcxCGZkX3dyaXRlAAIWd2FzaV9zbmFwc2hvdF9wcmV2aWV3MQlwcm9jX2V4aXQAABZ3YXNpX3NuYXBzaG90X3ByZXZpZXcxDmNsb2NrX3RpbWVfZ2V0AAMDBwYEAAEBBQYFAwEAAQc9BwZtZW1vcnkCAAZtYWxsb2MAAwRmcmVlAAQOa2VybmVsX3ZlcnNpb24ABQNzYXkABgNub3cABwNkaWUACApJBgUAQYAICwMAAQsEAEEHCyAAQQBBEDYCAEEEQQk2AgBBAkEAQQFBCBAAGkEIKAIACxAAQQBCAEEgEAIaQSApAwALBgBBAxABCwsPAQBBEAsJaGVsbG8Kd29y';
    const module = await WebAssembly.compile(Buffer.from(STUB, 'base64'));
    const lines: Array<[number, string]> = [];
    const { exports } = await instantiateKernel<BaseExports & { say(): number; now(): bigint; die(): void }>(module, {
      onOutput: (fd, line) => lines.push([fd, line]),
    });
    expect(exports.kernel_version()).toBe(7);
    expect(exports.say()).toBe(9);
    expect(lines).toEqual([[2, 'hello']]); // "wor" stays buffered until a newline
    const ns = Number(exports.now());
    expect(Math.abs(ns / 1e6 - Date.now())).toBeLessThan(60_000);
    expect(() => exports.die()).toThrow(WasmExitError);
  });
});

describe('wasm/build.sh', () => {
  it('is a no-op when up to date and explains how to install emcc when missing', () => {
    const up = spawnSync('bash', ['wasm/build.sh'], { cwd: REPO_ROOT, encoding: 'utf8' });
    expect(up.status).toBe(0);
    expect(up.stdout).toContain('up to date');
    const r = spawnSync('bash', ['wasm/build.sh'], { cwd: REPO_ROOT, encoding: 'utf8', env: { ...process.env, EMCC: '/nonexistent/emcc' } });
    expect(r.status).toBe(127);
    expect(r.stderr).toContain('apt-get install emscripten node-acorn');
  });
});
