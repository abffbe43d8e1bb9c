/**
 * What the node contract tells a server without running a plan: which options name files (marked in the
 * options schema), how many points a reader will read (its estimate, or its stream when opened), and which
 * nodes use a store and what rights on its datasets they need.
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

describe('store use', () => {
  it('bindStore sets every store option to the given store and lists the rights: views in node order, then edits of what is viewed', () => {
    const r = builtinRegistry();
    const plan = {
      nodes: [
        { id: 'a', type: 'readers.dataset', options: { store: '/elsewhere', dataset: 'one' } },
        { id: 'b', type: 'readers.dataset', options: { dataset: 'two' } },
        { id: 'c', type: 'filters.outliers' },
        { id: 'w', type: 'writers.attributes', options: { store: '/elsewhere', layer: 'x' } },
        { id: 'u', type: 'no.such', options: { store: '/elsewhere' } },
      ],
    };
    expect(r.bindStore(plan, '/mine')).toEqual([
      { dataset: 'one', level: 'view' }, { dataset: 'two', level: 'view' },
      { dataset: 'one', level: 'edit' }, { dataset: 'two', level: 'edit' },
    ]);
    expect(plan.nodes.map((n) => (n as { options?: { store?: string } }).options?.store)).toEqual(['/mine', '/mine', undefined, '/mine', '/elsewhere']);
    // Reading alone needs view rights only; a plan without nodes needs nothing.
    expect(r.bindStore({ nodes: [plan.nodes[0]] }, '/mine')).toEqual([{ dataset: 'one', level: 'view' }]);
    expect(r.bindStore({}, '/mine')).toEqual([]);
  });

  it('a layer writer edits the dataset its input derives from: traced back through the connections and derivesFrom', () => {
    const r = builtinRegistry();
    const plan = {
      nodes: [
        { id: 'before', type: 'readers.dataset', options: { dataset: 'one' } }, { id: 'after', type: 'readers.dataset', options: { dataset: 'two' } },
        { id: 'm3c2', type: 'filters.m3c2' }, { id: 'regions', type: 'filters.changeregions' }, { id: 'write', type: 'writers.attributes', options: { layer: 'change' } },
      ],
      connections: [{ from: 'before', to: 'm3c2.before' }, { from: 'after', to: 'm3c2.after' }, { from: 'm3c2', to: 'regions' }, { from: 'regions.out', to: 'write.in' }],
    };
    expect(r.bindStore(plan, '/mine')).toEqual([{ dataset: 'one', level: 'view' }, { dataset: 'two', level: 'view' }, { dataset: 'one', level: 'edit' }]);
    // Epochs swapped: the layer goes to the other dataset.
    const swapped = { ...plan, connections: [{ from: 'after', to: 'm3c2.before' }, { from: 'before', to: 'm3c2.after' }, ...plan.connections.slice(2)] };
    expect(r.bindStore(swapped, '/mine').filter((x) => x.level === 'edit')).toEqual([{ dataset: 'two', level: 'edit' }]);
    // A writer whose input is not connected: every dataset read, as before.
    expect(r.bindStore({ ...plan, connections: plan.connections.slice(0, 3) }, '/mine').filter((x) => x.level === 'edit').map((x) => x.dataset)).toEqual(['one', 'two']);
    expect(() => new NodeRegistry().register(defineNode({
      type: 'filters.bad', kind: 'filter', description: 'test', options: z.object({}), inputs: { a: 'points', b: 'points' }, outputs: { out: 'points' },
      derivesFrom: 'c', requires: [], produces: [], create: () => ({ open: () => ({}), run: async () => {} }),
    }))).toThrow(/derivesFrom "c" is not one of its inputs/);
  });

  it('a node type declares its store option and the option naming its dataset', () => {
    const r = new NodeRegistry().register(defineNode({
      type: 'writers.mark', kind: 'writer', description: 'test', options: z.object({ root: z.string().optional(), target: z.string() }),
      inputs: { in: 'points' }, outputs: {}, requires: [], produces: [],
      store: { option: 'root', access: 'edit', datasetOption: 'target' },
      create: () => ({ open: () => ({}), run: async () => {} }),
    }));
    const plan = { nodes: [{ type: 'writers.mark', options: { target: 'three' } }] };
    expect(r.bindStore(plan, '/mine')).toEqual([{ dataset: 'three', level: 'edit' }]);
    expect(plan.nodes[0].options).toEqual({ target: 'three', root: '/mine' });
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
