/**
 * A real OGC API client end to end: OWSLib (Debian's python3-owslib, installed by scripts/setup.sh) drives
 * the processes API of a server on a temporary store with a user's API token — landing page, API definition,
 * conformance, process list and description, an asynchronous execution of pipelines/outliers.json on a
 * generated cloud with known outliers, the job's status and results (tests/fixtures/owslib_client.py).
 */
import { execFile } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { createPointWriter, openPointFile } from '@vantage/las';
import { createServer, type RunningServer, type VantageServer } from '@vantage/server';
import { Store } from '@vantage/store';
import { REPO_ROOT } from './data.ts';

/** Debian's interpreter: python3-owslib is installed for it (not for a pyenv or venv python3). */
const PYTHON = '/usr/bin/python3';
const CLIENT = path.join(REPO_ROOT, 'tests/fixtures/owslib_client.py');

const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-owslib-'));
const storeDir = path.join(tmp, 'store');

/**
 * A 40 × 40 grid with 1 m spacing on a plane, plus OUTLIERS points tens of metres away from it and from
 * each other: statistical outlier removal (k = 8, 2 σ) flags exactly those.
 */
const OUTLIERS: [number, number, number][] = [[-60, 20, 0], [100, 20, 5], [20, -70, 0], [20, 110, -5], [20, 20, 80]];
async function writeCloud(file: string): Promise<number> {
  const n = 40 * 40 + OUTLIERS.length;
  const X = new Int32Array(n), Y = new Int32Array(n), Z = new Int32Array(n);
  for (let i = 0; i < 1600; i++) { X[i] = (i % 40) * 100; Y[i] = Math.floor(i / 40) * 100; }
  OUTLIERS.forEach(([x, y, z], j) => { X[1600 + j] = x * 100; Y[1600 + j] = y * 100; Z[1600 + j] = z * 100; });
  const w = await createPointWriter(file, { pointFormat: 0, version: '1.2', scale: [0.01, 0.01, 0.01], offset: [0, 0, 0] });
  await w.writeChunk({ count: n, X, Y, Z, attributes: {} });
  await w.close();
  return n;
}

const run = (args: string[]): Promise<{ code: number; stdout: string; stderr: string }> =>
  new Promise((resolve) => {
    execFile(PYTHON, args, { timeout: 180_000 }, (err, stdout, stderr) => resolve({ code: err ? (typeof err.code === 'number' ? err.code : 1) : 0, stdout, stderr }));
  });

describe('OWSLib drives the processes API', () => {
  let server: VantageServer;
  let running: RunningServer;
  let token = '';
  let points = 0;

  beforeAll(async () => {
    Store.open(storeDir, { create: true }).close();
    server = createServer({ storeDir, webRoot: path.join(tmp, 'no-web'), pipelineDirs: [path.join(REPO_ROOT, 'pipelines')], pipelineThreads: 2 });
    running = await server.listen(0, '127.0.0.1');
    const u = await server.access.users.create({ username: 'surveyor', password: 'a long surveyor password', role: 'user' });
    token = (await server.access.users.createToken(u.id, 'owslib')).token;
    fs.mkdirSync(path.join(storeDir, 'files', 'surveyor'), { recursive: true });
    points = await writeCloud(path.join(storeDir, 'files', 'surveyor', 'cloud.las'));
  });
  afterAll(async () => {
    await running?.close();
    fs.rmSync(tmp, { recursive: true, force: true });
  });

  it('lists, describes, executes with an API token, follows the job and reads the results', async () => {
    const probe = await run(['-c', 'import owslib.ogcapi.processes']);
    expect(probe.code, `python3-owslib is missing for ${PYTHON} (run bash scripts/setup.sh): ${probe.stderr}`).toBe(0);

    const inputs = { 'read.path': 'cloud.las', 'write.path': 'clean.las' };
    const r = await run([CLIENT, `${running.url}/`, token, 'outliers', JSON.stringify(inputs)]);
    expect(r.code, r.stderr).toBe(0);
    const seen = JSON.parse(r.stdout);

    expect(seen.landing.title).toBe('Vantage');
    expect(seen.landing.rels).toEqual(expect.arrayContaining(['self', 'service-desc', 'service-doc',
      'http://www.opengis.net/def/rel/ogc/1.0/conformance', 'http://www.opengis.net/def/rel/ogc/1.0/processes', 'http://www.opengis.net/def/rel/ogc/1.0/job-list']));
    expect(seen.openapi.version).toMatch(/^3\.0\./);
    expect(seen.openapi.paths).toEqual(expect.arrayContaining(['/processes', '/processes/{processId}/execution', '/jobs/{jobId}', '/jobs/{jobId}/results']));
    expect(seen.conformsTo).toEqual(expect.arrayContaining(['http://www.opengis.net/spec/ogcapi-processes-1/1.0/conf/core', 'http://www.opengis.net/spec/ogcapi-common-1/1.0/conf/landing-page']));
    expect(seen.processes).toContain('outliers');
    expect(seen.description).toMatchObject({ id: 'outliers', inputs: expect.arrayContaining(['read.path', 'write.path', 'outliers.k']), outputs: expect.arrayContaining(['write', 'summary']) });
    expect(seen.anonymous_execute).toBe(401);

    expect(seen.job.statuses[0]).toMatch(/^(accepted|running)$/);
    expect(seen.job.statuses.at(-1)).toBe('successful');
    expect(seen.job.progress).toBe(100);
    expect(seen.listed).toContain(seen.job.id);
    const out = seen.results.outputs;
    expect(seen.results.jobID).toBe(seen.job.id);
    expect(out.read.points).toBe(points);
    expect(out.outliers.outliers).toBe(OUTLIERS.length);
    expect(out.write).toMatchObject({ path: path.join(fs.realpathSync(storeDir), 'files', 'surveyor', 'clean.las'), points });

    // The written file: every point, exactly the far ones classified low noise (7).
    const f = await openPointFile(out.write.path);
    const flagged: number[] = [];
    let seq = 0;
    for await (const c of f.chunks()) {
      const cls = c.attributes.classification;
      for (let i = 0; i < c.count; i++, seq++) if (cls[i] === 7) flagged.push(seq);
    }
    await f.close();
    expect(seq).toBe(points);
    expect(flagged).toEqual(OUTLIERS.map((_, j) => 1600 + j));
  }, 200_000);
});
