export * from './build.ts';
export * from './chunk.ts';
export { decodeNode, encodeNode } from '@vantage/codec';
export * from './ingest.ts';
