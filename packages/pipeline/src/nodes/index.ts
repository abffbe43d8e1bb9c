import { NodeRegistry } from '../registry.ts';
import { lasReader, lasWriter } from './las.ts';
import { outliersFilter } from './outliers.ts';
import { normalsFilter, voxelFilter } from './features.ts';
import { attributesWriter, datasetReader } from './dataset.ts';

/** A registry with every built-in node type. */
export function builtinRegistry(): NodeRegistry {
  const r = new NodeRegistry();
  for (const d of [lasReader, lasWriter, outliersFilter, normalsFilter, voxelFilter]) r.register(d as never);
  for (const d of [datasetReader, attributesWriter]) r.register(d as never);
  return r;
}

export { lasReader, lasWriter, outliersFilter, normalsFilter, voxelFilter };
export { datasetReader, attributesWriter, datasetSelectionOf, planDatasetRead, type DatasetSelection, type SelectedNode } from './dataset.ts';
