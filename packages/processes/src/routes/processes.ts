/** Processes: the list of saved plans served as processes, and one process's description. */
import type { Router } from 'express';
import { REL, type OgcContext } from '../context.ts';
import { FormatQuery } from '../schemas.ts';

export function processRoutes(router: Router, c: OgcContext): void {
  const { catalog, parse, send, link, base, processOf, notAllowed } = c;
  router.route('/processes')
    .get((req, res) => {
      parse(FormatQuery, req.query, 'invalid-parameter-value');
      const b = base(req);
      const processes = catalog.list().map((p) => {
        const { inputs: _i, outputs: _o, ...summary } = catalog.describe(p);
        return {
          ...summary,
          links: [
            link(`${b}/processes/${p.id}`, 'self', 'process description'),
            link(`${b}/processes/${p.id}/execution`, REL.execute, 'execute the process'),
          ],
        };
      });
      send(res, 200, { processes, links: [link(`${b}/processes`, 'self', 'processes'), link(`${b}/jobs`, REL.jobList, 'jobs')] });
    })
    .all(notAllowed('GET'));

  router.route('/processes/:processId')
    .get((req, res) => {
      parse(FormatQuery, req.query, 'invalid-parameter-value');
      const p = processOf(req);
      const b = base(req);
      send(res, 200, {
        ...catalog.describe(p),
        links: [
          link(`${b}/processes/${p.id}`, 'self', 'process description'),
          link(`${b}/processes/${p.id}/execution`, REL.execute, 'execute the process'),
          link(`${b}/jobs?processID=${p.id}`, REL.jobList, 'jobs of this process'),
        ],
      });
    })
    .all(notAllowed('GET'));
}
