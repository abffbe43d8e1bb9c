/**
 * @vantage/rasters: context rasters derived from a stored dataset — a DTM (ground points, mean z per cell,
 * gaps interpolated), a DSM (highest point per cell) and an RGB orthophoto — stored beside the dataset as
 * GeoTIFFs, and the web-mercator XYZ image tiles and Cesium terrain heightmaps drawn from them.
 *
 * For scripts and benchmarks:
 *
 *   buildRasters({ store, dataset, products?, resolution?, ground?, log? }): Promise<BuildRastersResult>
 *     store:      Store | string   an open store or its folder
 *     dataset:    string           dataset id
 *     products:   ('dtm'|'dsm'|'ortho')[] | 'auto'   default 'auto' (DTM, DSM, ortho when the points have RGB)
 *     resolution: number           cell size in the dataset's units (default: 2 × point spacing, rounded to 1/2/5·10^k)
 *     ground:     'auto' | 'class2' | 'layer:<name>' default 'auto' (the "classes" layer when present, else class 2)
 *     log:        (line) => void   one line per product with its build time
 *   → { dataset, entries: RasterEntry[] (name, version, width, height, resolution, bounds, wgs84, buildMs, readMs, bytes…),
 *       readMs (reading + rasterising, shared by the products), areaKm2 (the grid's area), points }
 *
 * It reads every node, builds the products, and publishes them atomically (stored.ts); errors (no ground
 * points, no RGB for an orthophoto) are thrown before anything is stored. On a store with a storage backend
 * (cluster mode, `Store.connect`) it materialises the version first and publishes into the shared storage,
 * where every host's RasterService (readRasterIndexAsync, listAsync, …) finds the products.
 */
export { buildRasters, resolveGround, resolveProducts, planRasters, writeRasters, writeRastersAsync, prepareRasters, groundIsStale, CLASSES_LAYER, type BuildRastersOptions, type BuildRastersResult, type GroundOption, type ResolvedGround, type PreparedRasters, type WriteRastersOptions } from './build.ts';
export { RasterAccumulator, NoGroundError, gridFor, closing, PRODUCTS, GROUND_CLASS, DTM_REACH, SURFACE_REACH, MAX_CELLS, type ProductName, type RasterGrid, type PointBatch, type FinishedRasters } from './grid.ts';
export { encodeGeoTiff, decodeGeoTiff, NO_DATA, type GeoReference, type RasterData } from './geotiff.ts';
export { autoResolution, pointDensity, niceStep } from './resolution.ts';
export { rasterCrs, wgs84Bounds, type RasterCrs } from './crs.ts';
export { publishRasters, publishRastersAsync, readRasterIndex, readRasterIndexAsync, readRasterFile, uncached, rastersDir, rasterFile, RasterEntrySchema, RasterIndexSchema, type RasterEntry, type RasterIndex, type GroundSource } from './stored.ts';
export { renderTile, terrainTile, tilePng, hillshade, nearestFill, mercatorTileBounds, geographicTileBounds, tileMeetsRaster, TILE_SIZE, TERRAIN_SIZE, type LoadedRaster } from './tiles.ts';
export { RasterService, INDEX_TTL_MS, type RasterList, type RasterListing } from './serve.ts';
