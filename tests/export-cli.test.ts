/**
 * `vantage export` on the command line: a --bbox / --classes subset of the shared scene (export-fixture.ts)
 * as COPC, LAZ and LAS holds exactly the points the store selects (every attribute, the layer as extra
 * bytes); bad input gets one clear line and exit 1 and leaves no file; a name that does not fit the format
 * gets a warning.
 */
import fs from 'node:fs';
import path from 'node:path';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { BBOX, dropScene, exportJson, fileRows, meta, prepareScene, storeDir, storeRows, tmp, vantage } from './export-fixture.ts';

beforeAll(() => prepareScene('vantage-export-cli-'), 240_000);
afterAll(dropScene);

describe('vantage export', () => {
  it('a --bbox / --classes subset as COPC, LAZ and LAS holds exactly the selected points', async () => {
    const filter = { bbox: BBOX, classes: [2, 6] };
    const expected = storeRows(filter);
    expect(expected.length).toBeGreaterThan(1000);
    expect(expected.length).toBeLessThan(meta.pointCount / 2);
    for (const format of ['copc', 'laz', 'las'] as const) {
      const out = path.join(tmp, `subset.${format === 'copc' ? 'copc.laz' : format}`);
      const r = exportJson('--format', format, '--bbox', BBOX.join(','), '--classes', '2,6', '--out', out);
      expect(r.points).toBe(expected.length);
      const { rows, header } = await fileRows(out);
      expect(rows, format).toEqual(expected);
      expect(header.copc).toBe(format === 'copc');
      expect(header.compressed).toBe(format !== 'las');
    }
    const boxOnly = path.join(tmp, 'box.las');
    exportJson('--format', 'las', '--bbox', BBOX.join(','), '--out', boxOnly);
    expect((await fileRows(boxOnly)).rows).toEqual(storeRows({ bbox: BBOX }));
  }, 120_000);

  it('bad input: one clear line, exit 1, no file left', () => {
    const bad = (args: string[], re: RegExp, out = path.join(tmp, 'bad.las')) => {
      const r = vantage('export', ...args, '--out', out);
      expect(r.code, r.stderr).toBe(1);
      expect(r.stderr).toMatch(re);
      expect(r.stderr.trim().split('\n')).toHaveLength(1);
      expect(r.stderr).not.toMatch(/\n\s+at |node_modules/);
      expect(fs.existsSync(out)).toBe(false);
    };
    bad(['nope', '--store', storeDir, '--format', 'las'], /no dataset "nope"/);
    bad(['site', '--store', storeDir, '--format', 'las', '--bbox', '1,2,3'], /--bbox: needs 6 numbers/);
    bad(['site', '--store', storeDir, '--format', 'las', '--bbox', '5,0,0,1,1,1'], /--bbox: minx 5 exceeds maxx 1/);
    bad(['site', '--store', storeDir, '--format', 'las', '--classes', '2,x'], /--classes: "x" is not a class value/);
    bad(['site', '--store', storeDir, '--format', 'e57'], /--format: "e57" is not one of copc, laz, las/);
    bad(['site', '--store', storeDir, '--format', 'laz', '--workers', '0'], /--workers must be 1…64, got 0/, path.join(tmp, 'bad.laz'));
    bad(['site', '--store', storeDir, '--format', 'las'], /--out: cannot write .*does not exist/, path.join(tmp, 'no-such-folder', 'x.las'));
    bad(['site', '--store', path.join(tmp, 'no-store'), '--format', 'las'], /No Vantage store/);
    // A name that does not fit the format: written, with a warning.
    const odd = path.join(tmp, 'odd.las');
    const r = vantage('export', 'site', '--store', storeDir, '--format', 'laz', '--classes', '6', '--out', odd);
    expect(r.code, r.stderr).toBe(0);
    expect(r.stderr).toMatch(/warning: --out odd\.las does not end in \.laz/);
    expect(fs.readFileSync(odd).subarray(0, 4).toString()).toBe('LASF');
  }, 120_000);

  it('a filter no point matches: a valid empty COPC file and a warning', async () => {
    const out = path.join(tmp, 'none.copc.laz');
    const r = vantage('export', 'site', '--store', storeDir, '--format', 'copc', '--classes', '99', '--out', out, '--json');
    expect(r.code, r.stderr).toBe(0);
    expect(r.stderr).toMatch(/warning: no point of site matched the filter/);
    expect(JSON.parse(r.stdout)).toMatchObject({ points: 0, bytesPerPoint: 0 });
    const { rows, header } = await fileRows(out);
    expect(rows).toEqual([]);
    expect(header.copc).toBe(true);
    expect(header.evlrs.find((e) => e.userId === 'copc' && e.recordId === 1000)?.data.byteLength).toBe(32); // the root, 0 points
  }, 60_000);
});
