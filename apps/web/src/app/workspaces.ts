/** The library's workspace column: create, open, rename, delete, share; the datasets of each (add in the cards, remove here). */
import { confirmDialog, openDialog, toast } from './dialog.ts';
import { button, field, h } from './dom.ts';
import { api, isAdmin, session } from './session.ts';
import { shareDialog } from './share.ts';
import type { AppContext, DatasetItem, Workspace } from './types.ts';

export class WorkspaceList {
  list: Workspace[] = [];
  readonly root = h('aside', { className: 'vt-lib-ws', id: 'workspaces' });
  private readonly items = h('ul', { className: 'vt-ws-list', id: 'workspace-list' });
  private readonly name = h('input', { id: 'ws-new-name', placeholder: 'New workspace', autocomplete: 'off' });

  constructor(private readonly ctx: AppContext, private readonly datasets: () => DatasetItem[]) {
    this.name.setAttribute('aria-label', 'Name of the new workspace');
    const create = button('Create', () => void this.create(), { id: 'ws-create' });
    this.name.onkeydown = (e) => { if (e.key === 'Enter') void this.create(); };
    this.root.append(h('h2', { textContent: 'Workspaces' }), h('div', { className: 'vt-row' }, this.name, create), this.items);
  }

  async load(): Promise<void> {
    this.root.hidden = !session.user;
    if (!session.user) { this.list = []; return; }
    try {
      this.list = (await api<{ workspaces: Workspace[] }>('/api/workspaces')).workspaces;
    } catch (e) {
      toast(`Could not load the workspaces: ${(e as Error).message}`, 'error');
    }
    this.render();
  }

  private async create(): Promise<void> {
    const name = this.name.value.trim();
    if (!name) { toast('Give the workspace a name', 'error'); this.name.focus(); return; }
    try {
      await api<Workspace>('/api/workspaces', { method: 'POST', body: { name } });
      this.name.value = '';
      toast(`Workspace ${name} created`);
      await this.load();
    } catch (e) { toast((e as Error).message, 'error'); }
  }

  private render(): void {
    const names = new Map(this.datasets().map((d) => [d.id, d.name]));
    this.items.replaceChildren(...this.list.map((w) => {
      const owner = w.ownerId === session.user?.id || isAdmin();
      const ds = h('ul', { className: 'vt-ws-datasets' }, ...w.datasets.map((id) => h('li', { dataset: { dataset: id } },
        h('span', { textContent: names.get(id) ?? id }),
        owner ? button('Remove', () => void this.removeDataset(w, id), { className: 'vt-small', title: `remove ${names.get(id) ?? id} from ${w.name}` }) : null)));
      if (!w.datasets.length) ds.append(h('li', { className: 'vt-note', textContent: 'No datasets yet: “Add to workspace” on a card.' }));
      return h('li', { className: 'vt-ws-item', dataset: { id: w.id } },
        h('div', { className: 'vt-row' },
          h('b', { textContent: w.name }),
          h('span', { className: 'vt-note', textContent: owner ? '' : `(${w.level ?? 'member'})` })),
        ds,
        h('div', { className: 'vt-row' },
          button('Open', () => this.ctx.openWorkspace(w.id), { className: 'primary vt-ws-open', disabled: !w.datasets.length }),
          owner ? button('Rename', () => this.rename(w), { className: 'vt-ws-rename' }) : null,
          owner ? button('Share', () => shareDialog(this.ctx, w), { className: 'vt-ws-share' }) : null,
          owner ? button('Delete', () => void this.remove(w), { className: 'vt-ws-delete danger' }) : null));
    }));
    if (!this.list.length) this.items.append(h('li', { className: 'vt-note', textContent: 'No workspaces yet.' }));
  }

  private async removeDataset(w: Workspace, id: string): Promise<void> {
    try {
      await api(`/api/workspaces/${w.id}/datasets/${encodeURIComponent(id)}`, { method: 'DELETE' });
      await this.load();
    } catch (e) { toast((e as Error).message, 'error'); }
  }

  private rename(w: Workspace): void {
    const name = h('input', { id: 'ws-rename-input', value: w.name });
    openDialog({
      title: 'Rename workspace', id: 'ws-rename-dialog',
      body: h('div', { className: 'vt-form' }, field('Name', name)),
      actions: [{ label: 'Cancel' }, {
        label: 'Rename', primary: true, id: 'ws-rename-submit',
        run: async () => {
          // Compare-and-set on the version we showed: a rename by someone else in between is a 409, said plainly.
          try {
            await api(`/api/workspaces/${w.id}`, { method: 'PATCH', body: { version: w.version, name: name.value.trim() } });
          } catch (e) {
            if ((e as { status?: number }).status === 409) { await this.load(); throw new Error('The workspace was changed meanwhile; the list now shows the current one. Try again.'); }
            throw e;
          }
          await this.load();
          this.ctx.refresh();
        },
      }],
    });
  }

  private async remove(w: Workspace): Promise<void> {
    if (!await confirmDialog('Delete workspace', `Delete the workspace “${w.name}” with its annotations, measurements and share links? The datasets stay.`)) return;
    try {
      await api(`/api/workspaces/${w.id}`, { method: 'DELETE' });
      toast(`Workspace ${w.name} deleted`);
      await this.load();
    } catch (e) { toast((e as Error).message, 'error'); }
  }
}
