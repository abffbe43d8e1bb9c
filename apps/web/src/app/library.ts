/**
 * The library page (#library): the datasets the user may see as cards (thumbnail, name, points, area, CRS,
 * owner, size), a search box and a sort; the user's workspaces beside them (workspaces.ts).
 */
import { openDialog, toast } from './dialog.ts';
import { area, button, bytes, count, field, h } from './dom.ts';
import { processesDialog } from './processes.ts';
import { rightsDialog } from './rights.ts';
import { api, isAdmin, session } from './session.ts';
import type { AppContext, DatasetItem, Workspace } from './types.ts';
import { uploadDialog } from './upload.ts';
import { WorkspaceList } from './workspaces.ts';

const SORTS = { name: 'Name', date: 'Newest', points: 'Points', size: 'Size' } as const;
type SortKey = keyof typeof SORTS;

export function crsLabel(c: DatasetItem['crs']): string {
  if (!c) return 'no CRS';
  if (typeof c === 'string') return c;
  if (c.name) return c.name;
  if (c.epsg) return `EPSG:${c.epsg}`;
  if (c.wkt) return (/^\s*\w+\[\s*"([^"]+)"/.exec(c.wkt)?.[1]) ?? 'WKT';
  return 'no CRS';
}

const pointsOf = (d: DatasetItem) => d.points ?? d.pointCount;
/** The covered area as the server measured it at ingest (null: unknown, e.g. a store from before). */
const areaOf = (d: DatasetItem) => d.areaM2 ?? null;

function sorted(list: DatasetItem[], key: SortKey): DatasetItem[] {
  const by: Record<SortKey, (a: DatasetItem, b: DatasetItem) => number> = {
    name: (a, b) => a.name.localeCompare(b.name),
    date: (a, b) => String(b.createdAt ?? '').localeCompare(String(a.createdAt ?? '')),
    points: (a, b) => pointsOf(b) - pointsOf(a),
    size: (a, b) => (b.bytes ?? 0) - (a.bytes ?? 0),
  };
  return [...list].sort((a, b) => by[key](a, b) || a.name.localeCompare(b.name));
}

export class LibraryPage {
  readonly root: HTMLElement;
  private datasets: DatasetItem[] = [];
  private readonly cards = h('div', { className: 'vt-cards', id: 'dataset-cards' });
  private readonly search = h('input', { type: 'search', id: 'lib-search', placeholder: 'Search datasets', autocomplete: 'off' });
  private readonly sort = h('select', { id: 'lib-sort' });
  private readonly status = h('p', { className: 'vt-note', id: 'lib-status' });
  private readonly workspaces: WorkspaceList;
  private loading: Promise<void> | null = null;

  constructor(private readonly ctx: AppContext) {
    for (const [k, v] of Object.entries(SORTS)) this.sort.append(h('option', { value: k, textContent: v }));
    this.search.setAttribute('aria-label', 'Search datasets');
    this.sort.setAttribute('aria-label', 'Sort datasets by');
    this.search.oninput = () => this.render();
    this.sort.onchange = () => this.render();
    this.workspaces = new WorkspaceList(ctx, () => this.datasets);
    const upload = button('Upload', () => uploadDialog(ctx), { id: 'lib-upload', className: 'primary' });
    this.root = h('main', { className: 'vt-page', id: 'library', hidden: true },
      h('section', { className: 'vt-lib-main' },
        h('div', { className: 'vt-lib-head' }, h('h1', { textContent: 'Library' }), this.search, field('Sort', this.sort), upload),
        this.status, this.cards),
      this.workspaces.root);
    ctx.root.append(this.root);
  }

  get shown(): boolean { return !this.root.hidden; }

  show(): void {
    this.root.hidden = false;
    document.title = 'Library – Vantage';
    void this.load();
  }

  hide(): void { this.root.hidden = true; }

  /** Fetch the datasets and workspaces again (after an upload, a sign-in, a change of rights). */
  load(): Promise<void> {
    this.loading ??= (async () => {
      try {
        const r = await api<{ datasets: DatasetItem[] }>('/api/datasets');
        this.datasets = r.datasets;
        this.status.textContent = '';
      } catch (e) {
        this.status.textContent = `Could not load the datasets: ${(e as Error).message}`;
      }
      this.render();
      await this.workspaces.load();
    })().finally(() => { this.loading = null; });
    return this.loading;
  }

