export * from './build.ts';
export * from './chunk.ts';
export * from './codec.ts';
export * from './ingest.ts';
export { WorkerPool } from './pool.ts';
