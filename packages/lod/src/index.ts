export * from './build.ts';
export * from './layout.ts';
export type * from './tasks.ts';
export * from './chunk.ts';
export { decodeNode, encodeNode } from '@vantage/codec';
export * from './ingest.ts';
export * from './thumbnail.ts';
export { isSceneInput, parseSceneInput, sceneInputName, type SceneInput } from './scene-source.ts';
export { checkSpace, spaceNeeded, type SpaceEstimate } from './space.ts';
