/** The collaborative REST API: one route table (handlers, zod validation, OpenAPI) over the access services. */
import { z } from 'zod';
import type { AccessControl } from './control.ts';
import { SESSION_COOKIE, cookie } from './cookies.ts';
import { HttpError } from './errors.ts';
import type { Principal } from './principal.ts';
import { atLeast, datasetLevel } from './rights.ts';
import { ApiRoutes, route } from './routes.ts';
import {
  DatasetId, Element, ElementCreate, ElementSchemas, ElementUpdate, ELEMENT_KINDS, Id, Name, WorkspaceCreate, WorkspacePatch,
  type ElementKind,
} from './schemas.ts';
import { USERNAME_RE } from './users.ts';
import type { WorkspaceRecord } from './workspaces.ts';

/**
 * Derived values of a measurement (lengths, areas, volumes, profiles). `canView` says whether the caller may
 * read a dataset's points; volume and profile read them.
 */
export type MeasureFn = (data: unknown, ctx: { canView: (datasetId: string) => boolean; workspaceDatasets: string[] }) => Promise<unknown>;

const User = z.object({ id: z.string(), username: z.string(), displayName: z.string(), role: z.enum(['user', 'admin']) });
const Workspace = z.object({
  id: z.string(), ownerId: z.string(), name: z.string(), description: z.string(), renderConfig: z.record(z.string(), z.unknown()),
  version: z.number(), created: z.string(), updated: z.string(), datasets: z.array(z.string()), level: z.string().optional(),
});
const Err = (d: string) => ({ description: d });
const WsParams = z.object({ id: Id }).strict();
const ElParams = z.object({ id: Id, element: Id }).strict();
const Ok = z.object({ ok: z.literal(true) });

function kindData(kind: ElementKind, data: unknown): unknown {
  const r = ElementSchemas[kind].safeParse(data);
  if (!r.success) {
    throw new HttpError(400, 'bad_request', r.error.issues.slice(0, 10).map((i) => `body.data${i.path.length ? `.${i.path.join('.')}` : ''}: ${i.message}`).join('; '));
  }
  return r.data;
}

