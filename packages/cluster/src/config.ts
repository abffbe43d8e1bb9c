/**
 * The cluster settings of every Vantage process (`vantage serve`, `vantage worker`, `vantage ingest`): where the
 * payloads live (--storage / VANTAGE_STORAGE), the shared database (--db / VANTAGE_DB) and the queue and
 * pub-sub (--redis / VANTAGE_REDIS). One home for the flags, their environment variables, their checks and
 * their help text, so the commands cannot drift apart. A flag wins over its variable; none of them set is the
 * embedded default (files and sqlite in the store folder, exactly as without cluster mode).
 */
// No import of @vantage/storage here: it loads the AWS SDK (~0.3 s), which the embedded default must not pay at
// every command's start; the storage URL's check imports it only when a storage URL is given.

export interface ClusterSettings {
  /** `s3://bucket[/prefix]?endpoint=…` or a folder / file:// URL; unset: the store folder itself. */
  storage?: string;
  /** `postgres://user:pass@host:port/database`; unset: sqlite files in the store folder. */
  db?: string;
  /** `redis://host:port`; unset: no queue (ingest runs in-process) and no cross-replica pub-sub. */
  redis?: string;
}

export type ClusterSetting = keyof ClusterSettings;

/** The flags as commander declares them, their variables and help text. */
export const CLUSTER_FLAGS: Record<ClusterSetting, { flag: string; env: string; help: string }> = {
  storage: {
    flag: '--storage <url>',
    env: 'VANTAGE_STORAGE',
    help: 'where payloads live: s3://<bucket>[/<prefix>]?endpoint=http://host:8333 (credentials: AWS_ACCESS_KEY_ID, AWS_SECRET_ACCESS_KEY) or a folder; default: the store folder (env VANTAGE_STORAGE)',
  },
  db: {
    flag: '--db <url>',
    env: 'VANTAGE_DB',
    help: 'shared database for catalog, users, jobs and uploads: postgres://user:pass@host:5432/vantage; default: sqlite files in the store folder (env VANTAGE_DB)',
  },
  redis: {
    flag: '--redis <url>',
    env: 'VANTAGE_REDIS',
    help: 'Redis for the work queue and change streams across processes: redis://host:6379 (env VANTAGE_REDIS)',
  },
};

const name = (k: ClusterSetting): string => `${CLUSTER_FLAGS[k].flag.split(' ')[0]} (or ${CLUSTER_FLAGS[k].env})`;

/** A URL with its password replaced, for messages and logs. */
export function redactUrl(u: string): string {
  try {
    const p = new URL(u);
    if (p.password) p.password = '***';
    return p.toString();
  } catch {
    return u.replace(/\/\/([^:/@]*):[^@/]*@/, '//$1:***@');
  }
}

function checkDb(v: string): string {
  let u: URL;
  try {
    u = new URL(v);
  } catch {
    throw new Error(`${name('db')}: "${redactUrl(v)}" is not a URL; expected postgres://user:password@host:5432/database`);
  }
  if (u.protocol !== 'postgres:' && u.protocol !== 'postgresql:') throw new Error(`${name('db')}: "${redactUrl(v)}" is not a postgres:// URL (without it, the store folder's sqlite files are used)`);
  if (!u.hostname) throw new Error(`${name('db')}: "${redactUrl(v)}" names no host`);
  if (u.pathname.replace(/^\//, '') === '') throw new Error(`${name('db')}: "${redactUrl(v)}" names no database (…/vantage)`);
  return v;
}

function checkRedis(v: string): string {
  let u: URL;
  try {
    u = new URL(v);
  } catch {
    throw new Error(`${name('redis')}: "${redactUrl(v)}" is not a URL; expected redis://host:6379`);
  }
  if (u.protocol !== 'redis:' && u.protocol !== 'rediss:') throw new Error(`${name('redis')}: "${redactUrl(v)}" is not a redis:// URL`);
  if (!u.hostname) throw new Error(`${name('redis')}: "${redactUrl(v)}" names no host`);
  return v;
}

async function checkStorage(v: string): Promise<string> {
  const { parseStorageUrl } = await import('@vantage/storage');
  try {
    parseStorageUrl(v);
  } catch (e) {
    throw new Error(`${name('storage')}: ${(e as Error).message}`);
  }
  return v;
}

const CHECK: Record<ClusterSetting, (v: string) => string | Promise<string>> = { storage: checkStorage, db: checkDb, redis: checkRedis };

/**
 * The settings of this process: each flag, else its environment variable, checked (an error names the flag and
 * the problem). `need` lists settings the command cannot do without (a worker needs all three).
 */
export async function clusterSettings(flags: Partial<ClusterSettings>, o: { env?: NodeJS.ProcessEnv; need?: ClusterSetting[] } = {}): Promise<ClusterSettings> {
  const env = o.env ?? process.env;
  const out: ClusterSettings = {};
  for (const k of Object.keys(CLUSTER_FLAGS) as ClusterSetting[]) {
    const raw = flags[k] ?? env[CLUSTER_FLAGS[k].env];
    const v = raw?.trim();
    if (raw !== undefined && !v) throw new Error(`${name(k)}: empty`);
    if (v) out[k] = await CHECK[k](v);
    else if (o.need?.includes(k)) throw new Error(`${name(k)} is required: ${CLUSTER_FLAGS[k].help}`);
  }
  return out;
}

/** Whether any shared service is configured (the process is one of several that share state). */
export const isClusterMode = (s: ClusterSettings): boolean => !!(s.storage || s.db || s.redis);

/** The environment variables that give a child process these settings. */
export function clusterEnv(s: ClusterSettings): Record<string, string> {
  const e: Record<string, string> = {};
  for (const k of Object.keys(CLUSTER_FLAGS) as ClusterSetting[]) if (s[k]) e[CLUSTER_FLAGS[k].env] = s[k]!;
  return e;
}

/** One line saying what the process uses (passwords hidden). */
export function describeClusterSettings(s: ClusterSettings): string {
  return [`storage ${s.storage ? redactUrl(s.storage) : 'the store folder'}`, `db ${s.db ? redactUrl(s.db) : 'sqlite in the store folder'}`, ...(s.redis ? [`redis ${redactUrl(s.redis)}`] : [])].join(', ');
}
