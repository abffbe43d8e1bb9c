/**
 * Rights of a dataset (its owner and admins): public or private, and per-user grants. A grant names the
 * user by username (GET /api/users/by-name/:username gives the id the grant route takes); the rights answer
 * names the owner and the grantees.
 */
import { openDialog, toast } from './dialog.ts';
import { button, field, h } from './dom.ts';
import { ApiError, api } from './session.ts';
import type { DatasetItem } from './types.ts';

interface Acl { dataset: string; owner: string | null; ownerName?: string | null; public: boolean; grants: { user: string; username?: string | null; level: string }[] }

export function rightsDialog(d: DatasetItem): void {
  const pub = h('input', { type: 'checkbox', id: 'rights-public' });
  const grants = h('ul', { className: 'vt-grants', id: 'rights-grants' });
  const owner = h('p', { className: 'vt-note', id: 'rights-owner' });
  const level = h('select', { id: 'grant-level' }, ...['view', 'edit', 'admin'].map((l) => h('option', { value: l, textContent: l })));
  const who = h('input', { id: 'grant-user', placeholder: 'username', autocomplete: 'off' });
  const dlg = openDialog({
    title: `Rights of “${d.name}”`, id: 'rights-dialog',
    body: h('div', { className: 'vt-form' },
      owner,
      h('label', { className: 'vt-check' }, pub, 'Public: everyone may view it, signed in or not'),
      h('h3', { textContent: 'Users with access' }), grants,
      h('div', { className: 'vt-inline' }, field('User', who), field('Level', level),
        button('Grant', () => void grant(), { id: 'grant-add' }))),
    actions: [{ label: 'Close' }],
  });
  const show = (acl: Acl) => {
    pub.checked = acl.public;
    owner.textContent = `Owner: ${acl.ownerName ?? acl.owner ?? 'nobody'}`;
    grants.replaceChildren(...acl.grants.map((g) => h('li', { dataset: { user: g.username ?? g.user } }, `${g.username ?? g.user}: ${g.level} `,
      button('Remove', () => void revoke(g.user), { className: 'vt-small', title: `take ${g.username ?? g.user}'s rights away` }))));
    if (!acl.grants.length) grants.append(h('li', { className: 'vt-note', textContent: 'Nobody else.' }));
  };
  const url = `/api/datasets/${encodeURIComponent(d.id)}`;
  const act = async (f: () => Promise<Acl>) => { try { show(await f()); dlg.message(null); } catch (e) { dlg.message((e as Error).message); } };
  const grant = () => act(async () => {
    const name = who.value.trim();
    if (!name) throw new Error('Type the username of the person to give access.');
    let id: string;
    try {
      id = (await api<{ id: string }>(`/api/users/by-name/${encodeURIComponent(name)}`)).id;
    } catch (e) {
      if (e instanceof ApiError && (e.status === 404 || e.status === 400)) throw new Error(`There is no user named “${name}”.`);
      throw e;
    }
    const r = await api<Acl>(`${url}/grants/${encodeURIComponent(id)}`, { method: 'PUT', body: { level: level.value } });
    who.value = '';
    return r;
  });
  const revoke = (u: string) => act(() => api<Acl>(`${url}/grants/${encodeURIComponent(u)}`, { method: 'DELETE' }));
  pub.onchange = () => void act(async () => {
    const r = await api<Acl>(`${url}/access`, { method: 'PATCH', body: { public: pub.checked } });
    toast(r.public ? `${d.name} is public` : `${d.name} is private`);
    return r;
  });
  void act(() => api<Acl>(`${url}/access`));
}
