/**
 * The one binary layout of the objects a remote kernel task reads and writes (its arguments, its result):
 * a small JSON header for the structure and the scalars, then the bytes of every typed array, each at an
 * offset that is a multiple of 8 so a reader could view them in place. Typed arrays go as their raw bytes
 * (bit-exact floats, NaN payloads and -0 included), so a kernel on another host sees exactly the input the
 * local pool would have, and the coordinator exactly its result: what keeps outputs identical byte for byte.
 *
 *   "VPK1" | u32 LE header length | header JSON (UTF-8) | zero padding to 8 | array bytes (each padded to 8)
 *   header: { tree, arrays: [[constructor, byte offset from the first array, element count], …] }
 *
 * In the tree a typed array is `{ "$v:array": i }`; a number JSON cannot carry (NaN, ±Infinity, -0) is
 * `{ "$v:number": "NaN" }`. Plain objects, arrays, strings, booleans, null and finite numbers go as JSON.
 */

const MAGIC = 0x314b5056; // "VPK1" little-endian
const ARRAY = '$v:array';
const NUMBER = '$v:number';

type AnyTypedArray =
  | Int8Array | Uint8Array | Uint8ClampedArray | Int16Array | Uint16Array | Int32Array | Uint32Array
  | Float32Array | Float64Array | BigInt64Array | BigUint64Array;

const CTORS: Record<string, new (buffer: ArrayBuffer, byteOffset: number, length: number) => AnyTypedArray> = {
  Int8Array, Uint8Array, Uint8ClampedArray, Int16Array, Uint16Array, Int32Array, Uint32Array, Float32Array, Float64Array, BigInt64Array, BigUint64Array,
};

const pad8 = (n: number) => (n + 7) & ~7;

/** Encodes `value` (see the layout above); throws naming the path of anything it cannot carry. */
export function encodeObject(value: unknown): Buffer {
  const arrays: AnyTypedArray[] = [];
  const tree = toTree(value, arrays, '$');
  let offset = 0;
  const table: [string, number, number][] = arrays.map((a) => {
    const entry: [string, number, number] = [a.constructor.name, offset, a.length];
    offset += pad8(a.byteLength);
    return entry;
  });
  const header = Buffer.from(JSON.stringify({ tree, arrays: table }), 'utf8');
  const dataStart = pad8(8 + header.length);
  const out = Buffer.alloc(dataStart + offset);
  out.writeUInt32LE(MAGIC, 0);
  out.writeUInt32LE(header.length, 4);
  header.copy(out, 8);
  arrays.forEach((a, i) => out.set(new Uint8Array(a.buffer, a.byteOffset, a.byteLength), dataStart + table[i][1]));
  return out;
}

/** Decodes what `encodeObject` made; every typed array gets a buffer of its own (transferable to a worker). */
export function decodeObject<T = unknown>(buf: Uint8Array, what = 'object'): T {
  const b = Buffer.isBuffer(buf) ? buf : Buffer.from(buf.buffer, buf.byteOffset, buf.byteLength);
  if (b.length < 8 || b.readUInt32LE(0) !== MAGIC) throw new Error(`${what}: not a pipeline task object (no VPK1 header)`);
  const hl = b.readUInt32LE(4);
  if (8 + hl > b.length) throw new Error(`${what}: truncated header (${hl} bytes announced, ${b.length - 8} present)`);
  let head: { tree: unknown; arrays: [string, number, number][] };
  try {
    head = JSON.parse(b.subarray(8, 8 + hl).toString('utf8'));
  } catch (e) {
    throw new Error(`${what}: unreadable header (${(e as Error).message})`);
  }
  const dataStart = pad8(8 + hl);
  const arrays = head.arrays.map(([name, off, length], i) => {
    const Ctor = CTORS[name];
    if (!Ctor) throw new Error(`${what}: array ${i} has an unknown type "${name}"`);
    const bytes = length * (Ctor as unknown as { BYTES_PER_ELEMENT: number }).BYTES_PER_ELEMENT;
    const from = dataStart + off;
    if (from + bytes > b.length) throw new Error(`${what}: array ${i} (${name}[${length}]) runs past the end of the object`);
    const own = new ArrayBuffer(bytes);
    new Uint8Array(own).set(b.subarray(from, from + bytes));
    return new Ctor(own, 0, length);
  });
  return fromTree(head.tree, arrays, what) as T;
}

function toTree(v: unknown, arrays: AnyTypedArray[], at: string): unknown {
  if (typeof v === 'number') {
    if (Number.isFinite(v) && !Object.is(v, -0)) return v;
    return { [NUMBER]: Object.is(v, -0) ? '-0' : String(v) };
  }
  if (v === null || typeof v === 'string' || typeof v === 'boolean') return v;
  if (v === undefined) return undefined; // dropped from objects, as JSON does
  if (ArrayBuffer.isView(v)) {
    if (!(v.constructor.name in CTORS)) throw new Error(`cannot encode ${at}: a ${v.constructor.name}`);
    arrays.push(v as AnyTypedArray);
    return { [ARRAY]: arrays.length - 1 };
  }
  if (Array.isArray(v)) return v.map((x, i) => toTree(x, arrays, `${at}[${i}]`) ?? null);
  if (typeof v === 'object' && (Object.getPrototypeOf(v) === Object.prototype || Object.getPrototypeOf(v) === null)) {
    const o: Record<string, unknown> = {};
    for (const [k, x] of Object.entries(v)) {
      if (k === ARRAY || k === NUMBER) throw new Error(`cannot encode ${at}: the key "${k}" is reserved`);
      const t = toTree(x, arrays, `${at}.${k}`);
      if (t !== undefined) o[k] = t;
    }
    return o;
  }
  throw new Error(`cannot encode ${at}: a ${typeof v === 'object' ? (v as object).constructor?.name ?? 'object' : typeof v}`);
}

function fromTree(t: unknown, arrays: AnyTypedArray[], what: string): unknown {
  if (t === null || typeof t !== 'object') return t;
  if (Array.isArray(t)) return t.map((x) => fromTree(x, arrays, what));
  const o = t as Record<string, unknown>;
  if (ARRAY in o) {
    const a = arrays[o[ARRAY] as number];
    if (!a) throw new Error(`${what}: reference to a missing array ${String(o[ARRAY])}`);
    return a;
  }
  if (NUMBER in o) return o[NUMBER] === '-0' ? -0 : Number(o[NUMBER]);
  const out: Record<string, unknown> = {};
  for (const [k, x] of Object.entries(o)) out[k] = fromTree(x, arrays, what);
  return out;
}
