/**
 * Cluster mode: the datasets a plan bound to a store reads or writes, made local (`store.materialize`: the
 * version's objects copied into the host's folder), so that readers.dataset, writers.attributes,
 * writers.rasters and the processes' point estimates find their files on this host. Used by the server's job
 * manager (its `prepare` hook) and by `vantage run --db`.
 */
import type { Store } from '@vantage/store';
import type { NodeRegistry } from './registry.ts';

/** `plan`: raw, or as the engine validated it (`.plan`); the datasets are those `bindStore` names (the plan is not changed). */
export async function materializePlan(store: Store, registry: NodeRegistry, storeDir: string, plan: unknown): Promise<void> {
  const raw = structuredClone((plan as { order?: unknown }).order ? (plan as { plan: unknown }).plan : plan);
  const ids = new Set(registry.bindStore(raw, storeDir).map((r) => r.dataset));
  for (const id of ids) if (store.hasDataset(id)) await store.materialize(id);
}
