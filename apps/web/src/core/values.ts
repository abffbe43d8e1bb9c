/**
 * The generic per-point `value` a renderer colours by (a dataset attribute or a layer attribute), as the
 * Float32 values a GPU buffer takes: points without a value become NO_DATA_VALUE (drawn grey).
 */
import type { LayerColumn } from '@vantage/codec';

/** What a value buffer holds for points without a layer value. */
export const NO_DATA_VALUE = -3.0e38;

export interface ValueSource {
  /** The values come from a layer: until its columns arrive (`values` undefined) every point is no data. */
  layer: boolean;
  values?: ArrayLike<number> | LayerColumn;
  /** The attribute's no-data value (NaN for floats), null for dataset attributes (every value is real). */
  noData: number | null;
}

export function fillValues(dst: Float32Array, s: ValueSource): void {
  const src = s.values, noData = s.noData;
  if (!src) dst.fill(NO_DATA_VALUE);
  else if (noData === null) dst.set(src);
  else {
    const isNaN = noData !== noData;
    for (let i = 0; i < dst.length; i++) { const v = src[i]; dst[i] = v !== v || (!isNaN && v === noData) ? NO_DATA_VALUE : v; }
  }
}
