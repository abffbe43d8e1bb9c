/** A dataset's style (the view's, with the dataset's overrides) as its material's uniforms and its cloud's channels. */
import { selectableAttributes } from '../api.ts';
import { SIZE_MODES, STYLES } from '../material.ts';
import type { StyleState } from '../state.ts';
import type { SceneDataset } from './scene.ts';

/**
 * `elevation`: the default elevation range (one over the whole scene, so equal heights get equal colours in
 * every dataset); `valueRange`: the range an attribute is coloured over for this dataset.
 */
export function applyStyle(d: SceneDataset, s: StyleState, elevation: [number, number], valueRange: (name: string) => [number, number]): void {
  const u = d.material.uniforms, info = d.info, cloud = d.cloud;
  u.uStyle.value = STYLES.indexOf(s.style);
  u.uSizeMode.value = SIZE_MODES.indexOf(s.sizeMode);
  u.uSize.value = s.size;
  u.uRound.value = s.round ? 1 : 0;
  d.material.setRamp(s.ramp);
  d.material.setHiddenClasses(s.hidden);
  const dim = (n: string) => info.dimensions.find((x) => x.name === n);
  const ir = s.intensityRange ?? [dim('intensity')?.min ?? 0, dim('intensity')?.max ?? 65535];
  u.uIntensityRange.value.set(ir[0], ir[1]);
  const zr = s.elevRange ?? elevation;
  u.uElevRange.value.set(zr[0], zr[1]);
  // Classes from another attribute than the dataset's own (a layer's new classification) come as values.
  // A class attribute this dataset lacks (a link made for another dataset) falls back to its own classes.
  const known = selectableAttributes(info).some((x) => x.name === s.classAttr);
  const classFrom = s.style === 'classification' && s.classAttr !== 'classification' && known ? s.classAttr : null;
  const a = s.style === 'attribute' ? s.attribute : classFrom;
  cloud.setValue(a);
  u.uClassFromValue.value = classFrom ? 1 : 0;
  if (a && !classFrom) {
    const base = cloud.valueBase(a);
    const r = valueRange(a);
    u.uValueRange.value.set(r[0] - base, r[1] - base);
  }
  u.uClip.value = a && !classFrom && s.clip ? 1 : 0;
  cloud.setChannel('mask', s.mask);
  u.uMask.value = s.mask ? 1 : 0;
}
