/** What bench:tiles and bench:cluster both request: the same node URLs in the same order, and how they describe them. */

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
