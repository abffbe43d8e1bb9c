import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { fileURLToPath, pathToFileURL } from 'node:url';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { bundleForNode } from '../src/build.mjs';
import { bundleIsFresh, bundleOf, inputsFileOf } from '../src/fresh.mjs';
import { WorkerPool } from '../src/pool.ts';

// A fixture laid out like the repository: a worker package whose thread imports another package (as the
// pipeline's kernel worker imports @vantage/laz-encode), bundled the way scripts/build.mjs bundles.
const workersPackage = path.resolve(path.dirname(fileURLToPath(import.meta.url)), '..');
let root: string;
let source: URL;
let encoder: string;

type Task = { op: 'version' } | { op: 'exit'; code: number } | { op: 'throw'; message: string };
type Reply = { version: string; frame: string };

/** An import line of a fixture source (spelled so that scripts/check-deps.mjs does not take it for one of this file). */
const importLine = (names: string, spec: string): string => `import { ${names} } from ${JSON.stringify(spec)};`;

function write(file: string, text: string): void {
  fs.mkdirSync(path.dirname(file), { recursive: true });
  fs.writeFileSync(file, text);
}

beforeAll(() => {
  root = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-workers-'));
  encoder = path.join(root, 'packages/fx-enc/src/index.ts');
  write(path.join(root, 'packages/fx-enc/package.json'), JSON.stringify({ name: '@fx/enc', type: 'module', exports: './src/index.ts' }));
  write(encoder, "export const version = (): string => 'v1';\n");
  const worker = path.join(root, 'packages/fx-worker/src/worker.ts');
  write(path.join(root, 'packages/fx-worker/package.json'), JSON.stringify({ name: '@fx/worker', type: 'module' }));
  write(worker, [
    importLine('serveTasks', '@vantage/workers'),
    importLine('version', '@fx/enc'),
    "type Task = { op: 'version' } | { op: 'exit'; code: number } | { op: 'throw'; message: string };",
    'serveTasks((t: Task) => {',
    "  if (t.op === 'exit') process.exit(t.code);",
    "  if (t.op === 'throw') throw new Error(t.message);",
    // Where the running code comes from: the bundle, or the TypeScript source.
    "  return { version: version(), frame: new Error().stack!.split('\\n')[1] };",
    '});',
    '',
  ].join('\n'));
  fs.mkdirSync(path.join(root, 'node_modules/@fx'), { recursive: true });
  fs.mkdirSync(path.join(root, 'node_modules/@vantage'), { recursive: true });
  fs.symlinkSync(path.join(root, 'packages/fx-enc'), path.join(root, 'node_modules/@fx/enc'));
  fs.symlinkSync(workersPackage, path.join(root, 'node_modules/@vantage/workers'));
  source = pathToFileURL(worker);
});

afterAll(() => {
  fs.rmSync(root, { recursive: true, force: true });
});

const build = () => bundleForNode(root, { worker: fileURLToPath(source) }, 'packages/fx-worker/dist');

async function runOnce(task: Task): Promise<{ fromBundle: boolean; reply: Reply }> {
  const pool = new WorkerPool<Task, Reply>({ source, size: 1, name: 'fx' });
  try {
    return { fromBundle: pool.fromBundle, reply: await pool.run(task) };
  } finally {
    await pool.close();
  }
}

describe('worker bundles and their freshness', () => {
  it('runs the bundle while it is fresh, the edited source as soon as a file the bundle was made from changes, and the bundle again once rebuilt', async () => {
    expect(bundleIsFresh(bundleOf(source))).toBe(false); // not built yet
    await build();
    const inputs = JSON.parse(fs.readFileSync(inputsFileOf(bundleOf(source)), 'utf8')).inputs as string[];
    // The other package is watched because the worker imports it, not because a list names it.
    expect(inputs.map((f) => path.resolve(path.dirname(bundleOf(source)), f))).toContain(encoder);

    let r = await runOnce({ op: 'version' });
    expect(r).toMatchObject({ fromBundle: true, reply: { version: 'v1' } });
    expect(r.reply.frame).toContain('dist/worker.mjs');

    write(encoder, "export const version = (): string => 'v2';\n");
    expect(bundleIsFresh(bundleOf(source))).toBe(false);
    r = await runOnce({ op: 'version' });
    expect(r).toMatchObject({ fromBundle: false, reply: { version: 'v2' } });
    expect(r.reply.frame).toContain('src/worker.ts');

    await build();
    r = await runOnce({ op: 'version' });
    expect(r).toMatchObject({ fromBundle: true, reply: { version: 'v2' } });
    expect(r.reply.frame).toContain('dist/worker.mjs');

    // An input that went away (a renamed file) makes the bundle stale too.
    fs.renameSync(encoder, `${encoder}.moved`);
    try {
      expect(bundleIsFresh(bundleOf(source))).toBe(false);
    } finally {
      fs.renameSync(`${encoder}.moved`, encoder);
    }
  });

  it('fails the task of a worker that dies and replaces the worker; errors keep their message; closing rejects what is left', async () => {
    const pool = new WorkerPool<Task, Reply>({ source, size: 1, name: 'fx' });
    try {
      await expect(pool.run({ op: 'exit', code: 3 })).rejects.toThrow('fx worker exited with code 3');
      await expect(pool.run({ op: 'throw', message: 'bad field "x" in a.las' })).rejects.toThrow('bad field "x" in a.las');
      expect((await pool.run({ op: 'version' })).version).toMatch(/^v/);
      const left = [pool.run({ op: 'version' }), pool.run({ op: 'version' })].map((p) => p.then(() => 'resolved', (e: Error) => e.message));
      await pool.close();
      expect(await Promise.all(left)).toEqual(['fx pool closed', 'fx pool closed']);
      await expect(pool.run({ op: 'version' })).rejects.toThrow('fx pool is closed');
    } finally {
      await pool.close();
    }
  });
});
