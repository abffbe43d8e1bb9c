/**
 * The bare C loop of the panorama figures (bare.c): compiled with gcc -O2 into a temporary folder on each run
 * (so the figure is always this source on this machine), then run on the flat points file of points.ts.
 */
import { execFileSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

const SOURCE = path.join(path.dirname(fileURLToPath(import.meta.url)), 'bare.c');

export interface BareResult { points: number; covered: number; threads: number; repeats: number; best: number; median: number }

export function compileBare(): { exe: string; dir: string; compiler: string } {
  const dir = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-bare-'));
  const exe = path.join(dir, 'bare');
  execFileSync('gcc', ['-O2', '-o', exe, SOURCE, '-lm', '-lpthread'], { stdio: ['ignore', 'inherit', 'inherit'] });
  const compiler = execFileSync('gcc', ['--version'], { encoding: 'utf8' }).split('\n')[0];
  return { exe, dir, compiler };
}

/** Position relative to the points file's origin; an ODS view of W×H with the given heading and IPD. */
export function runBare(exe: string, file: string, view: { width: number; height: number; position: [number, number, number]; heading: number; ipd: number },
  opts: { threads: 1 | 2; repeats: number; ppm?: string }): BareResult {
  const args = [file, view.width, view.height, ...view.position, view.heading, view.ipd, opts.threads, opts.repeats, ...(opts.ppm ? [opts.ppm] : [])].map(String);
  return JSON.parse(execFileSync(exe, args, { encoding: 'utf8', stdio: ['ignore', 'pipe', 'inherit'] })) as BareResult;
}

/**
 * The loop draws where projection.ts says (so its figure is the figure of the right work): four points in four
 * directions, each with its own colour, rendered into a small ODS pair; each eye's pixel of projectPoint (floor
 * of its fractional coordinates) must hold that colour. Throws naming the point otherwise.
 */
export function checkBare(exe: string, dir: string, projectPoint: (view: import('@vantage/panorama/projection').PanoramaView, p: [number, number, number]) => { x: number; y: number }[]): void {
  const pts: [number, number, number][] = [[10, 3, 2], [-4, 12, -1.5], [-20, -7, 6], [5, -9, -3]];
  const colors = [0xff0000ff, 0xff00ff00, 0xffff0000, 0xff00ffff];
  const file = path.join(dir, 'check.bin'), ppm = path.join(dir, 'check.ppm');
  const buf = Buffer.alloc(4 + pts.length * 16);
  buf.writeUInt32LE(pts.length, 0);
  pts.forEach((p, i) => { p.forEach((v, k) => buf.writeFloatLE(v, 4 + 12 * i + 4 * k)); buf.writeUInt32LE(colors[i], 4 + 12 * pts.length + 4 * i); });
  fs.writeFileSync(file, buf);
  const view = { projection: 'ods' as const, width: 720, height: 720, position: [0.5, -0.25, 0.1] as [number, number, number], heading: 33, ipd: 0.5 };
  runBare(exe, file, view, { threads: 2, repeats: 1, ppm });
  const img = fs.readFileSync(ppm);
  const data = img.subarray(img.length - view.width * view.height * 3);
  pts.forEach((p, i) => {
    for (const q of projectPoint(view, p)) {
      const o = (Math.floor(q.y) * view.width + Math.floor(q.x)) * 3;
      const want = [colors[i] & 255, (colors[i] >> 8) & 255, (colors[i] >> 16) & 255];
      if (data[o] !== want[0] || data[o + 1] !== want[1] || data[o + 2] !== want[2]) {
        throw new Error(`bare loop: point ${p.join(',')} is not at projectPoint's pixel ${Math.floor(q.x)},${Math.floor(q.y)}`);
      }
    }
  });
}
