export { decodeNode, encodeNode, type NodeColumns } from './codec.ts';
