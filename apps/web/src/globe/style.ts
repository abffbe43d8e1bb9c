/**
 * The viewer's style state (state.ts) as a Cesium 3D Tiles style and point-cloud shading, per dataset: the
 * same colours as the three.js view (the ASPRS palette and the ramps of material.ts, one home), the same
 * hidden classes, mask and range clip. Pure: it builds the style's JSON (Cesium3DTileStyle takes it as is),
 * so it is tested without a browser.
 *
 * What the tiles carry (packages/export/src/tiles3d): COLOR_0 (`${COLOR}`), the property attributes
 * `classification`, `intensity` and `<layer>_<attr>` (metadataId) — not the return numbers, nor z: heights
 * come from `${POSITION_ABSOLUTE}` (the point in ECEF, float32 on the GPU: ~0.5 m steps at the Earth's
 * radius, fine for a colour ramp over tens of metres), measured along the root frame's up axis with the
 * Earth's curvature added back (d² / 2R: 8 cm at 1 km from the centre, 2 m at 5 km).
 */
import type { DatasetInfo, Vec3 } from '../api.ts';
import { layerAttribute } from '../api.ts';
import { ASPRS, rampColor, type RampName } from '../material.ts';
import type { StyleState } from '../state.ts';

/** Mean Earth radius (m): the curvature term of the heights. */
const EARTH_R = 6_371_000;
/** Colour of classes without an ASPRS entry, and of points without a layer value (as the point material). */
const OTHER_CLASS: [number, number, number] = [200, 200, 200];
const NO_VALUE = 'vec4(0.45, 0.45, 0.45, 1.0)';

/**
 * The property id a layer attribute has in the tiles: `<layer>_<attr>` made a metadata identifier. The rule's
 * home is packages/export/src/tiles3d/glb.ts (metadataId, not importable here: that package is Node's);
 * test/globe-style.test.ts holds the two equal.
 */
export function propertyId(name: string): string {
  if (name === 'classification' || name === 'intensity') return name;
  const s = name.replace('.', '_').replace(/[^A-Za-z0-9_]/g, '_');
  return /^[A-Za-z_]/.test(s) ? s : `_${s}`;
}

/** Where heights are measured from: the tileset root's origin in ECEF, its up axis, and the height there. */
export interface HeightFrame {
  origin: Vec3; up: Vec3; z0: number;
  /** Metres per unit of the dataset's z (CRSs in feet: the tiles' heights are in metres). */
  unit: number;
  /** On the globe (the curvature term applies); a local frame is flat. */
  curved: boolean;
}

export interface StyleInput {
  style: StyleState;
  info: DatasetInfo;
  /** The scene's elevation range (equal heights get equal colours in every dataset), unless the style sets one. */
  elevation: [number, number];
  /** The range an attribute is coloured over (the viewer's valueRangeOf). */
  valueRange: (name: string) => [number, number];
  heights: HeightFrame | null;
}

export interface GlobeStyle {
  /** Cesium3DTileStyle JSON: color, show, pointSize. */
  json: { color: { conditions: [string, string][] }; show?: string; pointSize?: string };
  /** Cesium PointCloudShading options. */
  shading: { attenuation: true; geometricErrorScale: number; maximumAttenuation: number; baseResolution?: number; eyeDomeLighting: boolean; eyeDomeLightingStrength: number; eyeDomeLightingRadius: number };
  /** Why the style differs from the three.js view's (an attribute the tiles lack), or null. */
  note: string | null;
}

const f = (x: number) => (Number.isInteger(x) ? x.toFixed(1) : String(x));
const vec4 = (c: readonly number[]) => `vec4(${f(c[0] / 255)}, ${f(c[1] / 255)}, ${f(c[2] / 255)}, 1.0)`;
const v = (p: string) => '${' + p + '}';

