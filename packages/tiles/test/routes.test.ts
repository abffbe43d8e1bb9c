/**
 * The tile API is one route table: what the router serves, what the OpenAPI document lists and what the
 * routes validate with come from the same definitions, a module per resource.
 */
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { afterAll, describe, expect, it } from 'vitest';
import { ApiRoutes } from '@vantage/access';
import { Store } from '@vantage/store';
import { TileContext, createTileRouter, tileRoutes } from '../src/index.ts';

const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-tiles-routes-'));
const store = Store.open(tmp, { create: true });
afterAll(() => {
  store.close();
  fs.rmSync(tmp, { recursive: true, force: true });
});

/** `method path` of every route express runs in a router (nested routers included). */
function served(stack: any[]): string[] {
  const out: string[] = [];
  for (const l of stack) {
    if (l.route) for (const m of Object.keys(l.route.methods)) out.push(`${m} ${l.route.path}`);
    else if (l.handle?.stack) out.push(...served(l.handle.stack));
  }
  return out;
}

describe('tile route table', () => {
  it('the router serves exactly the routes of its table, and the table is what the modules define', () => {
    const router = createTileRouter(store);
    try {
      const table = router.routes.map((r) => `${r.method} ${r.path}`);
      expect(served((router as any).stack)).toEqual(table);
      expect(table).toEqual([
        'get /api/datasets', 'get /api/datasets/:id', 'get /api/datasets/:id/thumbnail', 'get /api/datasets/:id/hierarchy', 'get /api/datasets/:id/v/:version/nodes/:key',
        'get /api/datasets/:id/v/:version/layers/:layer/nodes/:key', 'get /api/datasets/:id/v/:version/layers/:layer/regions', 'get /api/datasets/:id/export',
        'get /api/datasets/:id/3dtiles/tileset.json', 'get /api/datasets/:id/v/:version/3dtiles/tiles/:key.glb', 'get /api/workspaces/:id/3dtiles/tileset.json',
        'get /api/datasets/:id/rasters', 'get /api/datasets/:id/rasters/:name.tif', 'get /api/datasets/:id/v/:version/rasters/:name/tiles/:z/:x/:y.png',
        'get /api/datasets/:id/v/:version/rasters/dtm/terrain/:z/:x/:y.f32', 'get /api/query',
        'get /api/panoramas', 'get /api/panoramas/v/:key.:ext', 'get /api/panoramas/pick', 'get /api/panoramas/viewpoints',
      ]);
      const t = new TileContext(store);
      expect(tileRoutes(t).map((r) => `${r.method} ${r.path}`)).toEqual(table);
      t.close();
    } finally {
      router.close();
    }
  });

  it('documents every route with its parameters and answers from the same schemas', () => {
    const router = createTileRouter(store);
    try {
      const doc = new ApiRoutes().openapi({ title: 't', version: '1' }, router.routes) as { paths: Record<string, Record<string, any>> };
      expect(Object.keys(doc.paths)).toEqual(router.routes.map((r) => r.path.replace(/:([A-Za-z_]+)/g, '{$1}')));
      const hierarchy = doc.paths['/api/datasets/{id}/hierarchy'].get;
      expect(hierarchy.parameters.map((p: any) => `${p.in} ${p.name}`)).toEqual(['path id', 'query root', 'query depth']);
      expect(hierarchy.parameters[0].schema.pattern).toBe('^[a-z0-9][a-z0-9-]{0,63}$');
      const node = doc.paths['/api/datasets/{id}/v/{version}/nodes/{key}'].get;
      expect(Object.keys(node.responses)).toEqual(['200', '204', '304', '400', '404']);
      expect(node.parameters.find((p: any) => p.name === 'key').schema.pattern).toBe('^r[0-7]{0,30}$');
      expect(doc.paths['/api/query'].get.parameters.map((p: any) => p.name)).toEqual(['frame', 'bbox', 'maxLevel', 'minGeometricError']);
      const exp = doc.paths['/api/datasets/{id}/export'].get;
      expect(exp.parameters.map((p: any) => `${p.in} ${p.name}${p.required ? '!' : ''}`)).toEqual(['path id!', 'query format!', 'query bbox', 'query polygon', 'query classes', 'query range', 'query share']);
      expect(exp.parameters.find((p: any) => p.name === 'format').schema.enum).toEqual(['las', 'laz']);
      const pano = doc.paths['/api/panoramas'].get;
      expect(pano.parameters.filter((p: any) => p.required).map((p: any) => p.name)).toEqual(['datasets', 'position']);
      expect(pano.parameters.find((p: any) => p.name === 'projection').schema.enum).toEqual(['equirect', 'cube', 'ods']);
      expect(Object.keys(pano.responses)).toEqual(['303', '400', '404', '503']);
      expect(doc.paths['/api/panoramas/pick'].get.parameters.map((p: any) => p.name).slice(-2)).toEqual(['u', 'v']);
    } finally {
      router.close();
    }
  });
});
