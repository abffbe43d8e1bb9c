/**
 * Sharing a workspace (its owner): view or edit links with an optional expiry, copied to the clipboard; the
 * list of links, each revocable. A link's token is shown only when it is made (the server keeps a hash).
 */
import { openDialog, toast } from './dialog.ts';
import { button, field, h } from './dom.ts';
import { api } from './session.ts';
import type { AppContext, Workspace } from './types.ts';

interface Link { id: string; scope: 'view' | 'edit'; created: string; expires: number | null; revoked: boolean }

/** The full address of a share link, for this server and this page. */
export const shareUrl = (token: string): string => `${location.origin}${location.pathname}#share=${token}`;

async function copy(text: string): Promise<boolean> {
  try { await navigator.clipboard.writeText(text); return true; } catch { return false; }
}

export function shareDialog(_ctx: AppContext, ws: Workspace): void {
  const scope = h('select', { id: 'share-scope' }, h('option', { value: 'view', textContent: 'View: sees the workspace' }), h('option', { value: 'edit', textContent: 'Edit: joins the workspace as editor' }));
  const days = h('input', { id: 'share-days', type: 'number', min: '1', max: '3650', step: '1', placeholder: 'never' });
  const made = h('div', { className: 'vt-made', id: 'share-made' });
  const list = h('ul', { className: 'vt-links', id: 'share-links' });
  const base = `/api/workspaces/${ws.id}/links`;
  const dlg = openDialog({
    title: `Share “${ws.name}”`, id: 'share-dialog',
    body: h('div', { className: 'vt-form' },
      h('div', { className: 'vt-inline' }, field('Link', scope), field('Expires after (days)', days, 'empty: never'),
        button('Create link', () => void create(), { id: 'share-create', className: 'primary' })),
      made, h('h3', { textContent: 'Links' }), list),
    actions: [{ label: 'Close' }],
  });
  async function load(): Promise<void> {
    try {
      const { links } = await api<{ links: Link[] }>(base);
      list.replaceChildren(...links.filter((l) => !l.revoked).map((l) => h('li', { dataset: { id: l.id } },
        h('span', { textContent: `${l.scope} link, made ${new Date(l.created).toLocaleString()}${l.expires ? `, expires ${new Date(l.expires).toLocaleDateString()}` : ''}` }),
        button('Revoke', () => void revoke(l.id), { className: 'vt-small danger' }))));
      if (!list.children.length) list.append(h('li', { className: 'vt-note', textContent: 'No links.' }));
    } catch (e) { dlg.message((e as Error).message); }
  }
  async function create(): Promise<void> {
    const body: Record<string, unknown> = { scope: scope.value };
    if (days.value.trim()) {
      const n = Number(days.value);
      if (!Number.isInteger(n) || n < 1 || n > 3650) { dlg.message('The expiry is a whole number of days, 1 to 3650.'); return; }
      body.expiresInDays = n;
    }
    try {
      const l = await api<{ token: string }>(base, { method: 'POST', body });
      const url = shareUrl(l.token);
      const input = h('input', { id: 'share-url', value: url, readOnly: true });
      const copied = await copy(url);
      made.replaceChildren(h('p', { textContent: copied ? 'Copied to the clipboard. Only now is the link shown: keep it.' : 'Copy the link now: it is shown only once.' }),
        h('div', { className: 'vt-row' }, input, button('Copy', async () => { toast((await copy(url)) ? 'Copied' : 'Select the link and copy it'); input.select(); })));
      input.select();
      dlg.message(null);
      await load();
    } catch (e) { dlg.message((e as Error).message); }
  }
  async function revoke(id: string): Promise<void> {
    try {
      await api(`${base}/${id}`, { method: 'DELETE' });
      toast('Link revoked');
      await load();
    } catch (e) { dlg.message((e as Error).message); }
  }
  void load();
}
