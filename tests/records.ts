import { openPointFile, type LasHeader } from '@vantage/las';

/** Every record of a file as hex strings, sorted: a multiset of points with all their attributes. */
export async function sourceRecords(file: string): Promise<{ header: LasHeader; records: string[] }> {
  const r = await openPointFile(file);
  const out: string[] = [];
  const rl = r.header.recordLength;
  for await (const b of r.records()) {
    for (let i = 0; i < b.count; i++) out.push(Buffer.from(b.data.subarray(i * rl, (i + 1) * rl)).toString('hex'));
  }
  await r.close();
  return { header: r.header, records: out.sort() };
}
