import { afterAll, describe, expect, it } from 'vitest';
import { BoundedQueue, Engine, PlanError, RunStoppedError, applySettings, validatePlan } from '../src/index.ts';
import { linePlan, probes, sleep, testRegistry } from './helpers.ts';

const registry = testRegistry();
const engine = new Engine({ registry, threads: 2 });
afterAll(() => engine.close());

function planIssues(raw: unknown): { path: string; message: string }[] {
  try {
    validatePlan(raw, registry);
  } catch (e) {
    expect(e).toBeInstanceOf(PlanError);
    return (e as PlanError).issues;
  }
  throw new Error('plan was accepted');
}

describe('plan validation', () => {
  it('names the node and field of each problem', () => {
    const issues = planIssues({
      nodes: [
        { id: 'read', type: 'readers.las', options: {} },
        { id: 'sor', type: 'filters.outliers', options: { k: 'eight', method: 'fancy' } },
        { id: 'w', type: 'writers.nope' },
      ],
      connections: [{ from: 'read', to: 'sor' }, { from: 'sor', to: 'w' }],
    });
    const paths = issues.map((i) => i.path);
    expect(paths).toContain('nodes.read.options.path');
    expect(paths).toContain('nodes.sor.options.k');
    expect(paths).toContain('nodes.sor.options.method');
    expect(paths).toContain('nodes.w.type');
    expect(issues.find((i) => i.path === 'nodes.w.type')!.message).toMatch(/unknown node type "writers.nope".*readers.las/);
    // No follow-on noise: the invalid options do not make the connections look broken.
    expect(issues.some((i) => /not connected/.test(i.message) && i.path === 'nodes.sor')).toBe(false);
  });

  it('rejects bad structure, unknown fields, ports, duplicates, cycles and unconnected inputs', () => {
    expect(planIssues({ nodes: [] })[0].message).toMatch(/at least one node/);
    expect(planIssues({ nodes: [{ id: '1x', type: 'test.source' }] })[0].path).toBe('nodes[0].id');
    expect(planIssues({ nodes: [{ id: 'a', type: 'test.source', opts: {} }] })[0].message).toMatch(/opts/);
    expect(planIssues({ nodes: [{ id: 'a', type: 'test.source', options: { points: 1, bogus: 2 } }] })[0].path).toBe('nodes.a.options');
    const dup = planIssues({ nodes: [{ id: 'a', type: 'test.source' }, { id: 'a', type: 'test.source' }] });
    expect(dup[0].message).toMatch(/duplicate node id "a"/);
    const ports = planIssues({ nodes: [{ id: 'a', type: 'test.source' }, { id: 'b', type: 'test.sink' }], connections: [{ from: 'a.nope', to: 'b' }] });
    expect(ports.find((i) => i.path === 'connections[0].from')!.message).toMatch(/has outputs out/);
    const missing = planIssues({ nodes: [{ id: 'a', type: 'test.source' }], connections: [{ from: 'a', to: 'ghost' }] });
    expect(missing[0]).toEqual({ path: 'connections[0].to', message: 'no node "ghost"' });
    const unconnected = planIssues({ nodes: [{ id: 'b', type: 'test.sink' }] });
    expect(unconnected[0]).toMatchObject({ path: 'nodes.b', message: expect.stringMatching(/input "in".*not connected/) });
    const cycle = planIssues({
      nodes: [{ id: 'a', type: 'test.slow' }, { id: 'b', type: 'test.slow' }],
      connections: [{ from: 'a', to: 'b' }, { from: 'b', to: 'a' }],
    });
    expect(cycle[0].message).toMatch(/cycle through a, b/);
    const twice = planIssues({
      nodes: [{ id: 'a', type: 'test.source' }, { id: 'c', type: 'test.source' }, { id: 'b', type: 'test.sink' }],
      connections: [{ from: 'a', to: 'b' }, { from: 'c', to: 'b' }],
    });
    expect(twice[0].message).toMatch(/already connected/);
  });

  it('applies --set style settings with JSON values', () => {
    const raw = { nodes: [{ id: 'read', type: 'readers.las' }, { id: 'o', type: 'filters.outliers', options: {} }] };
    const p = applySettings(raw, ['read.path=in.laz', 'o.k=12', 'o.origin=[1,2,3]', 'o.distances=true']) as typeof raw & { nodes: { options: Record<string, unknown> }[] };
    expect(p.nodes[0].options).toEqual({ path: 'in.laz' });
    expect(p.nodes[1].options).toEqual({ k: 12, origin: [1, 2, 3], distances: true });
    expect(raw.nodes[0]).not.toHaveProperty('options'); // the input is not modified
    expect(() => applySettings(raw, ['nobody.x=1'])).toThrow(/no node "nobody"/);
    expect(() => applySettings(raw, ['read'])).toThrow(/node.option=value/);
  });

  it('checks required attributes against the actual input stream', async () => {
    const run = engine.start(linePlan([
      { id: 'src', type: 'test.source', options: { points: 10 } },
      { id: 'vox', type: 'filters.voxel' },
      { id: 'slow', type: 'test.slow' },
      { id: 'out', type: 'test.sink' },
    ]));
    await expect(run.done).rejects.toThrow(/node slow \(test.slow\) needs attribute intensity on input "in", which carries X, Y, Z, voxelCount/);
  });
});

