/** The built-in node types, one file each, named as in plans (PDAL-style: kind.name). */
import { NodeRegistry } from '../registry.ts';
import { datasetReader } from './readers.dataset.ts';
import { lasReader } from './readers.las.ts';
import { normalsFilter } from './filters.normals.ts';
import { outliersFilter } from './filters.outliers.ts';
import { voxelFilter } from './filters.voxel.ts';
import { objectsFilter } from './filters.objects.ts';
import { groundFilterNode } from './filters.ground.ts';
import { hagFilter } from './filters.hag.ts';
import { attributesWriter } from './writers.attributes.ts';
import { lasWriter } from './writers.las.ts';
import { m3c2Filter } from './filters.m3c2.ts';
import { c2cFilter } from './filters.c2c.ts';
import { changeRegionsFilter } from './filters.changeregions.ts';
import { rastersWriter } from './writers.rasters.ts';

/** A registry with every built-in node type. */
export function builtinRegistry(): NodeRegistry {
  const r = new NodeRegistry();
  for (const d of [lasReader, lasWriter, outliersFilter, normalsFilter, voxelFilter]) r.register(d as never);
  for (const d of [datasetReader, attributesWriter]) r.register(d as never);
  r.register(objectsFilter as never);
  for (const d of [groundFilterNode, hagFilter]) r.register(d as never);
  for (const d of [m3c2Filter, c2cFilter, changeRegionsFilter]) r.register(d as never);
  r.register(rastersWriter as never);
  return r;
}

export { lasReader, lasWriter, outliersFilter, normalsFilter, voxelFilter, datasetReader, attributesWriter };
export { datasetSelectionOf, planDatasetRead, type DatasetSelection, type SelectedNode } from './dataset-selection.ts';
