/**
 * The cluster settings every command shares: a flag wins over its variable, bad values are errors naming the
 * flag, its variable and the problem (never a password), and `vantage serve` refuses them before it starts.
 */
import { spawnSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { describe, expect, it } from 'vitest';
import { clusterEnv, clusterSettings, describeClusterSettings, isClusterMode, redactUrl } from '../src/config.ts';
import { REPO_ROOT } from '../src/local.ts';

const PG = 'postgres://vantage:s3cret@127.0.0.1:5432/vantage';

describe('clusterSettings', () => {
  it('takes each flag, else its variable; nothing set is the embedded default', async () => {
    expect(await clusterSettings({}, { env: {} })).toEqual({});
    expect(isClusterMode(await clusterSettings({}, { env: {} }))).toBe(false);
    const env = { VANTAGE_DB: PG, VANTAGE_REDIS: 'redis://10.0.0.2:6379', VANTAGE_STORAGE: 's3://tiles?endpoint=http://10.0.0.3:8333' };
    const s = await clusterSettings({ redis: 'redis://127.0.0.1:6380' }, { env });
    expect(s).toEqual({ db: PG, redis: 'redis://127.0.0.1:6380', storage: 's3://tiles?endpoint=http://10.0.0.3:8333' });
    expect(isClusterMode(s)).toBe(true);
    expect(clusterEnv(s)).toEqual({ VANTAGE_DB: PG, VANTAGE_REDIS: 'redis://127.0.0.1:6380', VANTAGE_STORAGE: 's3://tiles?endpoint=http://10.0.0.3:8333' });
    expect(describeClusterSettings(s)).not.toContain('s3cret');
  });

  it('names the flag, its variable and the problem, without the password', async () => {
    await expect(clusterSettings({ db: 'mysql://u:s3cret@h/db' }, { env: {} })).rejects.toThrow(/^--db \(or VANTAGE_DB\): "mysql:\/\/u:\*\*\*@h\/db" is not a postgres:\/\/ URL/);
    await expect(clusterSettings({ db: 'postgres://u:s3cret@127.0.0.1:5432' }, { env: {} })).rejects.toThrow(/names no database/);
    await expect(clusterSettings({}, { env: { VANTAGE_REDIS: 'http://127.0.0.1:6379' } })).rejects.toThrow(/^--redis \(or VANTAGE_REDIS\): .* is not a redis:\/\/ URL/);
    await expect(clusterSettings({ storage: 's3://' }, { env: {} })).rejects.toThrow(/^--storage \(or VANTAGE_STORAGE\): /);
    await expect(clusterSettings({ db: ' ' }, { env: {} })).rejects.toThrow(/^--db \(or VANTAGE_DB\): empty/);
    await expect(clusterSettings({}, { env: {}, need: ['redis'] })).rejects.toThrow(/^--redis \(or VANTAGE_REDIS\) is required/);
    for (const bad of ['mysql://u:s3cret@h/db', 'postgres://u:s3cret@127.0.0.1:5432']) {
      const e = await clusterSettings({ db: bad }, { env: {} }).catch((x: Error) => x);
      expect(String(e)).not.toContain('s3cret');
    }
    expect(redactUrl('redis://:pw@h:1')).toBe('redis://:***@h:1');
  });

  it('vantage serve refuses a bad --db with that message, and --workers > 1 in cluster mode', () => {
    const dir = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-config-'));
    try {
      const cli = path.join(REPO_ROOT, 'apps/cli/bin/vantage.js');
      const bad = spawnSync(process.execPath, [cli, 'serve', '--store', dir, '--port', '0', '--db', 'sqlite:///x'], { encoding: 'utf8', timeout: 60_000 });
      expect(bad.status).toBe(1);
      expect(bad.stderr.trim()).toBe('vantage: --db (or VANTAGE_DB): "sqlite:///x" is not a postgres:// URL (without it, the store folder\'s sqlite files are used)');
      const many = spawnSync(process.execPath, [cli, 'serve', '--store', dir, '--port', '0', '--workers', '2'], { encoding: 'utf8', timeout: 60_000, env: { ...process.env, VANTAGE_REDIS: 'redis://127.0.0.1:1' } });
      expect(many.status).toBe(1);
      expect(many.stderr).toMatch(/--workers 2: in cluster mode a server is one process; run more replicas/);
      // Nothing was made in the folder.
      expect(fs.readdirSync(dir)).toEqual([]);
    } finally {
      fs.rmSync(dir, { recursive: true, force: true });
    }
  });
});
