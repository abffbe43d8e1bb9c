/**
 * Every stored point of the bench dataset as one flat file for the bare C loop (bare.c): u32 n, n × f32 xyz
 * relative to `origin` (the dataset's box centre, so float32 keeps millimetres), n × u32 RGBA (stored 16-bit RGB
 * to 8 bits, the rgb style's rule). Each point of the LOD tree is in exactly one node, so the union of all
 * nodes is the ingested file's points. Cached beside the store under the dataset version's folder name: built
 * once (a decode of every node, tens of seconds), reused by later runs.
 */
import fs from 'node:fs';
import path from 'node:path';
import { Store } from '@vantage/store';

export interface FlatPoints { file: string; count: number; origin: [number, number, number]; seconds: number | null }

export function ensureFlatPoints(storeDir: string, datasetId: string, outDir: string): FlatPoints {
  const store = Store.open(storeDir, { create: false });
  try {
    const ds = store.getDataset(datasetId);
    if (!ds) throw new Error(`dataset ${datasetId} is not in ${storeDir}`);
    const origin = [0, 1, 2].map((i) => (ds.min[i] + ds.max[i]) / 2) as [number, number, number];
    const file = path.join(outDir, `points-${ds.dir}.bin`);
    if (fs.existsSync(file) && fs.statSync(file).size === 4 + ds.pointCount * 16) return { file, count: ds.pointCount, origin, seconds: null };
    const t0 = performance.now();
    const n = ds.pointCount;
    const xyz = new Float32Array(n * 3);
    const rgba = new Uint32Array(n);
    const [sx, sy, sz] = ds.scale, [ox, oy, oz] = ds.offset;
    // Integer grid → real → relative to the origin, in float64 before the one rounding to float32.
    const bx = ox - origin[0], by = oy - origin[1], bz = oz - origin[2];
    let k = 0;
    for (const node of store.nodes(datasetId)) {
      if (node.numPoints === 0) continue;
      const p = store.readNodePoints(datasetId, node);
      const { red: r, green: g, blue: b } = p.attributes as Record<string, Uint16Array | undefined>;
      if (k + p.count > n) throw new Error(`dataset ${datasetId}: nodes hold more points than its pointCount ${n}`);
      for (let i = 0; i < p.count; i++, k++) {
        xyz[3 * k] = p.X[i] * sx + bx; xyz[3 * k + 1] = p.Y[i] * sy + by; xyz[3 * k + 2] = p.Z[i] * sz + bz;
        rgba[k] = r && g && b ? ((r[i] >> 8) | ((g[i] >> 8) << 8) | ((b[i] >> 8) << 16) | 0xff000000) >>> 0 : 0xffffffff;
      }
    }
    if (k !== n) throw new Error(`dataset ${datasetId}: nodes hold ${k} points, pointCount says ${n}`);
    const tmp = `${file}.partial`;
    const fd = fs.openSync(tmp, 'w');
    try {
      fs.writeSync(fd, new Uint8Array(new Uint32Array([n]).buffer));
      fs.writeSync(fd, new Uint8Array(xyz.buffer));
      fs.writeSync(fd, new Uint8Array(rgba.buffer));
    } finally { fs.closeSync(fd); }
    fs.renameSync(tmp, file);
    return { file, count: n, origin, seconds: (performance.now() - t0) / 1000 };
  } finally {
    store.close();
  }
}
