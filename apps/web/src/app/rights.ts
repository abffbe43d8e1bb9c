/**
 * Rights of a dataset (its owner and admins): public or private, and per-user grants. Administrators pick
 * users by name (GET /api/users); other owners type the user's id, since the API lists users to
 * administrators only.
 */
import { openDialog, toast } from './dialog.ts';
import { button, field, h } from './dom.ts';
import { api, isAdmin, type User } from './session.ts';
import type { DatasetItem } from './types.ts';

interface Acl { dataset: string; owner: string | null; public: boolean; grants: { user: string; level: string }[] }

export function rightsDialog(d: DatasetItem): void {
  const pub = h('input', { type: 'checkbox', id: 'rights-public' });
  const grants = h('ul', { className: 'vt-grants', id: 'rights-grants' });
  const owner = h('p', { className: 'vt-note' });
  const level = h('select', { id: 'grant-level' }, ...['view', 'edit', 'admin'].map((l) => h('option', { value: l, textContent: l })));
  const who: HTMLInputElement | HTMLSelectElement = isAdmin() ? h('select', { id: 'grant-user' }) : h('input', { id: 'grant-user', placeholder: 'user id' });
  let users: User[] = [];
  const nameOf = (id: string | null) => (id ? users.find((u) => u.id === id)?.username ?? id : 'nobody');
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
    owner.textContent = `Owner: ${nameOf(acl.owner)}`;
    grants.replaceChildren(...acl.grants.map((g) => h('li', { dataset: { user: g.user } }, `${nameOf(g.user)}: ${g.level} `,
      button('Remove', () => void revoke(g.user), { className: 'vt-small' }))));
    if (!acl.grants.length) grants.append(h('li', { className: 'vt-note', textContent: 'Nobody else.' }));
  };
  const url = `/api/datasets/${encodeURIComponent(d.id)}`;
  const act = async (f: () => Promise<Acl>) => { try { show(await f()); dlg.message(null); } catch (e) { dlg.message((e as Error).message); } };
  const grant = () => act(() => {
    const u = who.value.trim();
    if (!u) throw new Error('Choose a user.');
    return api<Acl>(`${url}/grants/${encodeURIComponent(u)}`, { method: 'PUT', body: { level: level.value } });
  });
  const revoke = (u: string) => act(() => api<Acl>(`${url}/grants/${encodeURIComponent(u)}`, { method: 'DELETE' }));
  pub.onchange = () => void act(async () => {
    const r = await api<Acl>(`${url}/access`, { method: 'PATCH', body: { public: pub.checked } });
    toast(r.public ? `${d.name} is public` : `${d.name} is private`);
    return r;
  });
  void (async () => {
    if (isAdmin()) {
      try {
        users = (await api<{ users: User[] }>('/api/users')).users;
        (who as HTMLSelectElement).append(...users.map((u) => h('option', { value: u.id, textContent: u.username })));
      } catch { /* the grants still show, by id */ }
    }
    await act(() => api<Acl>(`${url}/access`));
  })();
}