/**
 * Cesium styles glTF point tiles twice: per point on the GPU (PointCloudStylingPipelineStage) and, since they
 * are not .pnts, once for the whole model on the CPU without a feature (Model.applyColorAndShow), whose colour
 * then tints every point and whose show hides the whole tile; `${COLOR}` there is undefined and throws.
 * This test is true only on the CPU (a property of no feature is undefined; on the GPU `undefined` becomes
 * czm_infinity, which no coordinate equals): that pass gets white and "shown", the GPU the real style.
 */
const CPU_PASS = `${v('POSITION')}.x === undefined`;

/** 12 segments reproduce every ramp of material.ts exactly (its ramps have 1, 4 or 6 segments). */
const RAMP_SEGMENTS = 12;

/** A ramp over `t` (an expression in 0…1) as conditions: one linear segment each. */
function rampConditions(ramp: RampName, t: string): [string, string][] {
  const out: [string, string][] = [];
  for (let i = 0; i < RAMP_SEGMENTS; i++) {
    const a = rampColor(ramp, i / RAMP_SEGMENTS), b = rampColor(ramp, (i + 1) / RAMP_SEGMENTS);
    const cond = i === RAMP_SEGMENTS - 1 ? 'true' : `${t} < ${f((i + 1) / RAMP_SEGMENTS)}`;
    out.push([cond, `mix(${vec4(a)}, ${vec4(b)}, clamp((${t} - ${f(i / RAMP_SEGMENTS)}) * ${f(RAMP_SEGMENTS)}, 0.0, 1.0))`]);
  }
  return out;
}

/** t in 0…1 of an expression over [lo, hi]; a collapsed range paints its value with the top of the ramp (as material.ts). */
function unit(x: string, [lo, hi]: [number, number]): string {
  const w = hi - lo;
  return w > 0 ? `clamp((${x} - ${f(lo)}) / ${f(w)}, 0.0, 1.0)` : `(${x} >= ${f(lo)} ? 1.0 : 0.0)`;
}

/** The height (dataset z units) of a point from its ECEF position. */
function heightExpr(h: HeightFrame): string {
  const d = `(${v('POSITION_ABSOLUTE')} - vec3(${h.origin.map(f).join(', ')}))`;
  const up = `vec3(${h.up.map(f).join(', ')})`;
  const along = `dot(${d}, ${up})`;
  const side = `length(${d} - ${up} * ${along})`;
  const drop = h.curved ? ` + ${side} * ${side} / ${f(2 * EARTH_R)}` : '';
  return `(${f(h.z0)} + (${along}${drop}) / ${f(h.unit)})`;
}

function noDataTest(p: string, noData: number | 'NaN' | undefined): string | null {
  if (noData === undefined) return null;
  return noData === 'NaN' ? `isNaN(${v(p)})` : `${v(p)} === ${f(noData)}`;
}

/** The LOD grid spacing of the deepest level: the root cell (cube side / grid size) halved per level. */
function leafSpacing(info: DatasetInfo): number | null {
  const side = info.cube?.size?.[0], g = info.gridSize;
  const s = side && g ? side / g / 2 ** Math.max(0, info.depth ?? 0) : NaN;
  return Number.isFinite(s) && s > 0 ? s : null;
}

