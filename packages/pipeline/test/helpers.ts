/** Small node types for engine tests: a synthetic source, a slow pass-through, a collecting sink. */
import { z } from 'zod';
import { NodeRegistry, builtinRegistry, defineNode, type PointPackage, type StreamInfo } from '../src/index.ts';

export const sleep = (ms: number) => new Promise((r) => setTimeout(r, ms));

export function syntheticInfo(n: number): StreamInfo {
  return {
    pointCount: n, scale: [0.01, 0.01, 0.01], offset: [0, 0, 0], min: [0, 0, 0], max: [100, 100, 10],
    dimensions: [{ name: 'classification', type: 'u8' }, { name: 'intensity', type: 'u16' }],
    pointFormat: 1, crs: { source: 'none' }, source: { kind: 'derived', from: 'test.source' },
  };
}

/** Live counters the tests inspect while a run goes on. */
export const probes = new Map<string, { emitted: number; consumed: number; maxAhead: number; aborted: boolean; committed: boolean }>();
const probe = (name: string) => {
  let p = probes.get(name);
  if (!p) { p = { emitted: 0, consumed: 0, maxAhead: 0, aborted: false, committed: false }; probes.set(name, p); }
  return p;
};

const source = defineNode({
  type: 'test.source', kind: 'reader', description: 'N synthetic points', inputs: {}, outputs: { out: 'points' }, requires: [], produces: [],
  options: z.object({ points: z.number().int().min(0).default(1000), probe: z.string().default('p'), delayMs: z.number().default(0) }).strict(),
  create(o) {
    return {
      open: () => ({ out: syntheticInfo(o.points) }),
      async run(io) {
        const p = probe(o.probe);
        let seq = 0;
        for (let s = 0; s < o.points; s += io.maxPackagePoints) {
          const c = Math.min(io.maxPackagePoints, o.points - s);
          const pkg: PointPackage = { seq: seq++, start: s, count: c, X: new Int32Array(c), Y: new Int32Array(c), Z: new Int32Array(c), attributes: { classification: new Uint8Array(c), intensity: new Uint16Array(c) } };
          for (let i = 0; i < c; i++) { pkg.X[i] = s + i; (pkg.attributes.intensity as Uint16Array)[i] = (s + i) & 0xffff; }
          if (o.delayMs) await sleep(o.delayMs);
          await io.emit(pkg);
          p.emitted++;
          p.maxAhead = Math.max(p.maxAhead, p.emitted - p.consumed);
        }
      },
    };
  },
});

const slow = defineNode({
  type: 'test.slow', kind: 'filter', description: 'pass-through that waits per package', inputs: { in: 'points' }, outputs: { out: 'points' }, requires: ['intensity'], produces: [],
  options: z.object({ delayMs: z.number().default(5) }).strict(),
  create(o) {
    return {
      open: (i) => ({ out: i.in }),
      async run(io) {
        for await (const pkg of io.input()) {
          await sleep(o.delayMs);
          await io.emit(pkg);
        }
      },
    };
  },
});

const burn = defineNode({
  type: 'test.burn', kind: 'filter', description: 'runs a CPU task of ms per package on kernel workers', inputs: { in: 'points' }, outputs: { out: 'points' }, requires: [], produces: [],
  options: z.object({ ms: z.number().default(10) }).strict(),
  create(o) {
    return {
      open: (i) => ({ out: i.in }),
      async run(io) {
        const inflight: Promise<unknown>[] = [];
        const order: PointPackage[] = [];
        for await (const pkg of io.input()) {
          order.push(pkg);
          inflight.push(io.kernels.run({ op: 'burn', args: { ms: o.ms } }));
          if (inflight.length >= io.kernels.maxWorkers * 2) { await inflight.shift(); await io.emit(order.shift()!); }
        }
        while (inflight.length) { await inflight.shift(); await io.emit(order.shift()!); }
      },
    };
  },
});

const sink = defineNode({
  type: 'test.sink', kind: 'writer', description: 'counts points; can wait per package', inputs: { in: 'points' }, outputs: {}, requires: [], produces: [],
  options: z.object({ delayMs: z.number().default(0), probe: z.string().default('p'), failAt: z.number().int().optional() }).strict(),
  create(o) {
    return {
      open: () => ({}),
      async run(io) {
        const p = probe(o.probe);
        let points = 0, sum = 0;
        for await (const pkg of io.input()) {
          if (o.delayMs) await sleep(o.delayMs);
          p.consumed++;
          if (o.failAt !== undefined && p.consumed >= o.failAt) throw new Error(`sink failed on purpose at package ${p.consumed}`);
          points += pkg.count;
          for (let i = 0; i < pkg.count; i++) sum += pkg.X[i];
        }
        io.result({ points, sum });
      },
      async commit() { probe(o.probe).committed = true; },
      async abort() { probe(o.probe).aborted = true; },
    };
  },
});

export function testRegistry(): NodeRegistry {
  const r = builtinRegistry();
  for (const d of [source, slow, burn, sink]) r.register(d as never);
  return r;
}

export function linePlan(nodes: { id: string; type: string; options?: Record<string, unknown> }[], settings: Record<string, unknown> = {}) {
  return {
    settings,
    nodes: nodes.map((n) => ({ options: {}, ...n })),
    connections: nodes.slice(1).map((n, i) => ({ from: nodes[i].id, to: n.id })),
  };
}
