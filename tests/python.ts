/**
 * The Python the tests and benchmarks use for laspy (and py3dtiles): the venv scripts/setup.sh makes at
 * .vantage/py (laspy[lazrs], numpy, pinned there), found first unless $VANTAGE_LASPY_PYTHON names another.
 */
import { spawnSync } from 'node:child_process';
import path from 'node:path';
import { REPO_ROOT } from './data.ts';

/** The venv scripts/setup.sh makes (laspy, lazrs, numpy; py3dtiles added by npm run bench:export). */
export const VENV = path.join(REPO_ROOT, '.vantage/py');
export const VENV_PYTHON = path.join(VENV, 'bin/python');

/** A Python with laspy (CopcReader) and lazrs: $VANTAGE_LASPY_PYTHON, else setup's venv, else python3 on the PATH. */
export function laspyPython(): string | null {
  for (const p of [process.env.VANTAGE_LASPY_PYTHON, VENV_PYTHON, 'python3']) {
    if (!p) continue;
    const r = spawnSync(p, ['-c', 'import laspy, lazrs; laspy.CopcReader'], { encoding: 'utf8' });
    if (r.status === 0) return p;
  }
  return null;
}
