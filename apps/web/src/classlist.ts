/**
 * The classes the panel offers to show / hide: those the chosen class attribute can hold in every dataset of
 * the scene. The panel used to list the first dataset's range only, so a class another dataset's layer holds
 * (the classify demo's high noise, 18) had no toggle and could not be hidden.
 */
import { layerAttribute, selectableAttributes, type DatasetInfo } from './api.ts';

/** Attributes classes can come from: a dataset's own classification and its layers' (a classify plan's `classes`). */
export function classSources(infos: readonly DatasetInfo[]): string[] {
  const names = new Set<string>();
  for (const info of infos) {
    for (const a of selectableAttributes(info)) {
      if (a.name === 'classification' || (a.layer && /classification$/i.test(a.attribute!.name))) names.add(a.name);
    }
  }
  return [...names];
}

/** Every ASPRS class code (LAS 1.4: 0…255). */
const CLASS_MIN = 0, CLASS_MAX = 255;

/**
 * The class codes the list shows for class attribute `classAttr`, ascending: every integer in the recorded
 * [min, max] of the attribute in each dataset (the style falls back to a dataset's own classification when it
 * lacks the attribute, so that one counts there). The store records ranges, not per-class counts: a range
 * may list a class no point has, never leave one out. A layer attribute without a range (no values) adds
 * nothing; a dimension without one (an older store) adds the standard classes 0…18.
 */
export function classesShown(infos: readonly DatasetInfo[], classAttr: string): number[] {
  const codes = new Set<number>();
  const span = (min: number, max: number) => {
    for (let c = Math.max(CLASS_MIN, Math.ceil(min)); c <= Math.min(CLASS_MAX, Math.floor(max)); c++) codes.add(c);
  };
  for (const info of infos) {
    const layered = layerAttribute(info, classAttr);
    if (layered) {
      const { min, max } = layered.attribute;
      if (min !== null && max !== null) span(min, max);
      continue;
    }
    const dim = info.dimensions.find((d) => d.name === classAttr) ?? info.dimensions.find((d) => d.name === 'classification');
    if (!dim) continue;
    if (dim.min == null || dim.max == null) span(0, 18);
    else span(dim.min, dim.max);
  }
  return [...codes].sort((x, y) => x - y);
}
