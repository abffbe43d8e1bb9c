/**
 * Loads the standalone wasm kernels built by `wasm/build.sh` (no emscripten JS
 * glue). Works unchanged on the Node main thread, in `worker_threads` and in
 * browsers / web workers.
 */
import { WasmHeap } from './heap.ts';

export type KernelName = 'lod' | 'knn' | 'change' | 'raster';

export interface LoadKernelOptions {
  /** The module bytes (skips any file or network access). */
  wasmBytes?: Uint8Array | ArrayBuffer;
  /** An already compiled module, e.g. posted to a worker (fastest). */
  module?: WebAssembly.Module;
  /**
   * Where to get the module. Browsers: fetched (streaming compile when
   * possible). Node: `file:` URLs / paths are read from disk, http(s) fetched.
   * Default: `wasm/build/<name>.wasm` resolved relative to this package.
   */
  url?: string | URL;
  /** Receives what the module writes to stdout/stderr (default: console). */
  onOutput?: (fd: number, line: string) => void;
}

/** Thrown when a module's .wasm file does not exist (not built yet). */
export class KernelNotBuiltError extends Error {
  constructor(
    readonly kernel: string,
    readonly location: string,
  ) {
    super(
      `wasm kernel '${kernel}' is not built: ${location} does not exist. ` +
        'Run `npm run build:wasm` (bash wasm/build.sh; needs `apt-get install emscripten node-acorn`).',
    );
    this.name = 'KernelNotBuiltError';
  }
}

/** Thrown when the module calls WASI proc_exit (e.g. abort()). */
export class WasmExitError extends Error {
  constructor(readonly code: number) {
    super(`wasm module exited with code ${code} (abort or fatal error inside the kernel)`);
    this.name = 'WasmExitError';
  }
}

const isNode = typeof process !== 'undefined' && !!process.versions?.node && typeof window === 'undefined';

/** Default location of a built kernel, relative to this file (packages/wasm-kernels/src). */
export function defaultKernelUrl(name: KernelName): URL {
  return new URL(`../../../wasm/build/${name}.wasm`, import.meta.url);
}

function toUint8(bytes: Uint8Array | ArrayBuffer): Uint8Array {
  return bytes instanceof Uint8Array ? bytes : new Uint8Array(bytes);
}

async function readNodeFile(name: string, url: URL): Promise<Uint8Array> {
  const [{ readFile }, { fileURLToPath }] = await Promise.all([import('node:fs/promises'), import('node:url')]);
  const path = fileURLToPath(url);
  try {
    return await readFile(path);
  } catch (err) {
    if ((err as NodeJS.ErrnoException).code === 'ENOENT') throw new KernelNotBuiltError(name, path);
    throw err;
  }
}

async function fetchModule(name: string, url: URL): Promise<WebAssembly.Module> {
  const res = await fetch(url);
  if (!res.ok) {
    if (res.status === 404) throw new KernelNotBuiltError(name, url.href);
    throw new Error(`fetching wasm kernel '${name}' from ${url.href} failed: HTTP ${res.status}`);
  }
  const ct = res.headers.get('content-type') ?? '';
  if (typeof WebAssembly.compileStreaming === 'function' && ct.startsWith('application/wasm')) {
    return WebAssembly.compileStreaming(res);
  }
  return WebAssembly.compile(await res.arrayBuffer());
}

const moduleCache = new Map<string, Promise<WebAssembly.Module>>();

/**
 * Compile (and cache per location) a kernel module. Modules can be posted to
 * workers and instantiated there with `loadKernel(name, { module })`.
 */
export function compileKernel(name: KernelName, opts: LoadKernelOptions = {}): Promise<WebAssembly.Module> {
  if (opts.module) return Promise.resolve(opts.module);
  if (opts.wasmBytes) return WebAssembly.compile(toUint8(opts.wasmBytes) as BufferSource);
  const url = opts.url === undefined ? defaultKernelUrl(name) : new URL(String(opts.url), isNode ? `file://${process.cwd()}/` : globalThis.location?.href);
  const key = `${name}|${url.href}`;
  let p = moduleCache.get(key);
  if (!p) {
    p =
      isNode && url.protocol === 'file:'
        ? readNodeFile(name, url).then((b) => WebAssembly.compile(b as BufferSource))
        : fetchModule(name, url);
    p.catch(() => moduleCache.delete(key));
    moduleCache.set(key, p);
  }
  return p;
}

// ------------------------------------------------------------------ imports

const WASI_ESUCCESS = 0;
const WASI_EBADF = 8;
const WASI_ENOSYS = 52;
const WASI_ESPIPE = 70;

interface Env {
  memory(): WebAssembly.Memory;
  onGrowth(): void;
  onOutput: (fd: number, line: string) => void;
}

