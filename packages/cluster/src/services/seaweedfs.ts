/**
 * SeaweedFS as the S3-compatible object store of the local cluster and the tests: one `weed server -s3`
 * process (master, volume, filer and S3 gateway in one, the simplest to start and stop as a unit) on free
 * loopback ports, data under `<dir>/data`, and an S3 identity file with one admin identity whose keys are made
 * here, so every request is really signed and checked. Ready once an authenticated ListBuckets answers.
 */
import { execFile } from 'node:child_process';
import { randomBytes } from 'node:crypto';
import fs from 'node:fs';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { promisify } from 'node:util';
import { listBuckets } from '@vantage/storage';
import { freePort, spawnService, waitReady, type RunningService } from './process.ts';

const root = path.resolve(path.dirname(fileURLToPath(import.meta.url)), '../../../..');

export interface SeaweedfsService extends RunningService {
  /** `http://127.0.0.1:<s3 port>` */
  endpoint: string;
  accessKey: string;
  secretKey: string;
  /** The `--storage` URL of a bucket (and prefix) on this server. */
  storageUrl(bucket: string, prefix?: string): string;
  /** AWS_ACCESS_KEY_ID and AWS_SECRET_ACCESS_KEY of the admin identity (for child processes). */
  env: Record<string, string>;
  /** Milliseconds from the spawn to the first authenticated ListBuckets. */
  readyMs: number;
}

/** The weed binary: `scripts/seaweedfs.sh` prints it (building it once per machine; it waits while another builds). */
export async function weedBinary(): Promise<string> {
  if (process.env.VANTAGE_WEED && fs.existsSync(process.env.VANTAGE_WEED)) return process.env.VANTAGE_WEED;
  try {
    const { stdout } = await promisify(execFile)('bash', [path.join(root, 'scripts/seaweedfs.sh')], { maxBuffer: 1 << 20, timeout: 20 * 60_000 });
    const bin = stdout.trim().split('\n').pop() ?? '';
    if (!bin || !fs.existsSync(bin)) throw new Error(`scripts/seaweedfs.sh printed "${bin}", which is not a file`);
    return bin;
  } catch (e) {
    const err = e as { stderr?: string; message: string };
    throw new Error(`SeaweedFS: no weed binary (scripts/seaweedfs.sh failed): ${(err.stderr || err.message).trim().split('\n').slice(-3).join(' | ')}`);
  }
}

interface Keys {
  accessKey: string;
  secretKey: string;
}

/**
 * The identity file. Kept in the service folder and reused when it exists, so that a detached cluster started
 * again on the same data answers to the same keys (its clients' environment stays valid).
 */
function identity(dir: string): { file: string; keys: Keys } {
  const file = path.join(dir, 's3.json');
  try {
    const cfg = JSON.parse(fs.readFileSync(file, 'utf8'));
    const c = cfg.identities?.[0]?.credentials?.[0];
    if (c?.accessKey && c?.secretKey) return { file, keys: { accessKey: c.accessKey, secretKey: c.secretKey } };
  } catch {
    /* none yet (or unreadable): make new keys */
  }
  const keys = { accessKey: `VANTAGE${randomBytes(7).toString('hex').toUpperCase()}`, secretKey: randomBytes(30).toString('base64url') };
  const cfg = { identities: [{ name: 'vantage-admin', credentials: [keys], actions: ['Admin', 'Read', 'Write', 'List', 'Tagging'] }] };
  fs.writeFileSync(file, JSON.stringify(cfg, null, 2), { mode: 0o600 });
  return { file, keys };
}

/** Distinct free ports (freePort alone could hand out the same one twice, since each is released at once). */
async function ports(n: number, first?: number): Promise<number[]> {
  const out = first ? [first] : [];
  while (out.length < n) {
    const p = await freePort();
    if (!out.includes(p)) out.push(p);
  }
  return out;
}

export async function startSeaweedfs(o: { dir: string; port?: number; detached?: boolean }): Promise<SeaweedfsService> {
  // Eight ports are picked free and released before weed binds them; another process's outgoing connection can
  // take one meanwhile (they come from the same ephemeral range: seen once in a full test run, the volume server
  // exiting with a fatal bind error). weed then exits while starting: try again on fresh ports.
  for (let attempt = 1; ; attempt++) {
    try {
      return await startOnce(o);
    } catch (e) {
      if (o.port || attempt >= 3 || !/exited while starting/.test((e as Error).message)) throw e;
    }
  }
}

