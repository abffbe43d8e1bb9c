/**
 * PostgreSQL for a local cluster and for tests: Debian's binaries (initdb, postgres), a data folder
 * `<dir>/data`, listening on 127.0.0.1 only (a free port unless one is given), its unix socket inside `dir`,
 * fsync on (the cluster tests check that acknowledged writes survive a kill). The role `vantage` gets a
 * generated password and owns the database `vantage`; `database(name)` makes more. Credentials are kept in
 * `<dir>/credentials.json` (0600) so a detached instance started again on the same folder keeps its data.
 *
 * PostgreSQL refuses to run as root: when we are root, the folder is chowned to the `postgres` user and the
 * binaries run through spawnService's `user` (runuser).
 */
import { execFileSync } from 'node:child_process';
import crypto from 'node:crypto';
import fs from 'node:fs';
import path from 'node:path';
import pg from 'pg';
import { freePort, spawnService, stopPid, waitReady, type RunningService } from './process.ts';

export interface PostgresOptions {
  dir: string;
  port?: number;
  detached?: boolean;
}

export interface RunningPostgres extends RunningService {
  /** Creates the database `name` (owned by `vantage`) when missing; its postgres:// URL. */
  database(name: string): Promise<string>;
}

interface Credentials {
  superuser: string;
  vantage: string;
}

const PG_USER = 'postgres';
const asRoot = (): boolean => process.getuid?.() === 0;

/** The newest Debian PostgreSQL bin folder (/usr/lib/postgresql/<major>/bin), else whatever is on PATH. */
export function postgresBinDir(): string | null {
  const base = '/usr/lib/postgresql';
  let majors: string[] = [];
  try {
    majors = fs.readdirSync(base).filter((v) => /^\d+$/.test(v) && fs.existsSync(path.join(base, v, 'bin', 'postgres')));
  } catch {
    /* not Debian's layout */
  }
  majors.sort((a, b) => Number(b) - Number(a));
  return majors.length ? path.join(base, majors[0], 'bin') : null;
}

function binary(name: 'initdb' | 'postgres'): string {
  const dir = postgresBinDir();
  if (dir) return path.join(dir, name);
  for (const p of (process.env.PATH ?? '').split(':')) if (p && fs.existsSync(path.join(p, name))) return path.join(p, name);
  throw new Error(`PostgreSQL's ${name} was not found (looked in /usr/lib/postgresql/*/bin and PATH); install Debian's postgresql (scripts/setup-cluster.sh does)`);
}

/** The `postgres` user must reach `dir`: give "others" traversal (x only, never read) on the folders above it. */
function letPostgresIn(dir: string): void {
  for (let d = path.dirname(path.resolve(dir)); d !== path.dirname(d); d = path.dirname(d)) {
    const st = fs.statSync(d);
    if ((st.mode & 0o001) === 0) fs.chmodSync(d, (st.mode & 0o7777) | 0o001);
  }
}

function chownToPostgres(target: string): void {
  if (asRoot()) execFileSync('chown', ['-R', `${PG_USER}:${PG_USER}`, target]);
}

const password = (): string => crypto.randomBytes(18).toString('base64url');
const url = (user: string, pass: string, port: number, db: string): string =>
  `postgres://${user}:${encodeURIComponent(pass)}@127.0.0.1:${port}/${db}`;

/** initdb once; the credentials file is written only after initdb succeeded. */
function initialise(dir: string, data: string): Credentials {
  const credFile = path.join(dir, 'credentials.json');
  if (fs.existsSync(path.join(data, 'PG_VERSION')) && fs.existsSync(credFile)) return JSON.parse(fs.readFileSync(credFile, 'utf8')) as Credentials;
  fs.rmSync(data, { recursive: true, force: true });
  const cred: Credentials = { superuser: password(), vantage: password() };
  const pwfile = path.join(dir, 'initdb.pw');
  fs.writeFileSync(pwfile, cred.superuser + '\n', { mode: 0o600 });
  chownToPostgres(pwfile);
  const args = ['-D', data, '-U', PG_USER, `--pwfile=${pwfile}`, '--auth=scram-sha-256', '-E', 'UTF8', '--locale=C', '--no-instructions'];
  try {
    const [cmd, argv] = asRoot() ? ['runuser', ['-u', PG_USER, '--', binary('initdb'), ...args]] : [binary('initdb'), args];
    execFileSync(cmd, argv, { cwd: dir, stdio: ['ignore', 'pipe', 'pipe'] });
  } catch (e) {
    const err = e as { stderr?: Buffer; message: string };
    throw new Error(`initdb of ${data} failed: ${err.stderr?.toString().trim() || err.message}`);
  } finally {
    fs.rmSync(pwfile, { force: true });
  }
  fs.writeFileSync(credFile, JSON.stringify(cred) + '\n', { mode: 0o600 });
  return cred;
}

