export { decodeNode, encodeNode, encodeNodePlanes, type NodeColumns } from './codec.ts';