export function globeStyle(input: StyleInput): GlobeStyle {
  const { style: s, info } = input;
  const dims = new Set(info.dimensions.map((d) => d.name));
  const has = (name: string) => dims.has(name) || !!layerAttribute(info, name);
  let note: string | null = null;
  const shows: string[] = [];
  let color: string | { conditions: [string, string][] };

  // Classes: the dataset's own, or (classification style over a layer, e.g. classes.classification) the layer's.
  const classFrom = s.style === 'classification' && s.classAttr !== 'classification' && has(s.classAttr) ? s.classAttr : null;
  const classProp = classFrom ? propertyId(classFrom) : dims.has('classification') ? 'classification' : null;
  // Hidden classes hide in every style (the point material does the same).
  if (classProp) for (const c of s.hidden) shows.push(`${v(classProp)} !== ${f(c)}`);

  if (s.style === 'classification' && classProp) {
    const conds: [string, string][] = [];
    const nd = classFrom ? noDataTest(classProp, layerAttribute(info, classFrom)?.attribute.noData) : null;
    if (nd) conds.push([nd, NO_VALUE]);
    for (const [code, c] of Object.entries(ASPRS)) conds.push([`${v(classProp)} === ${f(Number(code))}`, vec4(c.color)]);
    conds.push(['true', vec4(OTHER_CLASS)]);
    color = { conditions: conds };
  } else if (s.style === 'elevation' && input.heights) {
    color = { conditions: rampConditions(s.ramp, unit(heightExpr(input.heights), s.elevRange ?? input.elevation)) };
  } else if (s.style === 'intensity' && dims.has('intensity')) {
    const d = info.dimensions.find((x) => x.name === 'intensity');
    const t = unit(v('intensity'), s.intensityRange ?? [d?.min ?? 0, d?.max ?? 65535]);
    color = `vec4(${t}, ${t}, ${t}, 1.0)`;
  } else if (s.style === 'attribute' && has(s.attribute) && (s.attribute === 'intensity' || s.attribute === 'classification' || layerAttribute(info, s.attribute))) {
    const p = propertyId(s.attribute), r = input.valueRange(s.attribute);
    const nd = noDataTest(p, layerAttribute(info, s.attribute)?.attribute.noData);
    color = { conditions: [...(nd ? [[nd, NO_VALUE] as [string, string]] : []), ...rampConditions(s.ramp, unit(v(p), r))] };
    if (s.clip) shows.push(`${v(p)} >= ${f(r[0])} && ${v(p)} <= ${f(r[1])}${nd ? ` && !(${nd})` : ''}`);
  } else {
    if (s.style !== 'rgb') note = `${s.style === 'attribute' ? s.attribute : s.style} colours are not in the 3D tiles: shown in RGB`;
    color = dims.has('red') ? v('COLOR') : vec4(OTHER_CLASS);
  }
  if (s.mask && layerAttribute(info, s.mask)) { const m = v(propertyId(s.mask)); shows.push(`${m} > 0.5 && ${m} < 1.5`); }

  const conditions: [string, string][] = [[CPU_PASS, 'color("white")'], ...(typeof color === 'string' ? [['true', color] as [string, string]] : color.conditions)];
  return {
    json: {
      color: { conditions },
      ...(shows.length ? { show: `${CPU_PASS} || (${shows.map((x) => `(${x})`).join(' && ')})` } : {}),
      // Fixed size: the three.js view's 2 px per unit of size. The other modes are Cesium's attenuation below.
      ...(s.sizeMode === 'fixed' ? { pointSize: f(Math.max(1, s.size * 2)) } : {}),
    },
    shading: {
      // Cesium's attenuation is the adaptive size of the three.js view (point spacing / depth × pixels per
      // metre) with the tile's geometric error (= the node's spacing, packages/lod) as the spacing; its EDL
      // only runs with attenuation on, so it stays on (a fixed size is the style's pointSize over it).
      attenuation: true, geometricErrorScale: s.size, maximumAttenuation: 48,
      // Leaf tiles have geometric error 0; Cesium then guesses their spacing as ∛(box volume / points), which for
      // a flat LiDAR tile is several times the real one (points 3-4× too wide, and SwiftShader frames of 1.3 s
      // at 800 × 520 on the 120 k-point test scene). The leaves' LOD grid spacing is what the three.js view uses.
      ...(leafSpacing(info) ? { baseResolution: leafSpacing(info)! } : {}),
      eyeDomeLighting: s.edl, eyeDomeLightingStrength: s.edlStrength, eyeDomeLightingRadius: s.edlRadius,
    },
    note,
  };
}