  private render(): void {
    const q = this.search.value.trim().toLowerCase();
    const list = sorted(this.datasets, this.sort.value as SortKey)
      .filter((d) => !q || d.name.toLowerCase().includes(q) || d.id.includes(q) || crsLabel(d.crs).toLowerCase().includes(q) || String(d.ownerName ?? '').toLowerCase().includes(q));
    this.cards.replaceChildren(...list.map((d) => this.card(d)));
    if (!this.datasets.length && !this.status.textContent) {
      this.status.textContent = session.user ? 'No datasets yet: upload a LAS or LAZ file.' : 'No public datasets. Sign in to see yours.';
    } else if (this.datasets.length && !list.length) this.status.textContent = `No dataset matches “${this.search.value}”.`;
    else if (this.datasets.length) this.status.textContent = '';
  }

  private card(d: DatasetItem): HTMLElement {
    const thumb = d.thumbnail
      ? h('img', { className: 'vt-thumb', src: d.thumbnail, alt: `Top view of ${d.name}`, loading: 'lazy' })
      : h('div', { className: 'vt-thumb none', textContent: 'no preview' });
    const facts: [string, string][] = [['Points', count(pointsOf(d))], ['Area', area(areaOf(d))], ['CRS', crsLabel(d.crs)], ['Size', bytes(d.bytes)]];
    // A dataset nobody owns (ingested from the CLI) has no owner to show: its badge says who may see it.
    if (d.owner) facts.push(['Owner', d.ownerName ?? d.owner]);
    if (d.createdAt) facts.push(['Added', new Date(d.createdAt).toLocaleDateString()]);
    const dl = h('dl');
    for (const [k, v] of facts) dl.append(h('dt', { textContent: k }), h('dd', { textContent: v }));
    const u = session.user;
    const mine = !!u && (isAdmin() || d.owner === u.id);
    const open = button('Open', () => this.ctx.openDataset(d.id), { className: 'primary vt-open' });
    const link = h('a', { href: `#ds=${encodeURIComponent(d.id)}`, className: 'vt-thumb-link', title: `Open ${d.name}` }, thumb);
    link.onclick = (e) => { e.preventDefault(); this.ctx.openDataset(d.id); };
    return h('article', { className: 'vt-card', dataset: { id: d.id } },
      link,
      h('h3', { textContent: d.name, title: d.id }), visibilityBadge(d), dl,
      h('div', { className: 'vt-card-actions' }, open,
        u ? button('Add to workspace', () => this.addToWorkspace(d), { className: 'vt-add-ws' }) : null,
        u ? button('Process', () => processesDialog(this.ctx, d.id), { className: 'vt-process' }) : null,
        mine ? button('Rights', () => rightsDialog(d), { className: 'vt-rights' }) : null));
  }

  private addToWorkspace(d: DatasetItem): void {
    const own = this.workspaces.list.filter((w) => w.ownerId === session.user?.id || isAdmin());
    const select = h('select', { id: 'add-ws-select' }, ...own.map((w) => h('option', { value: w.id, textContent: w.name })),
      h('option', { value: '', textContent: 'New workspace…' }));
    const name = h('input', { id: 'add-ws-name', placeholder: 'Name of the new workspace', value: d.name });
    const nameField = field('New workspace', name);
    nameField.hidden = own.length > 0;
    select.onchange = () => (nameField.hidden = select.value !== '');
    openDialog({
      title: `Add “${d.name}” to a workspace`, id: 'add-ws-dialog',
      body: h('div', { className: 'vt-form' }, field('Workspace', select), nameField),
      actions: [{ label: 'Cancel' }, {
        label: 'Add', primary: true, id: 'add-ws-submit',
        run: async () => {
          let ws: Workspace;
          if (select.value) ws = await api<Workspace>(`/api/workspaces/${select.value}/datasets/${encodeURIComponent(d.id)}`, { method: 'PUT' });
          else ws = await api<Workspace>('/api/workspaces', { method: 'POST', body: { name: name.value.trim(), datasets: [d.id] } });
          toast(`Added to ${ws.name}`);
          await this.workspaces.load();
        },
      }],
    });
  }
}

/** "Public" (anyone may view it, signed in or not) or "Private" (owner, grants, admins); none from an older server. */
function visibilityBadge(d: DatasetItem): HTMLElement | null {
  if (d.public === undefined) return null;
  return h('span', {
    className: `vt-badge ${d.public ? 'public' : 'private'}`, textContent: d.public ? 'Public' : 'Private',
    title: d.public ? 'Anyone may view this dataset, signed in or not' : 'Only its owner, the people given rights and administrators see it',
  });
}
