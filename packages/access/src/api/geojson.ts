/** A workspace's annotations and measurements as GeoJSON (for GIS software). */
import { z } from 'zod';
import { elementsGeoJson } from '../geojson.ts';
import { route, type AnyRoute } from '../routes.ts';
import { WsParams, type ApiDeps } from './shared.ts';

export function geojsonRoutes(d: ApiDeps): AnyRoute[] {
  const { ws, ac } = d;
  return [
    route({
      method: 'get', path: '/api/workspaces/:id/elements.geojson', summary: 'Annotations and measurements as a GeoJSON FeatureCollection in the workspace\'s CRS (named in `crs`)', tags: ['elements'], auth: 'public',
      params: WsParams,
      responses: { 200: { description: 'application/geo+json FeatureCollection', schema: z.object({ type: z.literal('FeatureCollection'), features: z.array(z.unknown()) }).passthrough() } },
      async handler({ res, principal, params }) {
        const { ws: w } = await ws.require(principal, params.id, 'view');
        // The workspace frame, as the viewer places datasets in it: the render configuration's `crs`
        // ("EPSG:<code>" or a WKT) when it names one, else the first dataset's CRS.
        const named = w.renderConfig.crs;
        const first = typeof named === 'string' ? null : w.datasets[0] ?? null;
        const epsg = typeof named === 'string' ? /^EPSG:(\d+)$/i.exec(named.trim()) : null;
        const crs = typeof named === 'string' ? (epsg ? { epsg: Number(epsg[1]) } : { wkt: named }) : first ? ac.opts.datasetCrs?.(first) ?? null : null;
        res.type('application/geo+json');
        res.setHeader('Content-Disposition', `attachment; filename="${w.id}.geojson"`);
        return elementsGeoJson(w, await ws.elements(principal, params.id), crs, first);
      },
    }),
  ];
}
