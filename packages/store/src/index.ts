export * from './catalog.ts';
export * from './quadtree.ts';