/**
 * True once the master's topology has a volume server holding at least `volumes` volumes (`/dir/status`): before
 * that, objects stored earlier cannot be read and new ones cannot be written.
 */
async function volumesRegistered(masterPort: number, volumes: number): Promise<boolean> {
  try {
    const r = await fetch(`http://127.0.0.1:${masterPort}/dir/status`, { signal: AbortSignal.timeout(2000) });
    if (!r.ok) return false;
    const t = (await r.json()) as { Topology?: { DataCenters?: { Racks?: { DataNodes?: { Volumes?: number }[] }[] }[] } };
    const nodes = (t.Topology?.DataCenters ?? []).flatMap((d) => (d.Racks ?? []).flatMap((k) => k.DataNodes ?? []));
    return nodes.length > 0 && nodes.reduce((n, d) => n + (d.Volumes ?? 0), 0) >= volumes;
  } catch {
    return false;
  }
}

async function startOnce(o: { dir: string; port?: number; detached?: boolean }): Promise<SeaweedfsService> {
  const bin = await weedBinary();
  const dir = path.resolve(o.dir);
  const data = path.join(dir, 'data');
  fs.mkdirSync(data, { recursive: true });
  const { file: config, keys } = identity(dir);
  // Every port explicit, gRPC ones included: weed's default gRPC port is port+10000, which nothing reserves.
  const [s3, s3Grpc, master, masterGrpc, volume, volumeGrpc, filer, filerGrpc] = await ports(8, o.port);
  const args = [
    'server',
    `-dir=${data}`,
    '-ip=127.0.0.1',
    '-ip.bind=127.0.0.1',
    `-master.port=${master}`,
    `-master.port.grpc=${masterGrpc}`,
    // 1 GiB volumes (default 30 GiB) and a count from free disk: a small disk still gets volumes to write to.
    '-master.volumeSizeLimitMB=1024',
    '-volume.max=0',
    `-volume.port=${volume}`,
    `-volume.port.grpc=${volumeGrpc}`,
    // Default 10 s of "stop heartbeats, then stop": a test's afterAll would wait for it.
    '-volume.preStopSeconds=0',
    `-filer.port=${filer}`,
    `-filer.port.grpc=${filerGrpc}`,
    '-s3',
    `-s3.port=${s3}`,
    `-s3.port.grpc=${s3Grpc}`,
    // The Iceberg and Lance catalogs listen on fixed ports by default (8181, 9101): off, they are not used here.
    '-s3.port.iceberg=0',
    '-s3.port.lance=0',
    `-s3.config=${config}`,
  ];
  // The volumes already on disk (a restart on the same folder): S3 answers before the volume server has told the
  // master about them, and a GET of an existing object is a 500 until it has (seen in a full test run).
  const volumes = fs.readdirSync(data).filter((f) => f.endsWith('.dat')).length;
  const started = Date.now();
  const proc = spawnService({ name: 'seaweedfs', command: bin, args, dir, detached: o.detached });
  const endpoint = `http://127.0.0.1:${s3}`;
  const credentials = { accessKeyId: keys.accessKey, secretAccessKey: keys.secretKey };
  await waitReady('SeaweedFS', proc, async () => await volumesRegistered(master, volumes) && listBuckets({ endpoint, credentials }).then(() => true, () => false), 60_000);
  const readyMs = Date.now() - started;
  const env = { AWS_ACCESS_KEY_ID: keys.accessKey, AWS_SECRET_ACCESS_KEY: keys.secretKey };
  return {
    name: 'seaweedfs',
    url: endpoint,
    endpoint,
    pid: proc.pid,
    dir,
    accessKey: keys.accessKey,
    secretKey: keys.secretKey,
    env,
    readyMs,
    storageUrl: (bucket: string, prefix?: string) => `s3://${bucket}${prefix ? `/${prefix.replace(/^\/+|\/+$/g, '')}` : ''}?endpoint=${endpoint}`,
    stop: async () => {
      // weed stops its S3 gateway and volume at once on SIGTERM but its master keeps retrying peers for a long
      // while; its data is on disk by then (append-only volumes), so the wait before SIGKILL is short.
      await proc.stop(3000);
      if (o.detached) fs.rmSync(path.join(dir, 'seaweedfs.pid'), { force: true });
    },
  };
}
