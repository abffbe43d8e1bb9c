/** Change regions as the viewer outlines them (core/regions.ts) and the diverging ramp's default range (state.ts). */
import { describe, expect, it } from 'vitest';
import { HeightGrid, regionOutlines, regionSign } from '../src/core/regions.ts';
import { defaultValueRange, formatView, parseView, rampFor } from '../src/state.ts';
import { rampColor } from '../src/material.ts';

describe('region outlines', () => {
  it('takes the rings of polygons and multipolygons (closing position dropped), skipping what is not a polygon', () => {
    const out = regionOutlines({
      type: 'FeatureCollection',
      features: [
        { type: 'Feature', properties: { volumeGained: 5, volumeLost: 1 }, geometry: { type: 'Polygon', coordinates: [[[0, 0], [1, 0], [1, 1], [0, 0]], [[0.2, 0.2, 7], [0.4, 0.2, 7], [0.2, 0.2, 7]]] } },
        { type: 'Feature', properties: { volumeGained: 0, volumeLost: 3 }, geometry: { type: 'MultiPolygon', coordinates: [[[[5, 5], [6, 5], [6, 6], [5, 5]]], [[[8, 8], [9, 8], [9, 9]]]] } },
        { type: 'Feature', properties: {}, geometry: { type: 'Point', coordinates: [1, 2] } },
        { type: 'Feature', properties: null, geometry: { type: 'Polygon', coordinates: [[[0, 0], ['x', 1], [2, 2]]] } },
        { type: 'Feature', geometry: null },
      ],
    });
    expect(out.map((o) => o.rings)).toEqual([
      [[[0, 0], [1, 0], [1, 1]], [[0.2, 0.2, 7], [0.4, 0.2, 7]]],
      [[[5, 5], [6, 5], [6, 6]], [[8, 8], [9, 8], [9, 9]]],
      [[[0, 0], [2, 2]]],
    ]);
    expect(out.map((o) => o.sign)).toEqual([1, -1, 0]);
    expect(regionOutlines({} as never)).toEqual([]);
  });

  it('a region rose or dropped by its net volume, else by its mean distance', () => {
    expect(regionSign({ sign: 1, volumeGained: 2, volumeLost: 3 })).toBe(1);
    expect(regionSign({ volumeGained: 2, volumeLost: 3 })).toBe(-1);
    expect(regionSign({ volumeLost: 3 })).toBe(-1);
    expect(regionSign({ meanDistance: 0.4 })).toBe(1);
    expect(regionSign({ name: 'x' })).toBe(0);
  });

  it('drapes on the top of the points: the highest in a cell, else the nearest filled cell in its row or column, else the fallback', () => {
    const g = new HeightGrid([0, 0], [100, 100], 10);
    expect(g.at(50, 50, -1)).toBe(-1);
    g.add(55, 55, 3); g.add(56, 57, 9); g.add(5, 55, 1);
    expect(g.at(51, 59, 0)).toBe(9);
    expect(g.at(75, 55, 0)).toBe(9); // two cells east of the filled one
    expect(g.at(15, 55, 0)).toBe(1);
    expect(g.at(-20, 500, 0)).toBe(1); // clamped to the corner cell; its column has (5, 55)
    expect(g.at(95, 5, 0)).toBe(0); // nothing in its row or column
  });
});

describe('the diverging ramp', () => {
  it('is symmetric about 0 by default, white in the middle, blue below and red above', () => {
    expect(defaultValueRange(-0.5, 3, 'diverging')).toEqual([-3, 3]);
    expect(defaultValueRange(-4, 1, 'diverging')).toEqual([-4, 4]);
    expect(defaultValueRange(-0.5, 3, 'viridis')).toEqual([-0.5, 3]);
    const [lo, mid, hi] = [rampColor('diverging', 0), rampColor('diverging', 0.5), rampColor('diverging', 1)];
    expect(lo[2]).toBeGreaterThan(lo[0] + 100);
    expect(Math.min(...mid)).toBeGreaterThan(240);
    expect(hi[0]).toBeGreaterThan(hi[2] + 100);
  });

  it('is chosen for signed attributes; classes, mask and regions travel in the URL', () => {
    expect(rampFor(-2, 3, 'turbo')).toBe('diverging');
    expect(rampFor(0, 3, 'turbo')).toBe('turbo');
    expect(rampFor(0, 3, 'diverging')).toBe('viridis');
    const v = { ...parseView(''), style: 'classification' as const, classAttr: 'classes.classification', mask: 'change.change_significant', regions: 'change' };
    const back = parseView(formatView(v));
    expect([back.classAttr, back.mask, back.regions]).toEqual(['classes.classification', 'change.change_significant', 'change']);
    expect(parseView('#style=rgb')).toMatchObject({ classAttr: 'classification', mask: null, regions: null });
  });
});
