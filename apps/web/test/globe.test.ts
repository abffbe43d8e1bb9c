/**
 * The globe view's pure parts (apps/web/src/globe), in Node with the Cesium engine: the style mapping
 * evaluated by Cesium's own expression engine on sample points (classes in the ASPRS palette, hidden classes,
 * the elevation ramp from ECEF positions, the CPU pass of glTF tiles white and shown), the property ids equal
 * to the tiles' (metadataId), the frame WGS84 ⇄ ECEF against @vantage/export's geodeticToEcef and proj4, and
 * the camera carried to Cesium and back.
 */
import { describe, expect, it } from 'vitest';
import proj4 from 'proj4';
import { Cartesian3, Cesium3DTileStyle } from 'cesium';
import { geodeticToEcef } from '@vantage/export';
import { metadataId } from '../../../packages/export/src/tiles3d/glb.ts';
import { globeStyle, propertyId, type HeightFrame, type StyleInput } from '../src/globe/style.ts';
import { globeFrame } from '../src/globe/frame.ts';
import { cesiumToPose, poseToCesium } from '../src/globe/camera.ts';
import { defaultView } from '../src/state.ts';
import { ASPRS, rampColor } from '../src/material.ts';
import type { DatasetInfo, Vec3 } from '../src/api.ts';

const UTM32 = '+proj=utm +zone=32 +datum=WGS84 +units=m +no_defs';

const info = {
  id: 'site', name: 'site', version: '1', pointCount: 10, depth: 1, min: [500000, 5400000, 100], max: [500200, 5400200, 160],
  scale: [0.01, 0.01, 0.01], offset: [0, 0, 0], cube: { min: [0, 0, 0], size: [1, 1, 1] }, gridSize: 128,
  dimensions: [{ name: 'classification', type: 'u8', min: 1, max: 18 }, { name: 'intensity', type: 'u16', min: 0, max: 4000 }, { name: 'red', type: 'u16' }, { name: 'green', type: 'u16' }, { name: 'blue', type: 'u16' }],
  crs: { epsg: 32632 }, urls: { hierarchy: '', node: '' },
  layers: [{ name: 'classes', version: '1', pointCount: 10, nodeCount: 1, url: '', attributes: [{ name: 'classification', type: 'u8', min: 0, max: 18, noData: 255 }] }],
} as unknown as DatasetInfo;

/** A point's properties as Cesium's CPU expression evaluation asks for them. */
const feature = (props: Record<string, unknown>) => ({ getPropertyInherited: (name: string) => props[name] });
const rgb = (c: { red: number; green: number; blue: number }) => [c.red, c.green, c.blue].map((x) => Math.round(x * 255));

function styled(patch: Partial<ReturnType<typeof defaultView>>, heights: HeightFrame | null = null) {
  const input: StyleInput = { style: { ...defaultView(), ...patch }, info, elevation: [100, 160], valueRange: () => [0, 10], heights };
  const g = globeStyle(input);
  return { g, style: new Cesium3DTileStyle(g.json) };
}

