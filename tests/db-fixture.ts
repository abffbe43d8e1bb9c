/**
 * Which database the access and workspace suites run on. Each suite runs on sqlite as it is (the default:
 * <store>/access.sqlite); its `*.pg.test.ts` twin calls `usePostgres()` and then imports the suite, which asks
 * `accessDbFor(name)` for its database: undefined on sqlite, and on PostgreSQL a fresh database of one server
 * started for the test file (in a temp folder, through @vantage/cluster) and stopped by `closeDbFixture`.
 */
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { startPostgres, type RunningPostgres } from '@vantage/cluster';

type Variant = 'sqlite' | 'postgres';
const KEY = Symbol.for('vantage.test.db');
const state = globalThis as unknown as { [KEY]?: Variant };

/** The twin files call it before importing their suite. */
export function usePostgres(): void {
  state[KEY] = 'postgres';
}

export const dbVariant = (): Variant => state[KEY] ?? 'sqlite';

let pg: Promise<RunningPostgres> | null = null;
let dir: string | null = null;
let seq = 0;

/** The access database a suite's server should use: undefined (its store's sqlite file), or a new PostgreSQL database's URL. */
export async function accessDbFor(name: string): Promise<string | undefined> {
  if (dbVariant() === 'sqlite') return undefined;
  pg ??= (async () => {
    dir = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-pg-'));
    return startPostgres({ dir: path.join(dir, 'pg') });
  })();
  return (await pg).database(`${name.replace(/[^a-z0-9_]/gi, '_').toLowerCase()}_${++seq}`);
}

/** Stops the file's PostgreSQL (if one was started) and removes its folder. */
export async function closeDbFixture(): Promise<void> {
  const p = pg;
  pg = null;
  if (p) await (await p.catch(() => null))?.stop();
  if (dir) fs.rmSync(dir, { recursive: true, force: true });
  dir = null;
}
