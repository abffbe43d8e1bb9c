/**
 * Raw HTTP for the API tests: no client-side decoding, no path normalisation (the path goes on the wire as
 * written), the whole body as bytes.
 */
import http from 'node:http';

export interface RawResponse { status: number; headers: http.IncomingHttpHeaders; body: Buffer }

export function rawGet(port: number, p: string, headers: Record<string, string> = {}, opts: { method?: string; agent?: http.Agent | false } = {}): Promise<RawResponse> {
  return new Promise((resolve, reject) => {
    const req = http.request({ host: '127.0.0.1', port, path: p, method: opts.method ?? 'GET', headers, agent: opts.agent ?? false }, (res) => {
      const chunks: Buffer[] = [];
      res.on('data', (c: Buffer) => chunks.push(c));
      res.on('end', () => resolve({ status: res.statusCode!, headers: res.headers, body: Buffer.concat(chunks) }));
      res.on('error', reject);
    });
    req.on('error', reject);
    req.end();
  });
}

/** The body as JSON. */
export const json = (r: RawResponse): any => JSON.parse(r.body.toString('utf8'));
