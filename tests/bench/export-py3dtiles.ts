/**
 * py3dtiles (PyPI) for `npm run bench:export`: installed on demand into setup's venv (.vantage/py, tests/python.ts)
 * at a pinned version, keeping the venv's numpy (setup pins one py3dtiles' numba accepts), then run as its
 * CLI on a LAS file: 3D Tiles 1.0 (.pnts) or 1.1 (glTF, --spec-version 1.1), output in ECEF (--srs_out 4978,
 * as Vantage's tilesets are placed), both cores (--jobs 2).
 */
import { spawnSync } from 'node:child_process';
import fs from 'node:fs';
import path from 'node:path';
import { VENV, VENV_PYTHON } from '../python.ts';
import { filesUnder, folderBytes } from '../tiles3d-check.ts';
import { timed, type Timed } from './export-timing.ts';

/** The version measured (the newest PyPI served on 2026-12-18; the figures are of 12.1). */
export const PY3DTILES_VERSION = '12.1.1';
const BIN = path.join(VENV, 'bin/py3dtiles');

function installed(): string | null {
  const r = spawnSync(VENV_PYTHON, ['-c', 'import importlib.metadata as m; print(m.version("py3dtiles"))'], { encoding: 'utf8' });
  return r.status === 0 ? r.stdout.trim() : null;
}

/** py3dtiles' CLI, installed into the venv first when it is not there at PY3DTILES_VERSION. */
export function ensurePy3dtiles(): string {
  if (!fs.existsSync(VENV_PYTHON)) throw new Error(`no Python venv at ${VENV}: run npm run setup first (it makes the venv)`);
  if (installed() !== PY3DTILES_VERSION) {
    const numpy = spawnSync(VENV_PYTHON, ['-c', 'import numpy; print(numpy.__version__)'], { encoding: 'utf8' }).stdout.trim();
    console.error(`bench:export: pip install py3dtiles[las]==${PY3DTILES_VERSION} into ${VENV} (numpy kept at ${numpy}) …`);
    const r = spawnSync(VENV_PYTHON, ['-m', 'pip', 'install', '-q', '--disable-pip-version-check', `py3dtiles[las]==${PY3DTILES_VERSION}`, `numpy==${numpy}`], { encoding: 'utf8', stdio: ['ignore', 'inherit', 'inherit'] });
    if (r.status !== 0 || installed() !== PY3DTILES_VERSION) throw new Error(`installing py3dtiles ${PY3DTILES_VERSION} into ${VENV} failed (exit ${r.status})`);
  }
  return BIN;
}

export interface Py3dtilesRun extends Timed { spec: '1.0' | '1.1'; out: string; bytes: number; tiles: number; tileFiles: string[] }

/**
 * `py3dtiles convert las --out out --spec-version spec` (out replaced), with `extra` as --extra-fields (laspy's
 * field names; by default py3dtiles writes positions and RGB only).
 */
export function py3dtiles(las: string, out: string, spec: '1.0' | '1.1', extra: string[] = []): Py3dtilesRun {
  fs.rmSync(out, { recursive: true, force: true });
  const t = timed(BIN, ['convert', las, '--out', out, '--overwrite', '--srs_out', '4978', '--jobs', '2', '--spec-version', spec, ...extra.flatMap((f) => ['--extra-fields', f])]);
  const ext = spec === '1.0' ? '.pnts' : '.glb';
  const tileFiles = filesUnder(out, ext).map((f) => path.join(out, f));
  if (!tileFiles.length) throw new Error(`py3dtiles wrote no ${ext} tile into ${out}:\n${t.stderr.slice(-2000)}`);
  return { ...t, spec, out, bytes: folderBytes(out), tiles: tileFiles.length, tileFiles };
}
