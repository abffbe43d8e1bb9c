/**
 * What bench:tiles and bench:cluster share: the same node URLs in the same order, how they describe them, and
 * how they drive a server with them (autocannon).
 */
import { createRequire } from 'node:module';

// autocannon ships no type declarations: the few result fields used here.
export interface CannonResult {
  requests: { average: number }; latency: { p50: number; p99: number }; throughput: { average: number };
  errors: number; timeouts: number; non2xx: number;
}
const require = createRequire(import.meta.url);
const autocannon = require('autocannon') as (opts: Record<string, unknown>) => Promise<CannonResult>;
// autocannon 8 appends every response body to a string (`req.body += chunk`): a UTF-8 decode of each binary
// payload that caps it near 35 MB/s on this machine, far below either server. Bodies are not checked here
// (bytes are still counted from the socket, and the payloads were compared before), so drop them.
(require('autocannon/lib/pipelinedRequestsQueue.js') as { prototype: { addBody(d: unknown): void } }).prototype.addBody = () => {};

/** `urls` in turn against `base` (Accept-Encoding: br) for 2 s of warm-up, then `seconds` measured. */
export async function driveUrls(base: string, urls: readonly string[], connections: number, seconds: number): Promise<CannonResult> {
  const once = (duration: number) => {
    let i = 0;
    return autocannon({
      url: base, connections, duration, pipelining: 1,
      headers: { 'accept-encoding': 'br' },
      requests: [{ method: 'GET', setupRequest: (req: any) => ({ ...req, path: urls[i++ % urls.length] }) }],
    });
  };
  await once(2); // warm-up: JIT, keep-alive connections, page cache, the server's caches
  return once(seconds);
}

interface PayloadNode { key: string; byteSize: number }

/** A line on the payloads: points, how many, their size. */
export function describePayloads(pointCount: number, nodes: readonly PayloadNode[]): string {
  const totalBytes = nodes.reduce((s, n) => s + n.byteSize, 0);
  return `${pointCount.toLocaleString('en-US')} points, ${nodes.length} node payloads, ${(totalBytes / 2 ** 20).toFixed(1)} MiB, mean ${(totalBytes / nodes.length / 1024).toFixed(1)} KiB`;
}

/** `count` node payload URLs of a dataset version, drawn by a fixed-seed xorshift: every server gets the same sequence. */
export function nodeUrls(dataset: string, version: string, nodes: readonly PayloadNode[], count = 4096): string[] {
  let seed = 0x9e3779b9;
  const rand = (): number => {
    seed ^= seed << 13; seed ^= seed >>> 17; seed ^= seed << 5;
    return (seed >>> 0) / 2 ** 32;
  };
  return Array.from({ length: count }, () => `/api/datasets/${dataset}/v/${version}/nodes/${nodes[Math.floor(rand() * nodes.length)].key}`);
}
