/**
 * The server under the API fuzz, in a worker thread of the campaign (in process, yet its death is seen): a
 * fresh store with one small public dataset, an administrator and a user with API tokens, a workspace with
 * an element and a share link, and a small LAS file under files/ for process executions.
 */
import fs from 'node:fs';
import path from 'node:path';
import { parentPort, workerData } from 'node:worker_threads';
import { ingest } from '@vantage/lod';
import { createServer } from '@vantage/server';
import { writeDemoLas } from './demo.ts';

const dir: string = workerData.dir;
const storeDir = path.join(dir, 'store');
const file = path.join(dir, 'demo.las');
await writeDemoLas(file, 3_000);
await ingest(storeDir, [file], { id: 'demo', workers: 1 });
fs.mkdirSync(path.join(storeDir, 'files'), { recursive: true });
fs.copyFileSync(file, path.join(storeDir, 'files/in.las'));
const vs = createServer({ storeDir, webRoot: path.join(dir, 'no-web'), pipelineThreads: 1 });
await vs.access.datasets.set('demo', { public: true });
const admin = await vs.access.users.create({ username: 'fuzzadmin', password: 'fuzz admin password', role: 'admin' });
const user = await vs.access.users.create({ username: 'fuzzuser', password: 'fuzz user password' });
const adminToken = (await vs.access.users.createToken(admin.id, 'fuzz')).token;
const userToken = (await vs.access.users.createToken(user.id, 'fuzz')).token;
const principal = { user, link: null, via: 'token' as const };
const ws = await vs.access.workspaces.create(principal, { name: 'fuzz', description: '', datasets: ['demo'], renderConfig: {} }, () => true);
const el = await vs.access.workspaces.createElement(principal, ws.id, 'annotation', { title: 'a', text: '', target: { type: 'point', position: [1, 2, 3] } });
const link = await vs.access.workspaces.createLink(principal, ws.id, 'edit');
const running = await vs.listen(0, '127.0.0.1');
parentPort!.postMessage({ port: running.port, adminToken, userToken, userId: user.id, adminId: admin.id, workspaceId: ws.id, elementId: el.id, linkToken: link.token, linkId: link.id });
parentPort!.on('message', async (m: { close?: boolean }) => {
  if (m.close) { await running.close(); parentPort!.postMessage({ closed: true }); }
});
