/** Cross-dataset queries: the nodes of every visible dataset meeting a box, in WGS 84 or a local frame. */
import { route, type AnyRoute } from '@vantage/access/http';
import { REVALIDATE, type TileContext } from '../context.ts';
import { apiNode, type ApiNode } from '../documents.ts';
import { lonLatBoxToDataset } from '../geo.ts';
import { sendJson } from '../http.ts';
import { QueryParams, described } from '../schemas.ts';

export function queryRoutes(t: TileContext): AnyRoute[] {
  const { store, catalog, access } = t;
  return [
    route({
      method: 'get', path: '/api/query', summary: 'Nodes of every visible dataset meeting a box (WGS 84 or local frame)', tags: ['tiles'], auth: 'public',
      query: QueryParams,
      responses: { 200: described('`{ datasets: [{ id, version, nodes }] }`'), 400: described('invalid parameter') },
      async handler({ req, res, query: q }) {
        const out: { id: string; version: string; nodes: ApiNode[] }[] = [];
        for (const meta of store.queryDatasets(q.frame, q.bbox)) {
          const e = catalog.get(meta.id);
          if (!e || (access && !(await t.checkView(req, meta.id)))) continue;
          const box = q.frame === 'local'
            ? { min: [q.bbox[0], q.bbox[1]], max: [q.bbox[2], q.bbox[3]] }
            : lonLatBoxToDataset(e.meta, q.bbox);
          if (!box) continue;
          const nodes = store.queryNodes(meta.id, box, { maxLevel: q.maxLevel, minGeometricError: q.minGeometricError });
          if (nodes.length) out.push({ id: meta.id, version: e.version, nodes: nodes.map(apiNode) });
        }
        sendJson(res, JSON.stringify({ datasets: out }), { 'Cache-Control': access ? 'private, no-cache' : REVALIDATE });
      },
    }),
  ];
}
