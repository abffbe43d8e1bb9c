/** The panel's class toggles (classlist.ts): the classes the chosen class attribute holds across the scene. */
import { describe, expect, it } from 'vitest';
import type { DatasetInfo, LayerAttribute } from '../src/api.ts';
import { classesShown, classSources } from '../src/classlist.ts';

const range = (a: number, b: number) => Array.from({ length: b - a + 1 }, (_, i) => a + i);

/** A dataset whose own classification spans [cmin, cmax], with the given layers' classification ranges. */
function dataset(id: string, cmin: number | null, cmax: number | null, layers: Record<string, [number | null, number | null]> = {}): DatasetInfo {
  const attr = (name: string, min: number | null, max: number | null): LayerAttribute => ({ name, type: 'uint8', min, max, noData: 255 });
  return {
    id, name: id, dimensions: [{ name: 'X', type: 'float64', min: 0, max: 10 }, { name: 'classification', type: 'uint8', min: cmin, max: cmax }],
    layers: Object.entries(layers).map(([name, [min, max]]) => ({
      name, version: 'v1', pointCount: 10, nodeCount: 1, url: '',
      attributes: [attr('classification', min, max), attr('originalClassification', cmin, cmax), { ...attr('HeightAboveGround', 0, 30), type: 'float32' }],
    })),
  } as unknown as DatasetInfo;
}

describe('class toggles', () => {
  it('lists the classes of the layer chosen, not the dataset\'s own (the classify demo\'s high noise, 18)', () => {
    const d = dataset('e2', 1, 8, { classes: [1, 18] });
    expect(classesShown([d], 'classes.classification')).toEqual(range(1, 18));
    expect(classesShown([d], 'classes.classification')).toContain(18);
    expect(classesShown([d], 'classification')).toEqual(range(1, 8));
  });

  it('joins every dataset of the scene: a first dataset without the layer does not hide the second one\'s classes', () => {
    const e1 = dataset('e1', 1, 8), e2 = dataset('e2', 1, 8, { classes: [2, 18] });
    // e1 lacks the layer: the style shows its own classes (1…8) there, e2's layer holds up to 18.
    expect(classesShown([e1, e2], 'classes.classification')).toEqual(range(1, 18));
    expect(classSources([e1, e2])).toEqual(['classification', 'classes.classification', 'classes.originalClassification']);
  });

  it('adds nothing for a layer attribute without values, the standard classes for a dimension without a range', () => {
    expect(classesShown([dataset('a', 2, 6, { empty: [null, null] })], 'empty.classification')).toEqual([]);
    expect(classesShown([dataset('b', null, null)], 'classification')).toEqual(range(0, 18));
    expect(classesShown([dataset('c', 0, 300)], 'classification')).toEqual(range(0, 255));
  });
});