describe('execution', () => {
  it('streams every point through in order and reports per-node statistics', async () => {
    const run = engine.start(linePlan([
      { id: 'src', type: 'test.source', options: { points: 100_000, probe: 'order' } },
      { id: 'slow', type: 'test.slow', options: { delayMs: 0 } },
      { id: 'out', type: 'test.sink', options: { probe: 'order' } },
    ], { maxPackagePoints: 7000 }));
    const s = await run.done;
    expect(s.state).toBe('succeeded');
    expect(s.results.out).toEqual({ points: 100_000, sum: (100_000 * 99_999) / 2 });
    const src = s.nodes.find((n) => n.id === 'src')!;
    expect(src.packagesOut).toBe(Math.ceil(100_000 / 7000));
    expect(s.nodes.every((n) => n.done && n.fraction === 1)).toBe(true);
    expect(probes.get('order')!.committed).toBe(true);
  });

  it('backpressure: a slow consumer bounds how far a fast producer gets ahead', async () => {
    const run = engine.start(linePlan([
      { id: 'src', type: 'test.source', options: { points: 40 * 100, probe: 'bp' } },
      { id: 'out', type: 'test.sink', options: { delayMs: 4, probe: 'bp' } },
    ], { maxPackagePoints: 100, queueCapacity: 3 }));
    const s = await run.done;
    const p = probes.get('bp')!;
    expect(p.consumed).toBe(40);
    // At most: the queue's 3 + the one the consumer holds + the one being pushed.
    expect(p.maxAhead).toBeLessThanOrEqual(5);
    const out = s.nodes.find((n) => n.id === 'out')!;
    expect(out.queue.highWater).toBe(3);
    expect(s.nodes.find((n) => n.id === 'src')!.blockedMs).toBeGreaterThan(50);
  });

  it('pause holds every node, resume continues, the result is complete', async () => {
    const run = engine.start(linePlan([
      { id: 'src', type: 'test.source', options: { points: 60 * 100, probe: 'pause', delayMs: 2 } },
      { id: 'out', type: 'test.sink', options: { probe: 'pause' } },
    ], { maxPackagePoints: 100 }));
    await sleep(40);
    run.pause();
    expect(run.state).toBe('paused');
    await sleep(30);
    const held = probes.get('pause')!.consumed;
    await sleep(120);
    expect(probes.get('pause')!.consumed).toBeLessThanOrEqual(held + 1);
    expect(run.progress().state).toBe('paused');
    run.resume();
    const s = await run.done;
    expect(s.results.out.points).toBe(6000);
  });

  it('stop interrupts a run, aborts the writers and never commits', async () => {
    const run = engine.start(linePlan([
      { id: 'src', type: 'test.source', options: { points: 1000 * 100, probe: 'stop', delayMs: 1 } },
      { id: 'out', type: 'test.sink', options: { probe: 'stop' } },
    ], { maxPackagePoints: 100 }));
    await sleep(50);
    run.stop();
    await expect(run.done).rejects.toBeInstanceOf(RunStoppedError);
    expect(run.state).toBe('stopped');
    expect(probes.get('stop')!.aborted).toBe(true);
    expect(probes.get('stop')!.committed).toBe(false);
    expect(probes.get('stop')!.consumed).toBeLessThan(1000);
  });

  it('a failing node fails the run with its id, and the others are aborted', async () => {
    const run = engine.start(linePlan([
      { id: 'src', type: 'test.source', options: { points: 100 * 100, probe: 'fail' } },
      { id: 'mid', type: 'test.slow', options: { delayMs: 0 } },
      { id: 'out', type: 'test.sink', options: { probe: 'fail', failAt: 10 } },
    ], { maxPackagePoints: 100 }));
    await expect(run.done).rejects.toThrow(/node out \(test.sink\): sink failed on purpose at package 10/);
    expect(run.state).toBe('failed');
    expect(probes.get('fail')!.aborted).toBe(true);
  });

  it('runs several plans at once', async () => {
    const runs = [1, 2, 3].map((i) => engine.start(linePlan([
      { id: 'src', type: 'test.source', options: { points: 20_000 * i, probe: `multi${i}` } },
      { id: 'out', type: 'test.sink', options: { probe: `multi${i}`, delayMs: 1 } },
    ], { maxPackagePoints: 1000 })));
    const all = await Promise.all(runs.map((r) => r.done));
    expect(all.map((s) => s.results.out.points)).toEqual([20_000, 40_000, 60_000]);
  });

  it('gives more kernel workers to the bottleneck node', async () => {
    const e = new Engine({ registry, threads: 4, rebalanceMs: 20 });
    const plan = (n: number) => linePlan([
      { id: 'src', type: 'test.source', options: { points: n * 10, probe: 'rm' } },
      { id: 'light', type: 'test.burn', options: { ms: 2 } },
      { id: 'heavy', type: 'test.burn', options: { ms: 30 } },
      { id: 'out', type: 'test.sink', options: { probe: 'rm' } },
    ], { maxPackagePoints: 10, queueCapacity: 8 });
    try {
      await e.start(plan(8)).done; // start the worker threads
      const run = e.start(plan(80));
      let both = 0, heavyAhead = 0, maxHeavy = 0;
      const t = setInterval(() => {
        const a = e.resources.assignments();
        const l = a.find((x) => x.name.endsWith('/light')), h = a.find((x) => x.name.endsWith('/heavy'));
        if (!l || !h || !(l.queued + l.inflight) || !(h.queued + h.inflight)) return;
        both++;
        if (h.workers > l.workers) heavyAhead++;
        maxHeavy = Math.max(maxHeavy, h.workers);
      }, 10);
      await run.done;
      clearInterval(t);
      expect(both).toBeGreaterThan(10);
      expect(maxHeavy).toBeGreaterThanOrEqual(3);
      expect(heavyAhead / both).toBeGreaterThan(0.6);
    } finally {
      await e.close();
    }
  });
});

describe('BoundedQueue', () => {
  it('blocks producers when full and wakes them in order', async () => {
    const q = new BoundedQueue<number>(2);
    await q.push(1);
    await q.push(2);
    let third = false;
    const p = q.push(3).then(() => { third = true; });
    await sleep(5);
    expect(third).toBe(false);
    expect(await q.pop()).toBe(1);
    await p;
    expect(third).toBe(true);
    q.close();
    expect([await q.pop(), await q.pop(), await q.pop()]).toEqual([2, 3, undefined]);
  });
});
