/**
 * `--set` overrides (applySettings) on malformed plans: found by `npm run fuzz` (tests/fixtures/fuzz/plan-*).
 * Whatever the plan file holds, the answer is a PlanError naming the plan, the node and the field.
 */
import { describe, expect, it } from 'vitest';
import { PlanError, applySettings } from '../src/index.ts';

function planError(f: () => unknown): PlanError {
  try {
    f();
  } catch (e) {
    expect(e).toBeInstanceOf(PlanError);
    return e as PlanError;
  }
  throw new Error('no error');
}

describe('applySettings on malformed plans', () => {
  it('a plan whose nodes are not an array', () => {
    for (const nodes of [{ nodes: 1 }, 'x', null, { a: [] }]) {
      const e = planError(() => applySettings({ nodes }, ['read.path=x'], 'p.json'));
      expect(e.issues[0]!.path).toBe('nodes');
      expect(e.message).toContain('p.json');
    }
  });

  it('a node whose options are not an object, or an option path through a non-object', () => {
    const e = planError(() => applySettings({ nodes: [{ id: 'read', options: 'abc' }] }, ['read.path=x'], 'p.json'));
    expect(e.issues).toEqual([{ path: 'nodes.read.options', message: expect.stringMatching(/not an object/) }]);
    const ok = applySettings({ nodes: [{ id: 'read', options: { a: 1 } }] }, ['read.a.b=2']) as { nodes: { options: unknown }[] };
    expect(ok.nodes[0]!.options).toEqual({ a: { b: 2 } });
  });

  it('names the plan in every issue it finds, and the setting when it is malformed', () => {
    const e = planError(() => applySettings({ nodes: [{ id: 'read' }] }, ['nope.x=1'], 'p.json'));
    expect(e.message).toMatch(/^invalid pipeline plan p\.json:/);
    for (const s of ['=1', '.k=2', 'read']) {
      const bad = planError(() => applySettings({ nodes: [{ id: 'read' }] }, [s], 'p.json'));
      expect(bad.issues[0]!.path).toBe(`--set ${s}`);
      expect(bad.message).toContain('p.json');
    }
  });

  it('a plan nested too deeply to copy', () => {
    const deep = JSON.parse(`{"nodes":[{"id":"read","options":{"a":${'['.repeat(100_000)}${']'.repeat(100_000)}}}]}`);
    const e = planError(() => applySettings(deep, ['read.path=x'], 'p.json'));
    expect(e.issues[0]!.path).toBe('(plan)');
  });
});
