export {
  loadKernel,
  LodKernel,
  KnnKernel,
  SorStatistics,
  KNN_MAX_K,
  type KernelMap,
  type LodExports,
  type KnnExports,
  type KnnMeanResult,
  type KnnSearchResult,
  type NormalsResult,
  type EigenScalesResult,
  type VoxelGridResult,
  type Vec3Tuple,
} from './kernels.ts';
export {
  compileKernel,
  instantiateKernel,
  defaultKernelUrl,
  KernelNotBuiltError,
  WasmExitError,
  type KernelName,
  type LoadKernelOptions,
  type BaseExports,
  type RawInstance,
} from './loader.ts';
export { WasmHeap, HeapArray, HeapScope, type TypedArray, type TypedArrayCtor } from './heap.ts';
export {
  PointRasterizer,
  MAX_SPLAT,
  type RasterView,
  type RasterFrame,
  type RasterBatch,
  type RasterResult,
  type RasterExports,
} from './raster.ts';
