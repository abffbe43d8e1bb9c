/**
 * The engine's colours against @vantage/styles' rules, style by style, on a synthetic node: rgb, elevation,
 * intensity, classification (own classes and a layer's, hidden classes not drawn), returns, attribute (ramp,
 * no value, clip), and the error for an attribute no dataset has.
 */
import { describe, expect, it } from 'vitest';
import type { DatasetMeta } from '@vantage/store';
import { ASPRS_COLORS, NO_VALUE_COLOR, RETURN_COLORS, UNKNOWN_CLASS_COLOR, rampColor, rampPosition } from '@vantage/styles';
import type { DatasetHandle, NodeData } from '../src/cache.ts';
import { colourNode, resolveStyles } from '../src/colour.ts';
import { PanoramaInputError, type PanoramaStyle } from '../src/index.ts';

const N = 400;
const dims = [
  { name: 'intensity', type: 'u16', min: 100, max: 5000 }, { name: 'classification', type: 'u8', min: 0, max: 30 },
  { name: 'returnNumber', type: 'u8' }, { name: 'numberOfReturns', type: 'u8' }, { name: 'red', type: 'u16', max: 65535 },
  { name: 'gpsTime', type: 'f64', min: 1e6, max: 1e6 + 40 },
];
const handle = {
  meta: { id: 'a', dir: 'a@1', dimensions: dims, min: [0, 0, 100], max: [10, 10, 140] } as unknown as DatasetMeta,
  layerVersions: new Map([['classes', 'v1'], ['change', 'v2']]),
} as unknown as DatasetHandle;
const layerAttr = (_h: DatasetHandle, name: string) =>
  name === 'classes.classification' ? { min: 1, max: 9, noData: 255 } : name === 'change.distance' ? { min: -2, max: 6, noData: 'NaN' as const } : undefined;

function node(): NodeData {
  const positions = new Float32Array(N * 3), rgb = new Uint8Array(N * 3);
  const intensity = new Uint16Array(N), cls = new Uint8Array(N), rn = new Uint8Array(N), nr = new Uint8Array(N);
  const gps = new Float64Array(N), layerCls = new Uint8Array(N), dist = new Float32Array(N);
  for (let i = 0; i < N; i++) {
    positions[i * 3 + 2] = -25 + (i % 50); // z = 95 .. 144 (centre 120): below and above the range
    rgb.set([i % 256, (i * 3) % 256, (i * 7) % 256], i * 3);
    intensity[i] = i * 15; cls[i] = i % 25; nr[i] = 1 + (i % 3); rn[i] = 1 + ((i >> 2) % nr[i]);
    gps[i] = 1e6 + i / 10; layerCls[i] = i % 11 === 0 ? 255 : i % 9; dist[i] = i % 13 === 0 ? NaN : -3 + (i % 10);
  }
  const columns = new Map<string, any>([
    ['rgb', rgb], ['intensity', intensity], ['classification', cls], ['returnNumber', rn], ['numberOfReturns', nr], ['gpsTime', gps],
    ['classes.classification@v1', layerCls], ['change.distance@v2', dist],
  ]);
  return { key: 'a@1/r', count: N, centre: [5, 5, 120], positions, columns, colours: new Map(), placed: new Map(), bytes: 0 };
}

const rgba = (w: number) => [w & 255, (w >>> 8) & 255, (w >>> 16) & 255, w >>> 24];
const base = { ramp: 'viridis' as const, hidden: [] as number[] };
function colours(s: PanoramaStyle, d = node()): number[][] {
  const [st] = resolveStyles(s, [handle], layerAttr, [100, 140]);
  return [...colourNode(st, d)].map(rgba);
}
const near = (got: number[], want: readonly number[], alpha = 255) => {
  for (let c = 0; c < 3; c++) expect(Math.abs(got[c] - want[c])).toBeLessThanOrEqual(1); // the ramp table: within 1 of rampColor
  expect(got[3]).toBe(alpha);
};

