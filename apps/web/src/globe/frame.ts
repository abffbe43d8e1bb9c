/**
 * The workspace frame (real coordinates in its CRS: the three.js view's, tools' and elements' coordinates) on
 * the globe, both ways. With a CRS: proj4 to WGS84 longitude / latitude and the z as ellipsoidal height (the
 * 3D tiles' convention: no geoid), scaled to metres for CRSs in feet as the tiles are. Without one: the frame
 * is put in an east-north-up frame at longitude 0, latitude 0 (the globe is not drawn then), so that Cesium's
 * camera controls, which assume an Earth below, behave; the local tilesets get the same model matrix.
 */
import {
  Cartesian3, Cartographic, Ellipsoid, Matrix4, Math as CMath, Transforms,
} from 'cesium';
import proj4 from 'proj4';
import type { Vec3 } from '../api.ts';

export interface GlobeFrame {
  /** No CRS: the globe-less local frame. */
  local: boolean;
  toEcef(p: Vec3): Cartesian3;
  fromEcef(c: Cartesian3): Vec3;
  /** Longitude, latitude (degrees) and ellipsoidal height (m) of a frame point. */
  toWgs84(p: Vec3): [number, number, number];
  /** Metres per unit of z (1 but for CRSs in feet). */
  zUnit: number;
  /** What a local-frame tileset (its own coordinates) is drawn through: dataset coordinates → ECEF. */
  modelMatrix: Matrix4;
}

/** `def`: the frame's proj4 definition (core/placement.ts crsDefinition), undefined: none; `origin`: a frame point near the data. */
export function globeFrame(def: string | undefined, origin: Vec3): GlobeFrame {
  if (def) {
    const conv = proj4(def, 'EPSG:4326');
    const zm = (proj4.Proj(def) as unknown as { to_meter?: number }).to_meter ?? 1;
    const toWgs84 = (p: Vec3): [number, number, number] => { const [lon, lat] = conv.forward([p[0], p[1]]); return [lon, lat, p[2] * zm]; };
    return {
      local: false, toWgs84, modelMatrix: Matrix4.IDENTITY, zUnit: zm,
      toEcef: (p) => { const [lon, lat, h] = toWgs84(p); return Cartesian3.fromDegrees(lon, lat, h); },
      fromEcef: (c) => {
        const g = Cartographic.fromCartesian(c) ?? new Cartographic();
        const [x, y] = conv.inverse([CMath.toDegrees(g.longitude), CMath.toDegrees(g.latitude)]);
        return [x, y, g.height / zm];
      },
    };
  }
  const enu = Transforms.eastNorthUpToFixedFrame(Cartesian3.fromDegrees(0, 0, 0));
  const m = Matrix4.multiply(enu, Matrix4.fromTranslation(new Cartesian3(-origin[0], -origin[1], -origin[2])), new Matrix4());
  const inv = Matrix4.inverse(m, new Matrix4());
  const toEcef = (p: Vec3) => Matrix4.multiplyByPoint(m, new Cartesian3(p[0], p[1], p[2]), new Cartesian3());
  return {
    local: true, modelMatrix: m, toEcef, zUnit: 1,
    fromEcef: (c) => { const q = Matrix4.multiplyByPoint(inv, c, new Cartesian3()); return [q.x, q.y, q.z]; },
    toWgs84: (p) => { const g = Ellipsoid.WGS84.cartesianToCartographic(toEcef(p)) ?? new Cartographic(); return [CMath.toDegrees(g.longitude), CMath.toDegrees(g.latitude), g.height]; },
  };
}
