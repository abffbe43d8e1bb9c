/**
 * The export route's admission: at most `exports.concurrent` exports run, `exports.queued` wait (in order),
 * more get 503 busy with Retry-After; a client that hangs up frees its slot (running or waiting). (What the
 * exports contain: tests/export.test.ts.)
 */
import express from 'express';
import fs from 'node:fs';
import http from 'node:http';
import type { AddressInfo } from 'node:net';
import os from 'node:os';
import path from 'node:path';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { ingest } from '@vantage/lod';
import { Store } from '@vantage/store';
import { createTileRouter } from '../src/index.ts';
import { sharedData } from '../../../tests/data.ts';

const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-tiles-export-'));
const storeDir = path.join(tmp, 'store');
let store: Store, server: http.Server, port = 0;
let router: ReturnType<typeof createTileRouter>;

beforeAll(async () => {
  // ~28 MB as LAS: far more than the socket buffers of a paused client hold.
  await ingest(storeDir, [sharedData('pdal/las_with_several_extra_byte_bloc.laz')], { id: 'big', workers: 1 });
  store = Store.open(storeDir, { create: false });
  router = createTileRouter(store, { exports: { concurrent: 1, queued: 1 } });
  const app = express();
  app.use(router);
  server = http.createServer(app);
  await new Promise<void>((r) => server.listen(0, '127.0.0.1', r));
  port = (server.address() as AddressInfo).port;
}, 120_000);

afterAll(async () => {
  await new Promise((r) => server?.close(r));
  router?.close();
  store?.close();
  fs.rmSync(tmp, { recursive: true, force: true });
});

/** Starts a download; `response` resolves with the headers (the body left paused after its first bytes). */
function start(q = 'format=las'): { req: http.ClientRequest; response: Promise<http.IncomingMessage> } {
  const req = http.request({ host: '127.0.0.1', port, path: `/api/datasets/big/export?${q}`, agent: false });
  const response = new Promise<http.IncomingMessage>((resolve, reject) => {
    req.on('response', (res) => {
      if (res.statusCode !== 200) return resolve(res);
      res.once('data', () => { res.pause(); resolve(res); });
    });
    req.on('error', (e) => { if (!req.destroyed) reject(e); });
  });
  req.end();
  return { req, response };
}
const settledWithin = <T>(p: Promise<T>, ms: number) => Promise.race([p.then(() => true), new Promise<boolean>((r) => setTimeout(() => r(false), ms))]);
const body = (res: http.IncomingMessage) => new Promise<string>((resolve) => { let s = ''; res.on('data', (c) => { s += c; }); res.on('end', () => resolve(s)); });

describe('export admission', () => {
  it('runs one, queues one, refuses the next with 503; a hang-up passes the slot on', async () => {
    const a = start();
    expect((await a.response).statusCode).toBe(200);
    const b = start();
    expect(await settledWithin(b.response, 400)).toBe(false); // waiting for the slot
    const c = start();
    const rc = await c.response;
    expect(rc.statusCode).toBe(503);
    expect(rc.headers['retry-after']).toBe('30');
    expect(JSON.parse(await body(rc)).error).toEqual({ code: 'busy', message: '1 exports are running and 1 waiting on this server; try again in a minute' });
    a.req.destroy(); // the running one gives up: the waiting one starts
    expect((await b.response).statusCode).toBe(200);
    // A waiting client that gives up leaves the queue: the next one after it is admitted.
    const d = start();
    expect(await settledWithin(d.response, 300)).toBe(false);
    d.req.destroy();
    await new Promise((r) => setTimeout(r, 50));
    const e = start('format=laz&classes=6');
    b.req.destroy();
    const re = await e.response;
    expect(re.statusCode).toBe(200);
    re.resume();
    await new Promise((r) => re.on('end', r));
  });
});
