/** Administrators' user list: create users (with a role), change another user's role, disable them. */
import { confirmDialog, openDialog, toast } from './dialog.ts';
import { button, field, h } from './dom.ts';
import { api, session, type User } from './session.ts';

export function usersDialog(): void {
  const list = h('tbody');
  const table = h('table', { className: 'vt-table', id: 'users-table' },
    h('thead', {}, h('tr', {}, h('th', { textContent: 'Username' }), h('th', { textContent: 'Name' }), h('th', { textContent: 'Role' }), h('th'))), list);
  const username = h('input', { id: 'nu-name', autocomplete: 'off' });
  const display = h('input', { id: 'nu-display', autocomplete: 'off' });
  const password = h('input', { id: 'nu-password', type: 'password', autocomplete: 'new-password' });
  const role = h('select', { id: 'nu-role' }, h('option', { value: 'user', textContent: 'user' }), h('option', { value: 'admin', textContent: 'administrator' }));
  const form = h('div', { className: 'vt-form vt-inline' }, field('Username', username), field('Display name', display), field('Password', password, 'at least 10 characters'), field('Role', role));
  const d = openDialog({
    title: 'Users', id: 'users-dialog', wide: true,
    body: h('div', {}, table, h('h3', { textContent: 'New user' }), form),
    actions: [
      { label: 'Close' },
      {
        label: 'Create user', primary: true, id: 'nu-create',
        async run() {
          const body: Record<string, unknown> = { username: username.value.trim(), password: password.value, role: role.value };
          if (display.value.trim()) body.displayName = display.value.trim();
          const u = await api<User>('/api/users', { method: 'POST', body });
          toast(`User ${u.username} created`);
          username.value = display.value = password.value = '';
          await load();
          return false;
        },
      },
    ],
  });
  async function load(): Promise<void> {
    try {
      const { users } = await api<{ users: (User & { disabled?: boolean })[] }>('/api/users');
      list.replaceChildren(...users.map((u) => {
        const self = u.id === session.user?.id;
        const disable = button('Disable', async () => {
          if (!await confirmDialog('Disable user', `Disable ${u.username}? Their sessions and tokens end; what they made stays.`, 'Disable')) return;
          try { await api(`/api/users/${encodeURIComponent(u.id)}`, { method: 'DELETE' }); toast(`${u.username} disabled`); await load(); } catch (e) { d.message((e as Error).message); }
        }, { disabled: self || !!u.disabled, title: self ? 'you cannot disable yourself' : '' });
        const roleSel = h('select', { className: 'vt-role', disabled: self, title: self ? 'you cannot change your own role' : '' },
          h('option', { value: 'user', textContent: 'user' }), h('option', { value: 'admin', textContent: 'administrator' }));
        roleSel.value = u.role;
        roleSel.setAttribute('aria-label', `Role of ${u.username}`);
        roleSel.onchange = async () => {
          try {
            await api(`/api/users/${encodeURIComponent(u.id)}/role`, { method: 'PUT', body: { role: roleSel.value } });
            toast(`${u.username} is now ${roleSel.value === 'admin' ? 'an administrator' : 'a user'}`);
          } catch (e) { roleSel.value = u.role; d.message((e as Error).message); }
        };
        return h('tr', { dataset: { user: u.username } }, h('td', { textContent: u.username }), h('td', { textContent: u.displayName }),
          h('td', {}, roleSel), h('td', {}, disable));
      }));
    } catch (e) { d.message((e as Error).message); }
  }
  void load();
}
