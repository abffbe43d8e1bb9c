/**
 * The Vantage HTTP server: the tile API (`@vantage/tiles`) plus the web viewer's static files.
 * No response compression middleware: node payloads are stored brotli-compressed and sent as they are.
 */
import express, { type NextFunction, type Request, type Response } from 'express';
import fs from 'node:fs';
import type { AddressInfo } from 'node:net';
import http from 'node:http';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { Store } from '@vantage/store';
import { ApiError, apiErrorHandler, createTileRouter, sendError } from '@vantage/tiles';

export const DEFAULT_WEB_ROOT = path.resolve(path.dirname(fileURLToPath(import.meta.url)), '../../web/dist');

export interface ServerOptions {
  storeDir: string;
  /** Folder of the built web viewer; default apps/web/dist of this repository. */
  webRoot?: string;
}

export interface RunningServer {
  url: string;
  port: number;
  close(): Promise<void>;
}

export interface VantageServer {
  app: express.Express;
  store: Store;
  listen(port?: number, host?: string): Promise<RunningServer>;
  /** Closes the store (listen's close() does this too). */
  close(): void;
}

/**
 * CSP: scripts, styles, fetches only from this origin; workers may also come from blob: URLs; WebAssembly
 * compilation is allowed ('wasm-unsafe-eval', the kernels), images may be data:/blob: URLs.
 */
export const CSP = [
  "default-src 'self'",
  "script-src 'self' 'wasm-unsafe-eval'",
  "worker-src 'self' blob:",
  "img-src 'self' data: blob:",
  "style-src 'self' 'unsafe-inline'",
  "connect-src 'self'",
  "object-src 'none'",
  "base-uri 'self'",
  "frame-ancestors 'none'",
].join('; ');

function securityHeaders(_req: Request, res: Response, next: NextFunction): void {
  res.setHeader('X-Content-Type-Options', 'nosniff');
  res.setHeader('X-Frame-Options', 'DENY');
  res.setHeader('Content-Security-Policy', CSP);
  res.setHeader('Referrer-Policy', 'no-referrer');
  next();
}

const escapeHtml = (s: string): string =>
  s.replace(/[&<>"']/g, (c) => ({ '&': '&amp;', '<': '&lt;', '>': '&gt;', '"': '&quot;', "'": '&#39;' })[c]!);

function notBuiltPage(store: Store): string {
  const rows = store.listDatasets().map((d) =>
    `<tr><td><a href="/api/datasets/${escapeHtml(d.id)}">${escapeHtml(d.id)}</a></td><td>${escapeHtml(d.name)}</td>` +
    `<td style="text-align:right">${d.pointCount.toLocaleString('en-US')}</td><td style="text-align:right">${d.nodeCount.toLocaleString('en-US')}</td>` +
    `<td>${escapeHtml(d.crs.epsg ? `EPSG:${d.crs.epsg}` : d.crs.source)}</td></tr>`).join('\n');
  return `<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>Vantage</title>
<style>body{font:15px system-ui,sans-serif;margin:2rem;max-width:60rem}td,th{padding:.2rem .8rem;border-bottom:1px solid #ddd}code{background:#f3f3f3;padding:0 .3rem}</style>
</head><body>
<h1>Vantage</h1>
<p>The web viewer is not built yet (no <code>index.html</code> in the web root). Build it with
<code>npm run build -w @vantage/web</code>; the tile API is up: <a href="/api/datasets">/api/datasets</a>.</p>
<h2>Datasets</h2>
${rows ? `<table><tr><th>id</th><th>name</th><th>points</th><th>nodes</th><th>CRS</th></tr>\n${rows}</table>` : '<p>No datasets in this store yet.</p>'}
</body></html>
`;
}

export function createServer(opts: ServerOptions): VantageServer {
  const store = Store.open(opts.storeDir, { create: false });
  const webRoot = path.resolve(opts.webRoot ?? DEFAULT_WEB_ROOT);
  const tiles = createTileRouter(store);
  const app = express();
  app.disable('x-powered-by');
  app.set('etag', false); // the API sets its own ETags; static files get theirs from express.static
  app.use(securityHeaders);
  app.use(tiles);
  // The tile router answers every /api path; this is a safety net should it ever fall through.
  app.use('/api', (_req, res) => sendError(res, new ApiError(404, 'not_found', 'no such API endpoint')));
  app.use('/api', apiErrorHandler);

  const hasIndex = (): boolean => fs.existsSync(path.join(webRoot, 'index.html'));
  app.use(express.static(webRoot, {
    index: 'index.html',
    dotfiles: 'ignore',
    redirect: false,
    setHeaders: (res, file) => {
      // Vite puts content-hashed files under assets/: cache them for good; the rest revalidates.
      if (file.includes(`${path.sep}assets${path.sep}`)) res.setHeader('Cache-Control', 'public, max-age=31536000, immutable');
      else res.setHeader('Cache-Control', 'no-cache');
    },
  }));
  app.get('/{*path}', (req, res, next) => {
    if (hasIndex()) {
      // Client-side routes (no file extension) get the viewer's index.html.
      if (path.extname(req.path) || !req.accepts('html')) return next();
      res.setHeader('Cache-Control', 'no-cache');
      return res.sendFile(path.join(webRoot, 'index.html'));
    }
    if (req.path !== '/' && req.path !== '/index.html') return next();
    res.setHeader('Cache-Control', 'no-store');
    res.type('html').send(notBuiltPage(store));
  });
  app.use((_req: Request, res: Response) => {
    res.status(404).type('text/plain').send('Not found\n');
  });
  app.use((err: unknown, _req: Request, res: Response, _next: NextFunction) => {
    const status = (err as { status?: number })?.status;
    if (res.headersSent) return res.destroy();
    if (status && status >= 400 && status < 500) return res.status(status).type('text/plain').send(`${http.STATUS_CODES[status] ?? 'Error'}\n`);
    console.error('vantage server: internal error:', err);
    res.status(500).type('text/plain').send('Internal server error\n');
  });

  let closed = false;
  const close = (): void => {
    if (closed) return;
    closed = true;
    tiles.close();
    store.close();
  };

  return {
    app,
    store,
    close,
    listen(port = 8080, host = '127.0.0.1') {
      return new Promise((resolve, reject) => {
        // Node payloads (the bulk of the traffic) skip express; everything else goes through it.
        const server = http.createServer({ keepAliveTimeout: 65_000 }, (req, res) => {
          if (!tiles.fastNode(req, res)) app(req, res);
        });
        server.once('error', reject);
        server.listen(port, host, () => {
          server.off('error', reject);
          const addr = server.address() as AddressInfo;
          const shown = addr.family === 'IPv6' || host.includes(':') ? `[${addr.address}]` : addr.address;
          resolve({
            url: `http://${shown}:${addr.port}`,
            port: addr.port,
            close: () => new Promise<void>((done) => {
              server.close(() => {
                close();
                done();
              });
              server.closeAllConnections();
            }),
          });
        });
      });
    },
  };
}