function wasiImports(env: Env): Record<string, (...args: number[]) => number | bigint | void> {
  const dv = () => new DataView(env.memory().buffer);
  const pending: Record<number, string> = { 1: '', 2: '' };
  const decoder = typeof TextDecoder !== 'undefined' ? new TextDecoder() : undefined;
  return {
    fd_write(fd: number, iovs: number, iovsLen: number, nwritten: number): number {
      if (fd !== 1 && fd !== 2) return WASI_EBADF;
      const view = dv();
      const mem = new Uint8Array(env.memory().buffer);
      let total = 0;
      for (let i = 0; i < iovsLen; i++) {
        const ptr = view.getUint32(iovs + i * 8, true);
        const len = view.getUint32(iovs + i * 8 + 4, true);
        pending[fd] += decoder ? decoder.decode(mem.subarray(ptr, ptr + len)) : String.fromCharCode(...mem.subarray(ptr, ptr + len));
        total += len;
      }
      let nl: number;
      while ((nl = pending[fd]!.indexOf('\n')) >= 0) {
        env.onOutput(fd, pending[fd]!.slice(0, nl));
        pending[fd] = pending[fd]!.slice(nl + 1);
      }
      view.setUint32(nwritten, total, true);
      return WASI_ESUCCESS;
    },
    proc_exit(code: number): never {
      throw new WasmExitError(code);
    },
    fd_close: () => WASI_ESUCCESS,
    fd_seek: () => WASI_ESPIPE,
    fd_read: () => WASI_EBADF,
    fd_fdstat_get: () => WASI_EBADF,
    environ_sizes_get(countPtr: number, sizePtr: number): number {
      const view = dv();
      view.setUint32(countPtr, 0, true);
      view.setUint32(sizePtr, 0, true);
      return WASI_ESUCCESS;
    },
    environ_get: () => WASI_ESUCCESS,
    args_sizes_get(countPtr: number, sizePtr: number): number {
      const view = dv();
      view.setUint32(countPtr, 0, true);
      view.setUint32(sizePtr, 0, true);
      return WASI_ESUCCESS;
    },
    args_get: () => WASI_ESUCCESS,
    clock_time_get(clockId: number, _precision: bigint, timePtr: number): number {
      const ms = clockId === 0 ? Date.now() : performance.now();
      dv().setBigUint64(timePtr, BigInt(Math.round(ms * 1e6)), true);
      return WASI_ESUCCESS;
    },
    random_get(ptr: number, len: number): number {
      const mem = new Uint8Array(env.memory().buffer, ptr, len);
      for (let off = 0; off < len; off += 65536) globalThis.crypto.getRandomValues(mem.subarray(off, Math.min(len, off + 65536)));
      return WASI_ESUCCESS;
    },
  } as unknown as Record<string, (...args: number[]) => number | bigint | void>;
}

function buildImports(module: WebAssembly.Module, env: Env): WebAssembly.Imports {
  const wasi = wasiImports(env);
  const envFns: Record<string, (...a: number[]) => unknown> = {
    emscripten_notify_memory_growth: () => env.onGrowth(),
    // change.wasm: this engine's cos, so that it computes exactly what the TypeScript it ports computes.
    js_cos: Math.cos,
  };
  const imports: Record<string, Record<string, WebAssembly.ImportValue>> = {};
  for (const imp of WebAssembly.Module.imports(module)) {
    const ns = (imports[imp.module] ??= {});
    if (imp.kind !== 'function') throw new Error(`wasm kernel imports unsupported ${imp.kind} ${imp.module}.${imp.name}`);
    let fn: ((...a: never[]) => unknown) | undefined;
    if (imp.module === 'wasi_snapshot_preview1') fn = wasi[imp.name] ?? (() => WASI_ENOSYS);
    else if (imp.module === 'env') fn = envFns[imp.name];
    ns[imp.name] =
      (fn as WebAssembly.ImportValue) ??
      (() => {
        throw new Error(`wasm kernel called unprovided import ${imp.module}.${imp.name}`);
      });
  }
  return imports;
}

/** Exports every kernel module has. */
export interface BaseExports {
  readonly memory: WebAssembly.Memory;
  malloc(bytes: number): number;
  free(ptr: number): void;
  kernel_version(): number;
  _initialize?(): void;
}

export interface RawInstance<E extends BaseExports> {
  readonly exports: E;
  readonly heap: WasmHeap;
}

/** Instantiate a compiled kernel module with WASI stubs (each call: fresh memory). */
export async function instantiateKernel<E extends BaseExports>(
  module: WebAssembly.Module,
  opts: Pick<LoadKernelOptions, 'onOutput'> = {},
): Promise<RawInstance<E>> {
  let heap: WasmHeap | undefined;
  let memory: WebAssembly.Memory | undefined;
  const env: Env = {
    memory: () => memory!,
    onGrowth: () => {
      if (heap) heap.growthCount++;
    },
    onOutput: opts.onOutput ?? ((fd, line) => (fd === 2 ? console.error(line) : console.log(line))),
  };
  const instance = await WebAssembly.instantiate(module, buildImports(module, env));
  const exports = instance.exports as unknown as E;
  memory = exports.memory;
  for (const fn of ['malloc', 'free', 'kernel_version'] as const) {
    if (typeof exports[fn] !== 'function') throw new Error(`wasm kernel does not export ${fn}()`);
  }
  exports._initialize?.();
  heap = new WasmHeap(exports);
  return { exports, heap };
}
