/**
 * Discovery: `/` (the OGC API - Common landing page for API clients; browsers get the web viewer), the API
 * definition `/openapi` (OpenAPI 3.0, or its HTML page) and `/conformance`.
 */
import type { Router } from 'express';
import { REL, prefers, type OgcContext } from '../context.ts';
import { OPENAPI_MEDIA_TYPE, openapiDocument, openapiHtml } from '../openapi.ts';
import { FormatQuery, LandingQuery, OpenApiQuery } from '../schemas.ts';

export const CONFORMANCE = [
  'http://www.opengis.net/spec/ogcapi-common-1/1.0/conf/core',
  'http://www.opengis.net/spec/ogcapi-common-1/1.0/conf/landing-page',
  'http://www.opengis.net/spec/ogcapi-common-1/1.0/conf/json',
  'http://www.opengis.net/spec/ogcapi-common-1/1.0/conf/oas30',
  'http://www.opengis.net/spec/ogcapi-processes-1/1.0/conf/core',
  'http://www.opengis.net/spec/ogcapi-processes-1/1.0/conf/ogc-process-description',
  'http://www.opengis.net/spec/ogcapi-processes-1/1.0/conf/json',
  'http://www.opengis.net/spec/ogcapi-processes-1/1.0/conf/oas30',
  'http://www.opengis.net/spec/ogcapi-processes-1/1.0/conf/job-list',
  'http://www.opengis.net/spec/ogcapi-processes-1/1.0/conf/dismiss',
];

export function discoveryRoutes(router: Router, c: OgcContext): void {
  const { opts, parse, send, link, base, notAllowed } = c;
  const title = opts.landing?.title ?? 'Vantage';
  const description = opts.landing?.description ??
    'Massive LiDAR point clouds: pipeline plans (outlier removal, normals, voxel grids, …) run as OGC API - Processes jobs.';

  /**
   * `/` is the landing page for API clients and the web viewer for browsers: JSON unless the client prefers
   * HTML (a browser's Accept: text/html…); `?f=json` / `?f=html` decide outright. OGC clients send
   * application/json or Accept: *\/* (OWSLib), so JSON comes first.
   */
  router.get('/', (req, res, next) => {
    res.vary('Accept');
    const { f } = parse(LandingQuery, { f: req.query.f }, 'invalid-parameter-value');
    if ((f ?? prefers(req)) === 'html') return next();
    // Absolute links here: clients start from this document and some (OWSLib) fetch its hrefs as they are.
    const b = `${req.protocol}://${req.get('host') ?? 'localhost'}${base(req)}`;
    send(res, 200, {
      title,
      description,
      links: [
        link(`${b}/`, 'self', 'this document'),
        link(`${b}/?f=html`, 'alternate', 'the web viewer', 'text/html'),
        link(`${b}/openapi`, 'service-desc', 'the API definition (OpenAPI 3.0)', OPENAPI_MEDIA_TYPE),
        link(`${b}/openapi?f=html`, 'service-doc', 'the API documentation', 'text/html'),
        link(`${b}/conformance`, REL.conformance, 'conformance classes'),
        link(`${b}/processes`, REL.processes, 'processes'),
        link(`${b}/jobs`, REL.jobList, 'jobs'),
        ...(opts.landing?.links ?? []).map((l) => ({ ...l, href: l.href.startsWith('/') ? `${b}${l.href}` : l.href })),
      ],
    });
  });

  const apiDoc = openapiDocument({ title, description });
  router.route('/openapi')
    .get((req, res) => {
      const { f } = parse(OpenApiQuery, req.query, 'invalid-parameter-value');
      res.vary('Accept');
      if ((f ?? prefers(req)) === 'html') {
        res.setHeader('Cache-Control', 'no-cache');
        return res.type('html').send(openapiHtml(apiDoc));
      }
      res.setHeader('Cache-Control', 'no-cache');
      res.setHeader('Content-Type', `${OPENAPI_MEDIA_TYPE}; charset=utf-8`);
      res.end(JSON.stringify(apiDoc));
    })
    .all(notAllowed('GET'));

  router.route('/conformance')
    .get((req, res) => {
      parse(FormatQuery, req.query, 'invalid-parameter-value');
      send(res, 200, { conformsTo: CONFORMANCE, links: [link(`${base(req)}/conformance`, 'self', 'conformance')] });
    })
    .all(notAllowed('GET'));
}