describe('globe style', () => {
  it('property ids are the tiles\' (metadataId of <layer>_<attr>)', () => {
    for (const name of ['classes.classification', 'change.change_distance', 'my-layer.a b', '3d.x']) {
      expect(propertyId(name)).toBe(metadataId(name.replace('.', '_')));
    }
    expect(propertyId('classification')).toBe('classification');
  });

  it('classification: the ASPRS colours per point, hidden classes not shown, white and shown on the model pass', () => {
    const { style } = styled({ style: 'classification', hidden: [7, 18] });
    for (const c of [2, 6, 9]) expect(rgb(style.color.evaluateColor(feature({ classification: c, POSITION: new Cartesian3(1, 2, 3) })))).toEqual(ASPRS[c].color);
    expect(rgb(style.color.evaluateColor(feature({ classification: 40, POSITION: new Cartesian3(1, 2, 3) })))).toEqual([200, 200, 200]);
    expect(style.show.evaluate(feature({ classification: 7, POSITION: new Cartesian3(1, 2, 3) }))).toBe(false);
    expect(style.show.evaluate(feature({ classification: 2, POSITION: new Cartesian3(1, 2, 3) }))).toBe(true);
    // Cesium evaluates glTF point tiles once more without a feature (the whole model's tint and show).
    expect(rgb(style.color.evaluateColor(undefined))).toEqual([255, 255, 255]);
    expect(style.show.evaluate(undefined)).toBe(true);
  });

  it('classes from a layer, its no-data value grey', () => {
    const { style } = styled({ style: 'classification', classAttr: 'classes.classification' });
    const P = new Cartesian3(1, 2, 3);
    expect(rgb(style.color.evaluateColor(feature({ classes_classification: 5, classification: 2, POSITION: P })))).toEqual(ASPRS[5].color);
    expect(rgb(style.color.evaluateColor(feature({ classes_classification: 255, POSITION: P })))).toEqual([115, 115, 115]);
  });

  it('elevation: the ramp over the height above the ellipsoid, from ECEF positions', () => {
    const frame = globeFrame(UTM32, [500100, 5400100, 130]);
    const o = frame.toEcef([500100, 5400100, 130]);
    const [lon, lat] = proj4(UTM32, 'EPSG:4326', [500100, 5400100]);
    const up = Cartesian3.normalize(Cartesian3.subtract(new Cartesian3(...geodeticToEcef(lon, lat, 131)), o, new Cartesian3()), new Cartesian3());
    const heights: HeightFrame = { origin: [o.x, o.y, o.z], up: [up.x, up.y, up.z], z0: 130, unit: 1, curved: true };
    const { style } = styled({ style: 'elevation', ramp: 'turbo' }, heights);
    // Points 2 km from the centre (where the tangent plane is 31 cm above the ground): the curvature is added back.
    for (const [x, y, z] of [[502100, 5400100, 100], [500100, 5402100, 145], [498100, 5398100, 160], [500150, 5400100, 118]] as Vec3[]) {
      const E = frame.toEcef([x, y, z]);
      const got = rgb(style.color.evaluateColor(feature({ POSITION_ABSOLUTE: E, POSITION: new Cartesian3(1, 2, 3) })));
      const want = rampColor('turbo', (z - 100) / 60);
      for (let k = 0; k < 3; k++) expect(Math.abs(got[k] - want[k]), `z ${z}: ${got} vs ${want}`).toBeLessThanOrEqual(3);
    }
  });

  it('intensity grey over the range; rgb from COLOR; EDL with attenuation on, fixed size as the point size', () => {
    const { style } = styled({ style: 'intensity', intensityRange: [0, 1000] });
    expect(rgb(style.color.evaluateColor(feature({ intensity: 500, POSITION: new Cartesian3(1, 2, 3) })))).toEqual([128, 128, 128]);
    const r = styled({ style: 'rgb', edl: true, sizeMode: 'fixed', size: 3 });
    expect(JSON.stringify(r.g.json.color)).toContain('${COLOR}');
    expect(r.g.shading).toMatchObject({ attenuation: true, eyeDomeLighting: true });
    expect(r.g.json.pointSize).toBe('6.0');
    expect(styled({ style: 'returns' }).g.note).toMatch(/not in the 3D tiles/);
  });
});

describe('globe frame and camera', () => {
  it('frame coordinates to ECEF as the tiles place them (proj4, z as ellipsoidal height) and back', () => {
    const f = globeFrame(UTM32, [500000, 5400000, 0]);
    const p: Vec3 = [500123.25, 5400456.5, 312.75];
    const [lon, lat] = proj4(UTM32, 'EPSG:4326', [p[0], p[1]]);
    const want = geodeticToEcef(lon, lat, p[2]), got = f.toEcef(p);
    expect(Math.hypot(got.x - want[0], got.y - want[1], got.z - want[2])).toBeLessThan(1e-3);
    const back = f.fromEcef(got);
    for (let k = 0; k < 3; k++) expect(Math.abs(back[k] - p[k])).toBeLessThan(1e-5);
    const local = globeFrame(undefined, [500000, 5400000, 300]);
    const q = local.fromEcef(local.toEcef(p));
    for (let k = 0; k < 3; k++) expect(Math.abs(q[k] - p[k])).toBeLessThan(1e-6);
    expect(local.local).toBe(true);
  });

  it('a three.js pose to Cesium and back is the same pose (target on the view ray nearest the data centre)', () => {
    for (const frame of [globeFrame(UTM32, [500000, 5400000, 0]), globeFrame(undefined, [500000, 5400000, 0])]) {
      const pose = { position: [500050, 5399800, 450] as Vec3, target: [500100, 5400100, 130] as Vec3 };
      const c = poseToCesium(frame, pose);
      // Up is orthogonal to the view direction and points away from the ground.
      expect(Math.abs(Cartesian3.dot(c.orientation.up, c.orientation.direction))).toBeLessThan(1e-9);
      expect(Cartesian3.dot(c.orientation.up, Cartesian3.normalize(c.destination, new Cartesian3()))).toBeGreaterThan(0.5);
      const back = cesiumToPose(frame, c.destination, c.orientation.direction, pose.target);
      for (let k = 0; k < 3; k++) {
        expect(Math.abs(back.position[k] - pose.position[k])).toBeLessThan(1e-4);
        expect(Math.abs(back.target[k] - pose.target[k])).toBeLessThan(1e-4);
      }
    }
  });
});