describe('colours', () => {
  it('rgb: the stored colour', () => {
    colours({ ...base, style: 'rgb' }).forEach((c, i) => expect(c).toEqual([i % 256, (i * 3) % 256, (i * 7) % 256, 255]));
  });
  it('elevation: the ramp over the z range of the drawn datasets (or the one given)', () => {
    colours({ ...base, style: 'elevation' }).forEach((c, i) => near(c, rampColor('viridis', rampPosition(95 + (i % 50), 100, 140))));
    colours({ ...base, style: 'elevation', ramp: 'turbo', elevRange: [110, 120] }).forEach((c, i) => near(c, rampColor('turbo', rampPosition(95 + (i % 50), 110, 120))));
  });
  it('intensity: grey over the dimension\'s min..max (or the range given)', () => {
    colours({ ...base, style: 'intensity' }).forEach((c, i) => {
      const g = Math.round(Math.min(1, Math.max(0, (i * 15 - 100) / 4900)) * 255);
      expect(c).toEqual([g, g, g, 255]);
    });
    colours({ ...base, style: 'intensity', intensityRange: [0, 1000] }).forEach((c, i) => { expect(c[0]).toBe(Math.round(Math.min(1, (i * 15) / 1000) * 255)); });
  });
  it('classification: the ASPRS palette, unknown classes grey, hidden classes not drawn (in every style)', () => {
    colours({ ...base, style: 'classification', hidden: [2, 6] }).forEach((c, i) => {
      const k = i % 25;
      expect(c).toEqual([...(ASPRS_COLORS[k] ?? UNKNOWN_CLASS_COLOR), k === 2 || k === 6 ? 0 : 255]);
    });
    colours({ ...base, style: 'rgb', hidden: [6] }).forEach((c, i) => expect(c[3]).toBe(i % 25 === 6 ? 0 : 255));
  });
  it('classification over a layer attribute: its classes, hidden ones not drawn, no value grey', () => {
    colours({ ...base, style: 'classification', classAttr: 'classes.classification', hidden: [3] }).forEach((c, i) => {
      if (i % 11 === 0) return expect(c).toEqual([...NO_VALUE_COLOR, 255]);
      const k = i % 9;
      expect(c).toEqual([...(ASPRS_COLORS[k] ?? UNKNOWN_CLASS_COLOR), k === 3 ? 0 : 255]);
    });
  });
  it('returns: single, first, last and intermediate colours', () => {
    colours({ ...base, style: 'returns' }).forEach((c, i) => {
      const n = 1 + (i % 3), r = 1 + ((i >> 2) % n);
      const want = n <= 1 ? RETURN_COLORS.single : r <= 1 ? RETURN_COLORS.first : r >= n ? RETURN_COLORS.last : RETURN_COLORS.intermediate;
      expect(c).toEqual([...want, 255]);
    });
  });
  it('attribute: a dimension or layer attribute on a ramp over its recorded range; no value grey; clip hides what is outside', () => {
    colours({ ...base, style: 'attribute', attribute: 'gpsTime' }).forEach((c, i) => near(c, rampColor('viridis', rampPosition(1e6 + i / 10, 1e6, 1e6 + 40))));
    colours({ ...base, style: 'attribute', attribute: 'change.distance', ramp: 'diverging' }).forEach((c, i) => {
      if (i % 13 === 0) return expect(c).toEqual([...NO_VALUE_COLOR, 255]);
      near(c, rampColor('diverging', rampPosition(-3 + (i % 10), -6, 6))); // diverging: symmetric about 0
    });
    colours({ ...base, style: 'attribute', attribute: 'change.distance', valueRange: [0, 4], clip: true }).forEach((c, i) => {
      const v = -3 + (i % 10);
      if (i % 13 === 0 || v < 0 || v > 4) return expect(c[3]).toBe(0);
      near(c, rampColor('viridis', rampPosition(v, 0, 4)));
    });
  });
  it('an attribute or class attribute no drawn dataset has is a PanoramaInputError naming the parameter', () => {
    const err = (s: PanoramaStyle) => { try { resolveStyles(s, [handle], layerAttr, [0, 1]); } catch (e) { return e; } return null; };
    const a = err({ ...base, style: 'attribute', attribute: 'nope' }) as PanoramaInputError;
    expect(a).toBeInstanceOf(PanoramaInputError);
    expect(a.param).toBe('attr');
    expect(a.message).toContain('"nope"');
    expect((err({ ...base, style: 'classification', classAttr: 'classes.nope' }) as PanoramaInputError).param).toBe('cls');
    expect((err({ ...base, style: 'shiny' as 'rgb' }) as PanoramaInputError).param).toBe('style');
    expect((err({ ...base, style: 'rgb', ramp: 'rainbow' as 'gray' }) as PanoramaInputError).param).toBe('ramp');
  });
});
