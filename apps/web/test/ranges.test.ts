/** The attribute style's automatic ranges (state.ts): the diverging ramp is symmetric and robust to a few extremes. */
import { describe, expect, it } from 'vitest';
import { defaultValueRange, robustMagnitude } from '../src/state.ts';

describe('automatic value ranges', () => {
  // A change layer: most points still, changes of ±5 m, and a few noise returns at ±30 m (the cylinder's reach).
  const values = new Float32Array(2000);
  for (let i = 0; i < values.length; i++) values[i] = i < 1500 ? (i % 7) * 0.01 - 0.03 : i < 1990 ? (i % 2 ? 5 : -4) : 30 * (i % 2 ? 1 : -1);
  values[3] = NaN; // no data

  it('takes the 99th percentile of |value| for the diverging ramp, not the extremes', () => {
    expect(robustMagnitude({ values, noData: NaN })).toBe(5);
    expect(defaultValueRange(-30, 30, 'diverging', { values, noData: NaN })).toEqual([-5, 5]);
  });

  it('falls back to the recorded extremes without a sample, with too few values, and for other ramps', () => {
    expect(defaultValueRange(-30, 12, 'diverging')).toEqual([-30, 30]);
    expect(defaultValueRange(-30, 12, 'diverging', { values: values.subarray(0, 40), noData: NaN })).toEqual([-30, 30]);
    expect(defaultValueRange(-30, 12, 'viridis', { values, noData: NaN })).toEqual([-30, 12]);
  });

  it('never widens the range beyond the recorded extremes and skips the no-data value', () => {
    const v = Float32Array.from({ length: 100 }, (_, i) => (i < 98 ? 1 : -9999));
    expect(defaultValueRange(-0.5, 0.5, 'diverging', { values: v, noData: -9999 })).toEqual([-0.5, 0.5]);
    expect(robustMagnitude({ values: v, noData: -9999 })).toBe(1);
  });
});
