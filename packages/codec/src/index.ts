export { decodeNode, encodeNode, encodeNodePlanes, jsPlaneStore, type NodeColumns, type PlaneStore } from './codec.ts';
