/**
 * The colour styles of Vantage's point views, framework-free: one home for the style names, the colour ramps
 * and the ASPRS class palette, so that the three.js viewer (apps/web/src/material.ts: as GPU textures), the
 * globe (Cesium styles) and the server's panorama renderer (@vantage/panorama: as lookup tables) colour a
 * point the same way.
 */
import { ASPRS_CLASS_NAMES } from '@vantage/las/classes';

export const STYLES = ['rgb', 'elevation', 'intensity', 'classification', 'returns', 'attribute'] as const;
export type StyleName = (typeof STYLES)[number];
export const SIZE_MODES = ['fixed', 'attenuated', 'adaptive'] as const;
export type SizeMode = (typeof SIZE_MODES)[number];
export const RAMPS = ['viridis', 'turbo', 'spectral', 'gray', 'diverging'] as const;
export type RampName = (typeof RAMPS)[number];

/** ASPRS classification palette: the class names of @vantage/las, Potree-like colours. */
export const ASPRS_COLORS: Readonly<Record<number, readonly [number, number, number]>> = {
  0: [128, 128, 128],
  1: [170, 170, 170],
  2: [161, 82, 46],
  3: [0, 255, 0],
  4: [0, 204, 0],
  5: [0, 153, 0],
  6: [255, 168, 0],
  7: [255, 0, 255],
  8: [255, 0, 0],
  9: [0, 0, 255],
  10: [84, 84, 84],
  11: [60, 60, 60],
  12: [255, 255, 0],
  13: [255, 255, 128],
  14: [255, 200, 80],
  15: [200, 60, 200],
  16: [200, 200, 255],
  17: [128, 0, 0],
  18: [255, 0, 128],
};
/** The colour of a class without an entry in the palette. */
export const UNKNOWN_CLASS_COLOR: readonly [number, number, number] = [200, 200, 200];
/** The colour of a point without a value of the attribute its style colours by (a layer's no-data). */
export const NO_VALUE_COLOR: readonly [number, number, number] = [115, 115, 115];

export const ASPRS: Record<number, { name: string; color: [number, number, number] }> = Object.fromEntries(
  Object.entries(ASPRS_COLORS).map(([c, color]) => [c, { name: ASPRS_CLASS_NAMES[Number(c)], color: [...color] as [number, number, number] }]),
);

/** Returns style colours: single return, first of many, last of many, intermediate (0..255). */
export const RETURN_COLORS = {
  single: [255, 217, 26], first: [230, 38, 26], last: [38, 89, 255], intermediate: [26, 204, 77],
} as const;

const RAMP_STOPS: Record<RampName, [number, number, number][]> = {
  viridis: [[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]],
  turbo: [[48, 18, 59], [70, 134, 251], [26, 228, 182], [164, 252, 60], [251, 185, 56], [228, 70, 10], [122, 4, 3]],
  spectral: [[94, 79, 162], [50, 136, 189], [102, 194, 165], [230, 245, 152], [254, 224, 139], [244, 109, 67], [158, 1, 66]],
  gray: [[0, 0, 0], [255, 255, 255]],
  // Signed values (change_distance): blue lowered, white unchanged, red raised (ColorBrewer RdBu, reversed);
  // its default range is symmetric about 0 (the viewer's state.ts defaultValueRange), so white is no change.
  diverging: [[33, 102, 172], [103, 169, 207], [209, 229, 240], [247, 247, 247], [253, 219, 199], [239, 138, 98], [178, 24, 43]],
};

/** The colour a ramp gives at t in 0..1 (what the viewer's ramp texture holds; for legends, tests, lookup tables). */
export function rampColor(name: RampName, t: number): [number, number, number] {
  const stops = RAMP_STOPS[name];
  const x = Math.min(1, Math.max(0, t)) * (stops.length - 1);
  const k = Math.min(stops.length - 2, Math.floor(x));
  const f = x - k;
  return [0, 1, 2].map((c) => Math.round(stops[k][c] * (1 - f) + stops[k + 1][c] * f)) as [number, number, number];
}

/** A ramp as 256 RGBA entries (alpha 255): the viewer's ramp texture, the renderer's lookup table. */
export function rampTable(name: RampName): Uint8Array {
  const data = new Uint8Array(256 * 4);
  for (let i = 0; i < 256; i++) {
    data.set(rampColor(name, i / 255), i * 4);
    data[i * 4 + 3] = 255;
  }
  return data;
}

/** The class palette as 256 RGBA entries; a hidden class has alpha 0 (its points are not drawn). */
export function classTable(hidden: Iterable<number> = []): Uint8Array {
  const d = new Uint8Array(256 * 4);
  const hide = new Set(hidden);
  for (let c = 0; c < 256; c++) {
    const col = ASPRS_COLORS[c] ?? UNKNOWN_CLASS_COLOR;
    d.set([col[0], col[1], col[2], hide.has(c) ? 0 : 255], c * 4);
  }
  return d;
}

/**
 * Where a value falls on a ramp (0..1), the viewer's rule: a collapsed range (e.g. [1, 1] to pick a flag)
 * paints its value with the top of the ramp.
 */
export function rampPosition(v: number, min: number, max: number): number {
  const w = max - min;
  return w > 0 ? Math.min(1, Math.max(0, (v - min) / w)) : v >= min ? 1 : 0;
}