export function buildRoutes(ac: AccessControl): ApiRoutes {
  const api = new ApiRoutes();
  const { users, workspaces: ws, datasets } = ac;
  const canSee = (p: Principal) => (d: string) => ac.opts.datasetExists(d) && atLeast(datasetLevel(ac.db, p, d), 'view');
  const needDatasetAdmin = (p: Principal, id: string) => {
    if (!ac.opts.datasetExists(id) || !atLeast(datasetLevel(ac.db, p, id), 'view')) throw new HttpError(404, 'not_found', `no dataset ${id}`);
    if (!atLeast(datasetLevel(ac.db, p, id), 'admin')) throw new HttpError(403, 'forbidden', `managing the rights of dataset ${id} needs admin rights on it`);
  };
  const measured = async (p: Principal, w: WorkspaceRecord, kind: ElementKind, data: unknown): Promise<unknown> => {
    if (kind !== 'measurement' || !ac.opts.measure) return undefined;
    return ac.opts.measure(data, { canView: canSee(p), workspaceDatasets: w.datasets });
  };
  const changed = () => ac.hub.poll(); // push local writes at once
  // A credential or a right ended here: the open streams re-check at once (others within streams.checkMs).
  const credentialsEnded = () => ac.streams.recheck();

  // ---------------------------------------------------------------- auth
  api.add(
    route({
      method: 'post', path: '/api/auth/login', summary: 'Log in: sets the HttpOnly session cookie, returns the CSRF token', tags: ['auth'], auth: 'public',
      body: z.object({ username: z.string().max(64), password: z.string().max(256) }).strict(),
      responses: { 200: { description: 'logged in', schema: z.object({ user: User, csrfToken: z.string() }) }, 401: Err('wrong username or password'), 429: Err('too many failed attempts') },
      async handler({ req, res, body }) {
        // Reserved before the hash: an attempt counts from the start, so parallel ones cannot pass the limit.
        const attempt = ac.logins.reserve(body.username, req.socket.remoteAddress ?? '?');
        if (attempt.retryAfter > 0) {
          res.setHeader('Retry-After', String(attempt.retryAfter));
          throw new HttpError(429, 'rate_limited', `too many failed logins; try again in ${attempt.retryAfter} s`);
        }
        const user = await users.authenticate(body.username, body.password);
        if (!user) throw new HttpError(401, 'unauthorized', 'wrong username or password');
        attempt.succeeded();
        const s = users.createSession(user.id);
        ac.setSessionCookie(req, res, s.token);
        return { user, csrfToken: s.csrf };
      },
    }),
    route({
      method: 'post', path: '/api/auth/logout', summary: 'End this session', tags: ['auth'], auth: 'user',
      responses: { 200: { description: 'logged out', schema: Ok } },
      handler({ req, res, principal }) {
        const sid = cookie(req, SESSION_COOKIE);
        if (principal.via === 'session' && sid) users.endSession(sid);
        credentialsEnded();
        ac.setSessionCookie(req, res, null);
        return { ok: true as const };
      },
    }),
    route({
      method: 'get', path: '/api/auth/me', summary: 'Who am I: the user (or null), the CSRF token of the session, a presented share link', tags: ['auth'], auth: 'public',
      responses: { 200: { description: 'the principal', schema: z.object({ user: User.nullable(), csrfToken: z.string().nullable(), link: z.unknown().nullable() }) } },
      handler({ principal }) {
        return { user: principal.user, csrfToken: principal.csrf ?? null, link: principal.link ? { workspaceId: principal.link.workspaceId, scope: principal.link.scope } : null };
      },
    }),
  );

  // ---------------------------------------------------------------- users and tokens
  api.add(
    route({
      method: 'get', path: '/api/users', summary: 'All users (admins)', tags: ['users'], auth: 'admin',
      responses: { 200: { description: 'users', schema: z.object({ users: z.array(User) }) } },
      handler: () => ({ users: users.list() }),
    }),
    route({
      method: 'post', path: '/api/users', summary: 'Create a user (admins)', tags: ['users'], auth: 'admin',
      body: z.object({
        username: z.string().regex(USERNAME_RE, 'a username is 2-64 letters, digits, ".", "_" or "-"'),
        password: z.string().min(10).max(256), displayName: Name.optional(), role: z.enum(['user', 'admin']).default('user'),
      }).strict(),
      responses: { 201: { description: 'created', schema: User }, 409: Err('the username is taken') },
      async handler({ body, status }) {
        status(201);
        return users.create(body);
      },
    }),
    route({
      method: 'delete', path: '/api/users/:user', summary: 'Disable a user (admins): sessions and tokens end, what they made stays', tags: ['users'], auth: 'admin',
      params: z.object({ user: Id }).strict(),
      responses: { 200: { description: 'disabled', schema: Ok }, 404: Err('no such user') },
      handler({ principal, params }) {
        if (!users.get(params.user)) throw new HttpError(404, 'not_found', `no user ${params.user}`);
        if (params.user === principal.user!.id) throw new HttpError(400, 'bad_request', 'you cannot disable yourself');
        users.disable(params.user);
        credentialsEnded();
        return { ok: true as const };
      },
    }),
    route({
      method: 'put', path: '/api/auth/password', summary: 'Change my password: my other sessions and my API tokens end (not the one making the change)', tags: ['auth'], auth: 'user',
      body: z.object({ current: z.string().max(256), password: z.string().min(10).max(256) }).strict(),
      responses: { 200: { description: 'changed', schema: Ok }, 401: Err('wrong current password') },
      async handler({ req, principal, body }) {
        if (!await users.authenticate(principal.user!.username, body.current)) throw new HttpError(401, 'unauthorized', 'the current password is wrong');
        await users.setPassword(principal.user!.id, body.password, ac.credentials(req));
        credentialsEnded();
        return { ok: true as const };
      },
    }),
    route({
      method: 'get', path: '/api/tokens', summary: 'My API tokens (without their secrets)', tags: ['users'], auth: 'user',
      responses: { 200: { description: 'tokens', schema: z.object({ tokens: z.array(z.unknown()) }) } },
      handler: ({ principal }) => ({ tokens: users.tokens(principal.user!.id) }),
    }),
    route({
      method: 'post', path: '/api/tokens', summary: 'Create an API token (shown once) for scripts and the CLI', tags: ['users'], auth: 'user',
      body: z.object({ name: Name, expiresInDays: z.number().int().min(1).max(3650).optional() }).strict(),
      responses: { 201: { description: 'the token (Authorization: Bearer <token>)', schema: z.object({ id: z.string(), token: z.string(), name: z.string(), expires: z.number().nullable() }) } },
      handler({ principal, body, status }) {
        status(201);
        return users.createToken(principal.user!.id, body.name, body.expiresInDays);
      },
    }),
    route({
      method: 'delete', path: '/api/tokens/:token', summary: 'Revoke one of my API tokens', tags: ['users'], auth: 'user',
      params: z.object({ token: Id }).strict(),
      responses: { 200: { description: 'revoked', schema: Ok }, 404: Err('no such token') },
      handler({ principal, params }) {
        if (!users.revokeToken(principal.user!.id, params.token)) throw new HttpError(404, 'not_found', `no token ${params.token}`);
        credentialsEnded();
        return { ok: true as const };
      },
    }),
  );

  // ---------------------------------------------------------------- dataset rights
  const AclOut = z.object({ dataset: z.string(), owner: z.string().nullable(), public: z.boolean(), grants: z.array(z.object({ user: z.string(), level: z.string() })) });
  const DsParams = z.object({ id: DatasetId }).strict();
  api.add(
    route({
      method: 'get', path: '/api/datasets/:id/access', summary: 'Owner, public flag and grants of a dataset (its admins)', tags: ['datasets'], auth: 'user',
      params: DsParams, responses: { 200: { description: 'rights', schema: AclOut }, 404: Err('no such dataset (or not visible)') },
      handler({ principal, params }) {
        needDatasetAdmin(principal, params.id);
        return datasets.acl(params.id);
      },
    }),
    route({
      method: 'patch', path: '/api/datasets/:id/access', summary: 'Make a dataset public or private; change its owner (administrators)', tags: ['datasets'], auth: 'user',
      params: DsParams, body: z.object({ public: z.boolean().optional(), owner: Id.nullable().optional() }).strict(),
      responses: { 200: { description: 'rights', schema: AclOut }, 403: Err('not allowed'), 404: Err('no such dataset') },
      handler({ principal, params, body }) {
        needDatasetAdmin(principal, params.id);
        if (body.owner !== undefined && principal.user!.role !== 'admin') throw new HttpError(403, 'forbidden', 'only an administrator may change the owner of a dataset');
        const r = datasets.set(params.id, body);
        return r;
      },
    }),
    route({
      method: 'put', path: '/api/datasets/:id/grants/:user', summary: 'Give a user view, edit or admin rights on a dataset', tags: ['datasets'], auth: 'user',
      params: z.object({ id: DatasetId, user: Id }).strict(), body: z.object({ level: z.enum(['view', 'edit', 'admin']) }).strict(),
      responses: { 200: { description: 'rights', schema: AclOut }, 404: Err('no such dataset or user') },
      handler({ principal, params, body }) {
        needDatasetAdmin(principal, params.id);
        return datasets.grant(params.id, params.user, body.level, principal.user!.id);
      },
    }),
    route({
      method: 'delete', path: '/api/datasets/:id/grants/:user', summary: 'Take a user\'s grant on a dataset away', tags: ['datasets'], auth: 'user',
      params: z.object({ id: DatasetId, user: Id }).strict(),
      responses: { 200: { description: 'rights', schema: AclOut }, 404: Err('no such dataset') },
      handler({ principal, params }) {
        needDatasetAdmin(principal, params.id);
        return datasets.revoke(params.id, params.user);
      },
    }),
  );

  // ---------------------------------------------------------------- workspaces
  api.add(
    route({
      method: 'get', path: '/api/workspaces', summary: 'My workspaces (owned and joined)', tags: ['workspaces'], auth: 'user',
      responses: { 200: { description: 'workspaces', schema: z.object({ workspaces: z.array(Workspace) }) } },
      handler: ({ principal }) => ({ workspaces: ws.listFor(principal) }),
    }),
    route({
      method: 'post', path: '/api/workspaces', summary: 'Create a private workspace over datasets I may view', tags: ['workspaces'], auth: 'user',
      body: WorkspaceCreate,
      responses: { 201: { description: 'created', schema: Workspace }, 404: Err('a dataset is not visible') },
      handler({ principal, body, status }) {
        status(201);
        const out = ws.create(principal, body, canSee(principal));
        changed();
        return out;
      },
    }),
    route({
      method: 'get', path: '/api/workspaces/:id', summary: 'A workspace with its datasets and elements (owner, members, share links)', tags: ['workspaces'], auth: 'public',
      params: WsParams,
      responses: { 200: { description: 'the workspace; `changeSeq`: follow /events?since=changeSeq to miss nothing after this read', schema: Workspace.extend({ elements: z.array(Element), changeSeq: z.number() }) }, 404: Err('no such workspace (or not visible)') },
      handler({ principal, params }) {
        // One read transaction: the elements and the change sequence they correspond to.
        return ac.db.transaction(() => {
          const { ws: w, level } = ws.require(principal, params.id, 'view');
          return { ...w, level, elements: ws.elements(principal, params.id), changeSeq: ws.lastSeq() };
        })();
      },
    }),
    route({
      method: 'patch', path: '/api/workspaces/:id', summary: 'Rename (owner) or change the render configuration (editors); needs the current version', tags: ['workspaces'], auth: 'public',
      params: WsParams, body: WorkspacePatch,
      responses: { 200: { description: 'updated', schema: Workspace }, 409: Err('stale version: the current workspace is in error.current') },
      handler({ principal, params, body }) {
        const out = ws.update(principal, params.id, body);
        changed();
        return out;
      },
    }),
    route({
      method: 'delete', path: '/api/workspaces/:id', summary: 'Delete a workspace and everything in it (owner)', tags: ['workspaces'], auth: 'user',
      params: WsParams, responses: { 200: { description: 'deleted', schema: Ok } },
      handler({ principal, params }) {
        ws.delete(principal, params.id);
        changed();
        return { ok: true as const };
      },
    }),
    route({
      method: 'put', path: '/api/workspaces/:id/datasets/:dataset', summary: 'Add a dataset I may view to a workspace (owner)', tags: ['workspaces'], auth: 'user',
      params: z.object({ id: Id, dataset: DatasetId }).strict(), responses: { 200: { description: 'the workspace', schema: Workspace } },
      handler({ principal, params }) {
        const out = ws.addDataset(principal, params.id, params.dataset, canSee(principal));
        changed();
        return out;
      },
    }),
    route({
      method: 'delete', path: '/api/workspaces/:id/datasets/:dataset', summary: 'Remove a dataset from a workspace (owner)', tags: ['workspaces'], auth: 'user',
      params: z.object({ id: Id, dataset: DatasetId }).strict(), responses: { 200: { description: 'the workspace', schema: Workspace } },
      handler({ principal, params }) {
        const out = ws.removeDataset(principal, params.id, params.dataset);
        changed();
        return out;
      },
    }),
  );

  // ---------------------------------------------------------------- members
  const MemberParams = z.object({ id: Id, user: Id }).strict();
  api.add(
    route({
      method: 'get', path: '/api/workspaces/:id/members', summary: 'Members of a workspace and their level', tags: ['workspaces'], auth: 'public',
      params: WsParams, responses: { 200: { description: 'members', schema: z.object({ members: z.array(z.unknown()) }) } },
      handler: ({ principal, params }) => ({ members: ws.members(principal, params.id) }),
    }),
    route({
      method: 'put', path: '/api/workspaces/:id/members/:user', summary: 'Make a user a viewer or editor of a workspace (owner)', tags: ['workspaces'], auth: 'user',
      params: MemberParams, body: z.object({ level: z.enum(['view', 'edit']) }).strict(),
      responses: { 200: { description: 'done', schema: Ok }, 404: Err('no such workspace or user') },
      handler({ principal, params, body }) {
        ws.setMember(principal, params.id, params.user, body.level);
        changed();
        return { ok: true as const };
      },
    }),
    route({
      method: 'delete', path: '/api/workspaces/:id/members/:user', summary: 'Remove a member (owner), or leave a workspace (the member)', tags: ['workspaces'], auth: 'user',
      params: MemberParams, responses: { 200: { description: 'done', schema: Ok } },
      handler({ principal, params }) {
        ws.removeMember(principal, params.id, params.user);
        changed();
        return { ok: true as const };
      },
    }),
  );

  // ---------------------------------------------------------------- elements
  api.add(
    route({
      method: 'get', path: '/api/workspaces/:id/elements', summary: 'Annotations, measurements, selections and saved views of a workspace', tags: ['elements'], auth: 'public',
      params: WsParams, query: z.object({ kind: z.enum(ELEMENT_KINDS).optional() }).strict(),
      responses: { 200: { description: 'elements', schema: z.object({ elements: z.array(Element) }) } },
      handler: ({ principal, params, query }) => ({ elements: ws.elements(principal, params.id, query.kind) }),
    }),
    route({
      method: 'post', path: '/api/workspaces/:id/elements', summary: 'Add an element (editors); measurements get their result computed', tags: ['elements'], auth: 'public',
      params: WsParams, body: ElementCreate,
      responses: { 201: { description: 'created', schema: Element }, 400: Err('invalid element') },
      async handler({ principal, params, body, status }) {
        const { ws: w } = ws.require(principal, params.id, 'edit');
        const data = kindData(body.kind, body.data);
        const result = await measured(principal, w, body.kind, data);
        status(201);
        const out = ws.createElement(principal, params.id, body.kind, data, result);
        changed();
        return out;
      },
    }),
    route({
      method: 'get', path: '/api/workspaces/:id/elements/:element', summary: 'One element', tags: ['elements'], auth: 'public',
      params: ElParams, responses: { 200: { description: 'the element', schema: Element } },
      handler: ({ principal, params }) => ws.element(principal, params.id, params.element),
    }),
    route({
      method: 'put', path: '/api/workspaces/:id/elements/:element', summary: 'Replace an element\'s data; refused with 409 and the current element when its version moved on', tags: ['elements'], auth: 'public',
      params: ElParams, body: ElementUpdate,
      responses: { 200: { description: 'updated', schema: Element }, 409: Err('stale version: the current element is in error.current') },
      async handler({ principal, params, body }) {
        const { ws: w } = ws.require(principal, params.id, 'edit');
        const cur = ws.element(principal, params.id, params.element);
        const data = kindData(cur.kind, body.data);
        const result = await measured(principal, w, cur.kind, data);
        const out = ws.updateElement(principal, params.id, params.element, body.version, data, result);
        changed();
        return out;
      },
    }),
    route({
      method: 'delete', path: '/api/workspaces/:id/elements/:element', summary: 'Delete an element at a known version', tags: ['elements'], auth: 'public',
      params: ElParams, query: z.object({ version: z.coerce.number().int().positive() }).strict(),
      responses: { 200: { description: 'deleted', schema: Ok }, 409: Err('stale version') },
      handler({ principal, params, query }) {
        ws.deleteElement(principal, params.id, params.element, query.version);
        changed();
        return { ok: true as const };
      },
    }),
    route({
      method: 'get', path: '/api/workspaces/:id/events', summary: 'Server-sent events of every change in the workspace (resume with Last-Event-ID); the last event is access.ended when the credentials end', tags: ['elements'], auth: 'public',
      params: WsParams, query: z.object({ since: z.coerce.number().int().min(0).optional() }).strict(),
      responses: { 200: { description: 'text/event-stream of change events' } },
      handler({ req, res, principal, params, query }) {
        ws.require(principal, params.id, 'view');
        const lastHeader = Number(req.headers['last-event-id']);
        const from = Number.isInteger(lastHeader) && lastHeader >= 0 ? lastHeader : query.since ?? ws.lastSeq();
        ac.streams.serve(req, res, principal, params.id, from);
        return undefined;
      },
    }),
  );

  // ---------------------------------------------------------------- share links
  const LinkOut = z.object({ id: z.string(), workspaceId: z.string(), scope: z.enum(['view', 'edit']), created: z.string(), createdBy: z.string(), expires: z.number().nullable(), revoked: z.boolean() });
  api.add(
    route({
      method: 'get', path: '/api/workspaces/:id/links', summary: 'Share links of a workspace (owner; without their tokens)', tags: ['sharing'], auth: 'user',
      params: WsParams, responses: { 200: { description: 'links', schema: z.object({ links: z.array(LinkOut) }) } },
      handler: ({ principal, params }) => ({ links: ws.links(principal, params.id) }),
    }),
    route({
      method: 'post', path: '/api/workspaces/:id/links', summary: 'Create a share link: view shows the workspace, edit joins it; optional expiry', tags: ['sharing'], auth: 'user',
      params: WsParams, body: z.object({ scope: z.enum(['view', 'edit']), expiresInDays: z.number().int().min(1).max(3650).optional() }).strict(),
      responses: { 201: { description: 'the link; its token is shown only now', schema: LinkOut.extend({ token: z.string(), url: z.string() }) } },
      handler({ principal, params, body, status }) {
        status(201);
        const l = ws.createLink(principal, params.id, body.scope, body.expiresInDays);
        return { ...l, url: `/#share=${l.token}` };
      },
    }),
    route({
      method: 'delete', path: '/api/workspaces/:id/links/:link', summary: 'Revoke a share link (owner); members who joined through it lose the membership', tags: ['sharing'], auth: 'user',
      params: z.object({ id: Id, link: Id }).strict(), responses: { 200: { description: 'revoked', schema: Ok } },
      handler({ principal, params }) {
        ws.revokeLink(principal, params.id, params.link);
        changed();
        credentialsEnded();
        return { ok: true as const };
      },
    }),
    route({
      method: 'post', path: '/api/share/open', summary: 'Open a share link: the workspace it shows; an edit link also makes a logged-in user a member', tags: ['sharing'], auth: 'public',
      body: z.object({ token: z.string().max(200) }).strict(),
      responses: { 200: { description: 'the workspace and the link\'s scope', schema: z.object({ workspace: Workspace, scope: z.enum(['view', 'edit']), joined: z.boolean() }) }, 404: Err('unknown, expired or revoked link') },
      handler({ principal, body }) {
        const l = ws.resolveLink(body.token);
        if (!l) throw new HttpError(404, 'not_found', 'this link is unknown, expired or revoked');
        const joined = principal.user ? ws.join(principal.user.id, l) : false;
        if (joined) changed();
        const p: Principal = { ...principal, link: { id: l.id, workspaceId: l.workspaceId, scope: l.scope, createdBy: l.createdBy } };
        return { workspace: ws.require(p, l.workspaceId, 'view').ws, scope: l.scope, joined };
      },
    }),
    route({
      method: 'get', path: '/api/openapi.json', summary: 'This document', tags: ['meta'], auth: 'public',
      responses: { 200: { description: 'OpenAPI 3.1' } },
      handler: () => api.openapi({
        title: 'Vantage API', version: '1',
        description: 'Tiles, users, dataset rights, workspaces, elements and share links. Errors: { error: { code, message } }. OGC API - Processes: /processes, /jobs.',
      }, ac.opts.documentedRoutes),
    }),
  );
  return api;
}
