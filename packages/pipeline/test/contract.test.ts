/**
 * What the node contract tells a server without running a plan: which options name files (marked in the
 * options schema), and how many points a reader will read (its estimate, or its stream when opened).
 */
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { afterAll, describe, expect, it } from 'vitest';
import { z } from 'zod';
import { readHeader } from '@vantage/las';
import { NodeRegistry, builtinRegistry, defineNode, fileOption, fileOptionsOf, optionsJsonSchema } from '../src/index.ts';
import { sharedData } from '../../../tests/data.ts';
import { syntheticInfo, testRegistry } from './helpers.ts';

const AUTZEN = sharedData('pdal/autzen_trim.las');
const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-contract-'));
afterAll(() => fs.rmSync(tmp, { recursive: true, force: true }));

describe('file options', () => {
  it('the built-in node types mark the options that name files, and only those', () => {
    const r = builtinRegistry();
    const marked = Object.fromEntries(r.types().map((t) => [t, r.fileOptions(t)]).filter(([, f]) => Object.keys(f).length));
    expect(marked).toEqual({ 'readers.las': { path: 'input' }, 'writers.las': { path: 'output' } });
    expect(r.fileOptions('no.such')).toEqual({});
  });

  it('a mark survives optional and default, whatever the option is called; the JSON Schema does not show it', () => {
    const schema = z.object({
      source: fileOption('input', z.string().describe('a file')),
      target: fileOption('output', z.string()).optional(),
      log: fileOption('output', z.string()).default('run.log'),
      path: z.string().describe('not a file: a name is not a mark'),
    }).strict();
    expect(fileOptionsOf(schema)).toEqual({ source: 'input', target: 'output', log: 'output' });
    expect(JSON.stringify(optionsJsonSchema(schema))).toBe(JSON.stringify(optionsJsonSchema(z.object({
      source: z.string().describe('a file'), target: z.string().optional(), log: z.string().default('run.log'),
      path: z.string().describe('not a file: a name is not a mark'),
    }).strict())));
  });
});

describe('estimatePoints', () => {
  it('readers.las reads the count from the header without being created', async () => {
    const r = builtinRegistry();
    expect(r.get('readers.las')!.estimatePoints).toBeTypeOf('function');
    expect(await r.estimatePoints('readers.las', { path: AUTZEN })).toBe((await readHeader(AUTZEN)).pointCount);
  });

  it('a reader without an estimate is opened (and aborted), and its streams counted', async () => {
    const aborted: string[] = [];
    const r = new NodeRegistry().register(defineNode({
      type: 'readers.two', kind: 'reader', description: 'two streams', inputs: {}, outputs: { a: 'points', b: 'points' }, requires: [], produces: [],
      options: z.object({ n: z.number().int() }).strict(),
      create: (o, ctx) => ({
        open: () => ({ a: syntheticInfo(o.n), b: syntheticInfo(2 * o.n) }),
        run: async () => undefined,
        abort: async () => { aborted.push(ctx.nodeId); },
      }),
    }) as never);
    expect(await r.estimatePoints('readers.two', { n: 100 }, 'read')).toBe(300);
    expect(aborted).toEqual(['read']);
    expect(await testRegistry().estimatePoints('test.source', { points: 1234 })).toBe(1234);
  });

  it('what cannot be answered counts 0: not a reader, unknown type, bad options, a file that does not open', async () => {
    const r = builtinRegistry();
    expect(await r.estimatePoints('filters.outliers', {})).toBe(0);
    expect(await r.estimatePoints('no.such', {})).toBe(0);
    expect(await r.estimatePoints('readers.las', { path: 3 })).toBe(0);
    expect(await r.estimatePoints('readers.las', { path: path.join(tmp, 'missing.las') })).toBe(0);
    expect(await r.estimatePoints('readers.dataset', { store: path.join(tmp, 'no-store'), dataset: 'x' })).toBe(0);
  });
});
