import type { TypedArray } from '@vantage/las';

// Monomorphic per element type: one loop shared by every array type was a hot spot.
function mm8(v: Uint8Array): [number, number] { let lo = 255, hi = 0; for (let i = 0; i < v.length; i++) { const t = v[i]; if (t < lo) lo = t; if (t > hi) hi = t; } return [lo, hi]; }
function mmI8(v: Int8Array): [number, number] { let lo = 127, hi = -128; for (let i = 0; i < v.length; i++) { const t = v[i]; if (t < lo) lo = t; if (t > hi) hi = t; } return [lo, hi]; }
function mm16(v: Uint16Array): [number, number] { let lo = 65535, hi = 0; for (let i = 0; i < v.length; i++) { const t = v[i]; if (t < lo) lo = t; if (t > hi) hi = t; } return [lo, hi]; }
function mmI16(v: Int16Array): [number, number] { let lo = 32767, hi = -32768; for (let i = 0; i < v.length; i++) { const t = v[i]; if (t < lo) lo = t; if (t > hi) hi = t; } return [lo, hi]; }
function mm32(v: Uint32Array): [number, number] { let lo = 2 ** 32, hi = -1; for (let i = 0; i < v.length; i++) { const t = v[i]; if (t < lo) lo = t; if (t > hi) hi = t; } return [lo, hi]; }
function mmI32(v: Int32Array): [number, number] { let lo = 2 ** 31, hi = -(2 ** 31); for (let i = 0; i < v.length; i++) { const t = v[i]; if (t < lo) lo = t; if (t > hi) hi = t; } return [lo, hi]; }
function mmF32(v: Float32Array): [number, number] { let lo = Infinity, hi = -Infinity; for (let i = 0; i < v.length; i++) { const t = v[i]; if (t < lo) lo = t; if (t > hi) hi = t; } return [lo, hi]; }
function mmF64(v: Float64Array): [number, number] { let lo = Infinity, hi = -Infinity; for (let i = 0; i < v.length; i++) { const t = v[i]; if (t < lo) lo = t; if (t > hi) hi = t; } return [lo, hi]; }

const MIN_MAX: Record<string, (v: TypedArray) => [number, number]> = {
  Uint8Array: (v) => mm8(v as Uint8Array), Int8Array: (v) => mmI8(v as Int8Array),
  Uint16Array: (v) => mm16(v as Uint16Array), Int16Array: (v) => mmI16(v as Int16Array),
  Uint32Array: (v) => mm32(v as Uint32Array), Int32Array: (v) => mmI32(v as Int32Array),
  Float32Array: (v) => mmF32(v as Float32Array), Float64Array: (v) => mmF64(v as Float64Array),
};

/** Widens `ranges` to the [min, max] of each column (64-bit integer columns have none). */
export function updateRanges(ranges: Record<string, [number, number]>, cols: Record<string, TypedArray>): void {
  for (const [name, a] of Object.entries(cols)) {
    const f = MIN_MAX[a.constructor.name];
    if (!f || a.length === 0) continue;
    const [lo, hi] = f(a);
    const r = ranges[name];
    if (r) { r[0] = Math.min(r[0], lo); r[1] = Math.max(r[1], hi); } else ranges[name] = [lo, hi];
  }
}

/** Widens `ranges` by a node's ranges of the named columns. */
export function mergeRanges(ranges: Record<string, [number, number]>, node: Record<string, [number, number]>, names: string[]): void {
  for (const name of names) {
    const v = node[name];
    if (!v) continue;
    const r = ranges[name];
    if (r) { r[0] = Math.min(r[0], v[0]); r[1] = Math.max(r[1], v[1]); } else ranges[name] = [v[0], v[1]];
  }
}