async function query(connectionString: string, sql: string, params: unknown[] = []): Promise<pg.QueryResult> {
  const c = new pg.Client({ connectionString, connectionTimeoutMillis: 2000 });
  c.on('error', () => undefined);
  try {
    await c.connect();
    return await c.query(sql, params);
  } finally {
    await c.end().catch(() => undefined);
  }
}

const ident = (name: string): string => {
  if (!/^[a-z_][a-z0-9_]{0,62}$/.test(name)) throw new Error(`database name "${name}" is not valid: lower-case letters, digits and _ only, not starting with a digit`);
  return name;
};

/** The postmaster's pid (first line of postmaster.pid), or 0 when it is not running. */
function postmasterPid(data: string): number {
  try {
    return Number(fs.readFileSync(path.join(data, 'postmaster.pid'), 'utf8').split('\n')[0]) || 0;
  } catch {
    return 0;
  }
}

/**
 * Stops the PostgreSQL of a folder (also one started detached by another process): SIGINT is the "fast"
 * shutdown (sessions are ended, a checkpoint is written); SIGTERM would wait for every client to leave.
 */
export async function stopPostgres(dir: string, graceMs = 10_000): Promise<void> {
  const pid = postmasterPid(path.join(dir, 'data'));
  if (!pid) return;
  try {
    process.kill(pid, 'SIGINT');
  } catch {
    return;
  }
  const alive = () => {
    try {
      process.kill(pid, 0);
      return true;
    } catch {
      return false;
    }
  };
  const until = Date.now() + graceMs;
  while (alive() && Date.now() < until) await new Promise((r) => setTimeout(r, 50));
  if (alive()) await stopPid(pid, 0);
}

export async function startPostgres(o: PostgresOptions): Promise<RunningPostgres> {
  const dir = path.resolve(o.dir);
  const data = path.join(dir, 'data');
  const run = path.join(dir, 'run');
  fs.mkdirSync(run, { recursive: true });
  if (asRoot()) {
    letPostgresIn(dir);
    fs.chmodSync(dir, 0o711);
    chownToPostgres(run);
    if (fs.existsSync(data)) chownToPostgres(data);
    execFileSync('chown', [`${PG_USER}:${PG_USER}`, dir]);
  }
  if (postmasterPid(data)) throw new Error(`PostgreSQL already runs on ${data} (pid ${postmasterPid(data)}); stop it first (stopPostgres)`);
  const cred = initialise(dir, data);
  const port = o.port ?? (await freePort());
  // A unix socket path is limited to 107 bytes; without room for one, TCP only.
  const socketDir = Buffer.byteLength(path.join(run, `.s.PGSQL.${port}`)) < 100 ? run : '';
  const proc = spawnService({
    name: 'postgres',
    command: binary('postgres'),
    args: ['-D', data, '-p', String(port), '-c', 'listen_addresses=127.0.0.1', '-c', `unix_socket_directories=${socketDir}`, '-c', 'fsync=on', '-c', 'synchronous_commit=on'],
    dir,
    user: PG_USER,
    detached: o.detached,
  });
  const admin = (db = 'postgres') => url(PG_USER, cred.superuser, port, db);
  const stop = async () => {
    await stopPostgres(dir);
    await proc.stop(5000);
  };
  try {
    await waitReady('postgres', proc, async () => {
      try {
        await query(admin(), 'select 1');
        return true;
      } catch {
        return false;
      }
    }, 60_000);
    // Idempotent: a detached instance started again on its folder has them already.
    const role = await query(admin(), 'select 1 from pg_roles where rolname = $1', ['vantage']);
    if (!role.rowCount) await query(admin(), `create role vantage login password '${cred.vantage.replace(/'/g, "''")}'`);
    const database = async (name: string): Promise<string> => {
      ident(name);
      const have = await query(admin(), 'select 1 from pg_database where datname = $1', [name]);
      if (!have.rowCount) {
        try {
          await query(admin(), `create database ${name} owner vantage`);
        } catch (e) {
          // Two callers at once: the loser sees "already exists", which is what it wanted.
          if ((e as { code?: string }).code !== '42P04') throw e;
        }
      }
      return url('vantage', cred.vantage, port, name);
    };
    const main = await database('vantage');
    await query(main, 'select 1');
    return { name: 'postgres', url: main, pid: postmasterPid(data) || proc.pid, dir, stop, database };
  } catch (e) {
    await stop();
    throw e;
  }
}
