/**
 * The frame a dataset's 3D tiles live in. With a CRS: a local east-north-up frame at the dataset's centre
 * (the root tile's transform is ENU→ECEF), so tile coordinates stay small and float32 keeps millimetres.
 * Without one: the dataset's own coordinates shifted to its centre (the transform only translates back),
 * since there is no way to place it on the globe.
 */
import proj4 from 'proj4';
// The CRS helpers alone (not the package's index): the tile worker's bundle must not take in the store's
// database driver (tiles3d-worker.ts).
import { projDefinition } from '@vantage/store/quadtree';
import type { DatasetMeta } from '@vantage/store';

// WGS84 ellipsoid.
const A = 6378137, F = 1 / 298.257223563, E2 = F * (2 - F);

/** Geodetic lon/lat (degrees) and ellipsoidal height to ECEF metres. */
export function geodeticToEcef(lonDeg: number, latDeg: number, h: number): [number, number, number] {
  const lon = (lonDeg * Math.PI) / 180, lat = (latDeg * Math.PI) / 180;
  const s = Math.sin(lat), c = Math.cos(lat);
  const n = A / Math.sqrt(1 - E2 * s * s);
  return [(n + h) * c * Math.cos(lon), (n + h) * c * Math.sin(lon), (n * (1 - E2) + h) * s];
}

export interface TileFrame {
  /** 'enu': ECEF-placed; 'local': the dataset's own coordinates (no CRS). */
  kind: 'enu' | 'local';
  /** Metres per unit of the dataset's z (1 but for CRSs in feet). */
  heightUnit?: number;
  /** Column-major 4×4 of the root tile: frame → ECEF (or → dataset coordinates for 'local'). */
  transform: number[];
  /** Dataset coordinates to the frame, in place on a flat xyz array (float64). */
  toFrame(xyz: Float64Array): void;
  note?: string;
}

/** The dataset's tile frame; `undefined` CRS definitions (or ones proj4 refuses) give the local frame. */
export function tileFrame(meta: DatasetMeta): TileFrame {
  const c = [0, 1, 2].map((i) => (meta.min[i]! + meta.max[i]!) / 2) as [number, number, number];
  const def = projDefinition(meta.crs);
  let conv: { forward(p: number[]): number[] } | undefined;
  if (def) {
    try {
      conv = proj4(def, 'EPSG:4326') as unknown as { forward(p: number[]): number[] };
      const t = conv.forward([c[0], c[1]]);
      if (!t.every(Number.isFinite)) conv = undefined;
    } catch {
      conv = undefined;
    }
  }
  if (!conv) {
    return {
      kind: 'local',
      transform: [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, c[0], c[1], c[2], 1],
      toFrame(xyz) { for (let i = 0; i < xyz.length; i += 3) { xyz[i]! -= c[0]; xyz[i + 1]! -= c[1]; xyz[i + 2]! -= c[2]; } },
      note: `dataset "${meta.id}" has no usable CRS: tiles are in its own coordinates (the transform only moves them back from its centre), not on the globe`,
    };
  }
  const f = conv;
  // proj4 scales x/y of a CRS in feet but not z; heights are taken in the same unit as x/y (what LAS
  // files in US-feet CRSs do), so metres = z · to_meter.
  const zm = (proj4.Proj(def!) as unknown as { to_meter?: number }).to_meter ?? 1;
  const [lon0, lat0] = f.forward([c[0], c[1]]) as [number, number];
  const o = geodeticToEcef(lon0, lat0, c[2] * zm);
  const lo = (lon0 * Math.PI) / 180, la = (lat0 * Math.PI) / 180;
  // ENU unit axes in ECEF.
  const e = [-Math.sin(lo), Math.cos(lo), 0];
  const n = [-Math.sin(la) * Math.cos(lo), -Math.sin(la) * Math.sin(lo), Math.cos(la)];
  const u = [Math.cos(la) * Math.cos(lo), Math.cos(la) * Math.sin(lo), Math.sin(la)];
  return {
    kind: 'enu',
    heightUnit: zm,
    transform: [...e, 0, ...n, 0, ...u, 0, ...o, 1],
    toFrame(xyz) {
      const p = [0, 0];
      for (let i = 0; i < xyz.length; i += 3) {
        p[0] = xyz[i]!; p[1] = xyz[i + 1]!;
        const [lon, lat] = f.forward(p) as [number, number];
        // The dataset's z is taken as the ellipsoidal height (no geoid model here).
        const q = geodeticToEcef(lon, lat, xyz[i + 2]! * zm);
        const dx = q[0] - o[0], dy = q[1] - o[1], dz = q[2] - o[2];
        xyz[i] = e[0]! * dx + e[1]! * dy + e[2]! * dz;
        xyz[i + 1] = n[0]! * dx + n[1]! * dy + n[2]! * dz;
        xyz[i + 2] = u[0]! * dx + u[1]! * dy + u[2]! * dz;
      }
    },
  };
}
