export * from './catalog.ts';
export * from './quadtree.ts';
export * from './layers.ts';
export * from './layer-codec.ts';
