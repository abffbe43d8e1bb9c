/**
 * 3D Tiles and COPC from real files (/work/shared/data, located as tests/data.ts does; skipped where absent):
 * autzen_trim.las (LAS 1.2 PDRF 3 with RGB, Oregon Lambert in US feet) and fusa.laz (LAZ, PDRF 1, UTM 54 south),
 * each ingested into a temporary store, then
 *  - `vantage export --format 3dtiles`: every GLB passes Khronos' gltf-validator with no error, tileset.json
 *    passes the 3D Tiles 1.1 schema check with every content file present, the tiles hold every point once,
 *    and the root frame lies where the file's place is (Autzen stadium, Eugene; UTM zone 54 south);
 *  - `vantage export --format copc`: laspy's CopcReader (lazrs) reads back exactly the input file's points as
 *    laspy reads them (every attribute both formats share, as multisets; PDRF 1/3 → 6/7 adds no information,
 *    and the scan angle goes from whole degrees to the 0.006° units of PDRF 6+).
 */
import { spawnSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { ingest } from '@vantage/lod';
import { sharedData } from './data.ts';
import { vantage } from './export-fixture.ts';
import { laspyPython } from './python.ts';
import { filesUnder, tileAttributes, tilePoints, tilesetProblems, validateGlbs } from './tiles3d-check.ts';

const FILES = [
  // Where the data is: the tileset's root frame must land there (degrees, tolerance in degrees).
  { id: 'autzen', rel: 'pdal/autzen_trim.las', points: 110_000, rgb: true, place: (lon: number, lat: number) => Math.abs(lon + 123.07) < 0.05 && Math.abs(lat - 44.06) < 0.05 },
  { id: 'fusa', rel: 'lastools/fusa.laz', points: 277_573, rgb: false, place: (lon: number, lat: number) => lon > 138 && lon < 144 && lat < 0 && lat > -80 },
];
const present = FILES.filter((f) => fs.existsSync(sharedData(f.rel)));
const PY = laspyPython();

/** ECEF (metres) → longitude, latitude (degrees) on WGS 84 (Bowring's formula: well under 1e-6° here). */
function lonLat(x: number, y: number, z: number): [number, number] {
  const a = 6378137, f = 1 / 298.257223563, b = a * (1 - f), e2 = f * (2 - f), ep2 = (a * a - b * b) / (b * b);
  const p = Math.hypot(x, y), th = Math.atan2(z * a, p * b);
  const lat = Math.atan2(z + ep2 * b * Math.sin(th) ** 3, p - e2 * a * Math.cos(th) ** 3);
  return [(Math.atan2(y, x) * 180) / Math.PI, (lat * 180) / Math.PI];
}

let tmp = '', storeDir = '';
beforeAll(async () => {
  tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-3dtiles-real-'));
  storeDir = path.join(tmp, 'store');
  for (const f of present) await ingest(storeDir, [sharedData(f.rel)], { id: f.id, workers: 1 });
}, 120_000);
afterAll(() => { if (tmp) fs.rmSync(tmp, { recursive: true, force: true }); });

describe.skipIf(!present.length)('3D Tiles of real files', () => {
  it.each(present)('$rel: every tile passes gltf-validator, the tileset the schema check, every point once, at its place', async (f) => {
    const out = path.join(tmp, `${f.id}-3dtiles`);
    const r = vantage('export', f.id, '--store', storeDir, '--format', '3dtiles', '--out', out, '--json');
    expect(r.stderr, r.stderr).toBe('');
    expect(r.code).toBe(0);
    expect(JSON.parse(r.stdout).points).toBe(f.points);

    const { problems, uris } = tilesetProblems(out);
    expect(problems).toEqual([]);
    const glbs = filesUnder(out, '.glb');
    expect(glbs.length).toBeGreaterThan(1);
    expect(uris.map((u) => path.normalize(u)).sort()).toEqual(glbs);
    const check = await validateGlbs(glbs.map((g) => path.join(out, g)));
    expect(check.errors, check.first.join('\n')).toBe(0);
    expect(glbs.reduce((s, g) => s + tilePoints(path.join(out, g)), 0)).toBe(f.points);
    // RGB as COLOR_0 exactly where the file has colours (autzen: PDRF 3; fusa: PDRF 1).
    for (const g of glbs) expect(tileAttributes(path.join(out, g)).includes('COLOR_0'), g).toBe(f.rgb);

    const ts = JSON.parse(fs.readFileSync(path.join(out, 'tileset.json'), 'utf8'));
    expect(ts.asset.extras).toMatchObject({ frame: 'enu', dataset: f.id });
    const m = ts.root.transform as number[];
    const [lon, lat] = lonLat(m[12]!, m[13]!, m[14]!);
    expect(f.place(lon, lat), `root frame at ${lon.toFixed(4)}, ${lat.toFixed(4)}`).toBe(true);
  }, 60_000);
});

describe.skipIf(!present.length || !PY)('COPC of real files, read by laspy', () => {
  // Both files through laspy: the input as written by its producer, the COPC as Vantage wrote it. Coordinates
  // compared as integers on the input's grid (the export keeps scale and offset), every other attribute both
  // point formats have, each as a sorted multiset of whole rows.
  const script = `
import json, sys, laspy, numpy as np
src = laspy.read(sys.argv[1])
with laspy.CopcReader.open(sys.argv[2]) as r:
    out = r.query()
    hdr = r.header
names = [n for n in ('intensity', 'return_number', 'number_of_returns', 'scan_direction_flag', 'edge_of_flight_line', 'classification', 'synthetic', 'key_point', 'withheld', 'user_data', 'point_source_id', 'gps_time', 'red', 'green', 'blue') if n in src.point_format.dimension_names]
def rows(p):
    cols = [np.round((np.asarray(p[c]) - o) / s).astype(np.int64) for c, s, o in zip('xyz', src.header.scales, src.header.offsets)]
    for n in names:
        a = np.asarray(p[n])
        cols.append(a.view(np.int64) if a.dtype == np.float64 else a.astype(np.int64))
    # The scan angle: whole degrees (rank) in PDRF 0-5, 0.006-degree units in PDRF 6-10.
    cols.append(np.round(np.asarray(p['scan_angle_rank']) / 0.006).astype(np.int64) if 'scan_angle_rank' in p.point_format.dimension_names else np.asarray(p['scan_angle']).astype(np.int64))
    m = np.stack(cols, axis=1)
    return m[np.lexsort(m.T[::-1])]
a, b = rows(src), rows(out)
labels = ['X', 'Y', 'Z'] + names + ['scan_angle']
diff = [] if a.shape != b.shape else [labels[k] for k in range(a.shape[1]) if not np.array_equal(a[:, k], b[:, k])]
json.dump({'in': len(src.points), 'out': len(out), 'fmt': hdr.point_format.id, 'version': str(hdr.version), 'names': labels,
           'differ': diff, 'equal': bool(a.shape == b.shape and np.array_equal(a, b))}, sys.stdout)
`;
  it.each(present)('$rel: the COPC holds exactly the input file\'s points', (f) => {
    const copc = path.join(tmp, `${f.id}.copc.laz`);
    const r = vantage('export', f.id, '--store', storeDir, '--format', 'copc', '--out', copc, '--json');
    expect(r.stderr, r.stderr).toBe('');
    expect(r.code).toBe(0);
    const py = spawnSync(PY!, ['-c', script, sharedData(f.rel), copc], { encoding: 'utf8', maxBuffer: 1 << 26, timeout: 60_000 });
    expect(py.status, py.stderr).toBe(0);
    const res = JSON.parse(py.stdout);
    expect(res.in).toBe(f.points);
    expect(res.out).toBe(f.points);
    expect(res.version).toBe('1.4');
    expect([6, 7, 8]).toContain(res.fmt); // the formats COPC allows
    expect(res.names).toEqual(expect.arrayContaining(['intensity', 'classification', 'return_number']));
    expect(res.differ).toEqual([]);
    expect(res.equal).toBe(true);
  }, 60_000);
});
