/**
 * Typed-array views into a wasm module's linear memory.
 *
 * Memory growth replaces `memory.buffer` (the old ArrayBuffer is detached), so
 * views are never cached by callers: `HeapArray.array` re-creates its view
 * whenever the buffer changed. Any kernel call may grow memory (kernels malloc
 * scratch space), so re-read `.array` after every call.
 */

export type TypedArray =
  | Int8Array
  | Uint8Array
  | Uint8ClampedArray
  | Int16Array
  | Uint16Array
  | Int32Array
  | Uint32Array
  | Float32Array
  | Float64Array
  | BigInt64Array
  | BigUint64Array;

export interface TypedArrayCtor<T extends TypedArray> {
  new (buffer: ArrayBufferLike, byteOffset: number, length: number): T;
  readonly BYTES_PER_ELEMENT: number;
}

/** The subset of a kernel module's exports the heap needs. */
export interface HeapExports {
  readonly memory: WebAssembly.Memory;
  malloc(bytes: number): number;
  free(ptr: number): void;
}

export class HeapArray<T extends TypedArray> {
  #view: T;
  #freed = false;
  constructor(
    private readonly heap: WasmHeap,
    private readonly ctor: TypedArrayCtor<T>,
    /** Byte address in wasm memory. */
    readonly ptr: number,
    /** Number of elements. */
    readonly length: number,
  ) {
    this.#view = new ctor(heap.buffer, ptr, length);
  }

  get byteLength(): number {
    return this.length * this.ctor.BYTES_PER_ELEMENT;
  }

  /** A live view (re-created after memory growth). Do not keep it across kernel calls. */
  get array(): T {
    if (this.#freed) throw new Error('HeapArray used after free()');
    if (this.#view.buffer !== this.heap.buffer) this.#view = new this.ctor(this.heap.buffer, this.ptr, this.length);
    return this.#view;
  }

  /** Copy `src` into this allocation (at element `offset`). */
  set(src: ArrayLike<number> | ArrayLike<bigint>, offset = 0): this {
    (this.array as unknown as { set(a: unknown, o: number): void }).set(src, offset);
    return this;
  }

  /** A copy that lives outside wasm memory (safe to keep after free / growth; transferable). */
  copyOut(): ReturnType<T['slice']> {
    return this.array.slice() as ReturnType<T['slice']>;
  }

  get freed(): boolean {
    return this.#freed;
  }

  free(): void {
    if (this.#freed) return;
    this.#freed = true;
    this.heap.free(this.ptr);
  }
}

export class WasmHeap {
  /** Increments every time the module notified a memory growth. */
  growthCount = 0;
  constructor(private readonly exports: HeapExports) {}

  get memory(): WebAssembly.Memory {
    return this.exports.memory;
  }

  get buffer(): ArrayBuffer {
    return this.exports.memory.buffer;
  }

  /** Raw malloc; throws on out-of-memory. Returns an unsigned byte address. */
  malloc(bytes: number): number {
    const ptr = this.exports.malloc(Math.max(1, bytes)) >>> 0;
    if (ptr === 0) throw new RangeError(`wasm malloc(${bytes}) failed: out of memory`);
    return ptr;
  }

  free(ptr: number): void {
    if (ptr) this.exports.free(ptr);
  }

  /** Allocate `length` elements of `ctor` (contents uninitialised). */
  alloc<T extends TypedArray>(ctor: TypedArrayCtor<T>, length: number): HeapArray<T> {
    if (!Number.isInteger(length) || length < 0) throw new RangeError(`invalid length ${length}`);
    const ptr = this.malloc(length * ctor.BYTES_PER_ELEMENT);
    return new HeapArray(this, ctor, ptr, length);
  }

  /** Allocate and copy `src` (or its first `length` elements) into wasm memory. */
  allocFrom<T extends TypedArray>(src: T, length: number = src.length): HeapArray<T> {
    const ctor = src.constructor as unknown as TypedArrayCtor<T>;
    const a = this.alloc(ctor, length);
    a.set(length === src.length ? src : (src.subarray(0, length) as T));
    return a;
  }

  /**
   * Run `fn` with an allocator whose allocations are all freed when `fn`
   * returns or throws (copy results out with `copyOut()` inside `fn`).
   */
  scoped<R>(fn: (scope: HeapScope) => R): R {
    const scope = new HeapScope(this);
    try {
      return fn(scope);
    } finally {
      scope.freeAll();
    }
  }
}

export class HeapScope {
  private readonly owned: HeapArray<TypedArray>[] = [];
  constructor(readonly heap: WasmHeap) {}
  alloc<T extends TypedArray>(ctor: TypedArrayCtor<T>, length: number): HeapArray<T> {
    const a = this.heap.alloc(ctor, length);
    this.owned.push(a as unknown as HeapArray<TypedArray>);
    return a;
  }
  allocFrom<T extends TypedArray>(src: T, length?: number): HeapArray<T> {
    const a = this.heap.allocFrom(src, length);
    this.owned.push(a as unknown as HeapArray<TypedArray>);
    return a;
  }
  freeAll(): void {
    for (const a of this.owned.splice(0)) a.free();
  }
}
