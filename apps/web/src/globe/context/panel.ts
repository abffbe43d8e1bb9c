/**
 * The context layers panel of the globe: the workspace's layers (show / hide, opacity, remove, each with
 * its status), a form to add a WMS / WMTS / XYZ / GeoJSON / KML / 3D Tiles layer by URL, and an upload of a
 * GeoJSON or KML file (stored by the server, then drawn from its URL). Changes are saved into the workspace's
 * render configuration (PATCH with its version); a version conflict is applied again on the current
 * workspace once, then reported. Read-only users may show, hide and fade layers for themselves (not saved).
 * User text is always set as textContent.
 */
import { button, field, h } from '../../app/dom.ts';
import { api, ApiError } from '../../app/session.ts';
import type { ContextLayers } from './layers.ts';
import { KIND_LABELS, layersOf, type ContextLayer, type ContextLayerKind, type WorkspaceLike } from './types.ts';
import './context.css';

export interface ContextPanelContext {
  workspace: () => WorkspaceLike | null;
  canEdit: () => boolean;
  layers: ContextLayers;
  onSaved?: (ws: WorkspaceLike) => void;
}

/** The server's limit (packages/access context files): refused here before sending 20 MiB for nothing. */
const MAX_UPLOAD = 20 * 1024 * 1024;
const KINDS = Object.keys(KIND_LABELS) as ContextLayerKind[];
type Override = Partial<Pick<ContextLayer, 'visible' | 'opacity'>>;

const newLayerId = () => `l${Date.now().toString(36)}${Math.random().toString(36).slice(2, 6)}`;
/** "body.renderConfig.contextLayers.3.url: …" → "url: …": the field, without the request's anatomy. */
const plain = (m: string) => m.replace(/body\.renderConfig\.contextLayers\.\d+\./g, '').replace(/body\.renderConfig\.contextLayers: /g, '');
const typeOfFile = (f: File): string => (/\.kml$/i.test(f.name) || /kml|xml/.test(f.type) ? 'application/vnd.google-earth.kml+xml' : 'application/geo+json');

export function mountContextPanel(host: HTMLElement, ctx: ContextPanelContext): () => void {
  let saved: WorkspaceLike | null = null;
  const overrides = new Map<string, Override>();
  let busy = false;
  /** The newest workspace known: the app's, or the one this panel saved last. */
  const current = (): WorkspaceLike | null => {
    const w = ctx.workspace();
    if (saved && w && saved.id === w.id && saved.version > w.version) return saved;
    return w;
  };
  const effective = (ls: ContextLayer[]) => ls.map((l) => ({ ...l, ...overrides.get(l.id) }));

  const list = h('ul', { className: 'vt-context-list', id: 'context-layers' });
  const msg = h('p', { className: 'vt-context-msg', id: 'context-message', attrs: { role: 'alert' } });
  // Classes of its own (vt-context-error, not .error: style.css positions that one over the view).
  const say = (text: string | null, kind: 'error' | 'info' = 'error') => { msg.textContent = text ?? ''; msg.className = `vt-context-msg${text ? ` vt-context-${kind}` : ''}`; };

  // --- the add form
  const kind = h('select', { id: 'context-kind' }, ...KINDS.map((k) => h('option', { value: k, textContent: KIND_LABELS[k] })));
  const name = h('input', { id: 'context-name', placeholder: 'Name', autocomplete: 'off', maxLength: 200 });
  const url = h('input', { id: 'context-url', placeholder: 'https://… or /api/…', autocomplete: 'off', type: 'url' });
  const wmsLayers = h('input', { id: 'context-wms-layers', placeholder: 'layer1,layer2', autocomplete: 'off' });
  const wmtsLayer = h('input', { id: 'context-wmts-layer', autocomplete: 'off' });
  const wmtsStyle = h('input', { id: 'context-wmts-style', placeholder: 'default', autocomplete: 'off' });
  const wmtsMatrix = h('input', { id: 'context-wmts-matrix', placeholder: 'e.g. EPSG:3857', autocomplete: 'off' });
  const format = h('input', { id: 'context-format', placeholder: 'image/png', autocomplete: 'off' });
  const wmsBox = h('div', { className: 'vt-context-kind-fields' }, field('WMS layers', wmsLayers));
  const wmtsBox = h('div', { className: 'vt-context-kind-fields' }, field('Layer', wmtsLayer), field('Style', wmtsStyle), field('Tile matrix set', wmtsMatrix));
  const formatBox = field('Image format', format);
  const hint = h('small', { className: 'vt-note', id: 'context-url-hint' });
  const kindChanged = () => {
    const k = kind.value as ContextLayerKind;
    wmsBox.hidden = k !== 'wms';
    wmtsBox.hidden = k !== 'wmts';
    formatBox.hidden = k !== 'wms' && k !== 'wmts';
    hint.textContent = k === 'xyz' ? 'With {z}, {x} and {y} in the URL.' : k === '3dtiles' ? 'The URL of a tileset.json.' : k === 'wms' || k === 'wmts' ? 'The service URL.' : 'The URL of the file (the server must allow this site: CORS).';
  };
  kind.onchange = kindChanged;
  kindChanged();
  const add = button('Add layer', () => void addByUrl(), { id: 'context-add', className: 'primary' });
  const addForm = h('div', { className: 'vt-context-add', id: 'context-add-form' },
    h('h4', { textContent: 'Add layer' }), field('Kind', kind), field('Name', name), field('URL', url, undefined), hint, wmsBox, wmtsBox, formatBox, add);
  addForm.addEventListener('keydown', (e) => { if (e.key === 'Enter' && e.target instanceof HTMLInputElement) { e.preventDefault(); void addByUrl(); } });

  // --- the upload
  const file = h('input', { type: 'file', id: 'context-file', accept: '.geojson,.json,.kml,application/geo+json,application/vnd.google-earth.kml+xml' });
  file.onchange = () => void upload();
  const uploadBox = h('div', { className: 'vt-context-upload' }, field('Upload GeoJSON/KML', file));

  const readOnly = h('p', { className: 'vt-note', id: 'context-readonly', textContent: 'View only: showing and hiding layers is not saved.' });
  const root = h('section', { className: 'vt-context', id: 'context-panel' },
    h('h3', { textContent: 'Context layers' }), list, msg, readOnly, addForm, uploadBox);
  root.setAttribute('aria-label', 'Context layers');
  host.append(root);

  // --- the list
  let shape = '';
  const rows = new Map<string, { status: HTMLElement; show: HTMLInputElement; opacity: HTMLInputElement }>();
  function render(): void {
    const ws = current();
    const edit = ctx.canEdit() && !!ws;
    addForm.hidden = !edit;
    uploadBox.hidden = !edit;
    readOnly.hidden = edit || !ws;
    root.querySelectorAll<HTMLButtonElement | HTMLInputElement>('#context-add, #context-file, .vt-context-remove').forEach((b) => { b.disabled = busy; });
    const layers = effective(layersOf(ws));
    const status = new Map(ctx.layers.status().map((s) => [s.id, s]));
    const sig = JSON.stringify([edit, layers.map((l) => [l.id, l.name, l.kind])]);
    if (sig !== shape) {
      shape = sig;
      rows.clear();
      list.replaceChildren(...layers.map((l) => row(l, edit)));
      if (!layers.length) list.append(h('li', { className: 'vt-note', textContent: 'No context layers.' }));
    }
    for (const l of layers) {
      const r = rows.get(l.id);
      if (!r) continue;
      const s = status.get(l.id);
      r.status.textContent = s?.error ?? (s?.loading ? 'loading…' : '');
      r.status.className = `vt-context-status${s?.error ? ' vt-context-error' : ''}`;
      if (document.activeElement !== r.show) r.show.checked = l.visible !== false;
      if (document.activeElement !== r.opacity) r.opacity.value = String(Math.round((l.opacity ?? 1) * 100));
    }
  }

  function row(l: ContextLayer, edit: boolean): HTMLLIElement {
    const show = h('input', { type: 'checkbox', className: 'vt-context-visible', checked: l.visible !== false });
    show.setAttribute('aria-label', `Show ${l.name}`);
    const opacity = h('input', { type: 'range', className: 'vt-context-opacity', min: '0', max: '100', step: '5', value: String(Math.round((l.opacity ?? 1) * 100)) });
    opacity.setAttribute('aria-label', `Opacity of ${l.name}`);
    const status = h('p', { className: 'vt-context-status' });
    show.onchange = () => void change(l.id, { visible: show.checked });
    opacity.oninput = () => preview(l.id, { opacity: Number(opacity.value) / 100 });
    opacity.onchange = () => void change(l.id, { opacity: Number(opacity.value) / 100 });
    rows.set(l.id, { status, show, opacity });
    return h('li', { className: 'vt-context-item', dataset: { id: l.id, kind: l.kind } },
      h('div', { className: 'vt-context-line' },
        h('label', { className: 'vt-context-name' }, show, h('span', { textContent: l.name })),
        h('span', { className: 'vt-note', textContent: KIND_LABELS[l.kind] ?? l.kind })),
      h('div', { className: 'vt-context-line' },
        opacity,
        edit ? button('Remove', () => void remove(l), { className: 'vt-small danger vt-context-remove', title: `Remove ${l.name}` }) : null),
      status);
  }

  /** Live, not saved: what the slider shows while it moves. */
  function preview(id: string, o: Override): void {
    const ws = current();
    void ctx.layers.set(effective(layersOf(ws)).map((l) => (l.id === id ? { ...l, ...o } : l)));
  }

  async function change(id: string, o: Override): Promise<void> {
    if (!ctx.canEdit()) {
      overrides.set(id, { ...overrides.get(id), ...o });
      await ctx.layers.set(effective(layersOf(current())));
      return;
    }
    await save((ls) => (ls.some((l) => l.id === id) ? ls.map((l) => (l.id === id ? { ...l, ...o } : l)) : null));
  }

  async function remove(l: ContextLayer): Promise<void> {
    const ok = await save((ls) => ls.filter((x) => x.id !== l.id));
    // The uploaded file goes with its layer (the server would drop the layer with the file, too).
    if (ok && l.file) {
      const ws = current();
      try { await api(`/api/workspaces/${encodeURIComponent(ws!.id)}/context-files/${encodeURIComponent(l.file)}`, { method: 'DELETE' }); } catch { /* kept on the server: harmless */ }
    }
  }

  async function addByUrl(): Promise<void> {
    const k = kind.value as ContextLayerKind;
    const layer: ContextLayer = { id: newLayerId(), name: name.value.trim(), kind: k, url: url.value.trim() };
    if (!layer.name) { say('Give the layer a name.'); name.focus(); return; }
    if (!layer.url) { say('Give the layer a URL.'); url.focus(); return; }
    if (k === 'wms') layer.layers = wmsLayers.value.trim() || undefined;
    if (k === 'wmts') {
      layer.layer = wmtsLayer.value.trim() || undefined;
      layer.style = wmtsStyle.value.trim() || undefined;
      layer.tileMatrixSetID = wmtsMatrix.value.trim() || undefined;
    }
    if ((k === 'wms' || k === 'wmts') && format.value.trim()) layer.format = format.value.trim();
    if (await save((ls) => [...ls, layer])) {
      name.value = ''; url.value = ''; wmsLayers.value = ''; wmtsLayer.value = ''; wmtsStyle.value = ''; wmtsMatrix.value = ''; format.value = '';
      say(`Added ${layer.name}.`, 'info');
    }
  }

  async function upload(): Promise<void> {
    const f = file.files?.[0];
    const ws = current();
    if (!f || !ws) return;
    file.value = '';
    if (f.size > MAX_UPLOAD) { say(`${f.name} is larger than 20 MiB, the most a context file may be.`); return; }
    const layerName = f.name.replace(/\.(geo)?json$|\.kml$/i, '') || f.name;
    busy = true; render();
    say(`Uploading ${f.name}…`, 'info');
    try {
      const info = await api<{ id: string; url: string; kind: 'geojson' | 'kml'; features: number }>(
        `/api/workspaces/${encodeURIComponent(ws.id)}/context-files?name=${encodeURIComponent(layerName.slice(0, 200))}`,
        { method: 'POST', body: f, headers: { 'Content-Type': typeOfFile(f) } });
      busy = false;
      const ok = await save((ls) => [...ls, { id: newLayerId(), name: layerName.slice(0, 200), kind: info.kind, url: info.url, file: info.id }]);
      if (ok) say(`${f.name}: ${info.features} feature${info.features === 1 ? '' : 's'} added.`, 'info');
      else {
        // Not in the workspace after all: do not leave the file behind.
        try { await api(`/api/workspaces/${encodeURIComponent(ws.id)}/context-files/${encodeURIComponent(info.id)}`, { method: 'DELETE' }); } catch { /* harmless */ }
      }
    } catch (e) {
      say(e instanceof ApiError ? e.message : `The upload failed (${(e as Error).message})`);
    } finally {
      busy = false; render();
    }
  }

  /**
   * Save the layers `edit` makes of the current ones. On a version conflict the edit is made again on the
   * workspace the server answered with (someone else's change kept), once; null from `edit`: nothing to do.
   */
  async function save(edit: (ls: ContextLayer[]) => ContextLayer[] | null): Promise<boolean> {
    let ws = current();
    if (!ws) return false;
    busy = true; render();
    try {
      for (let attempt = 0; ; attempt++) {
        const next = edit(layersOf(ws));
        if (!next) return false;
        try {
          const out = await api<WorkspaceLike>(`/api/workspaces/${encodeURIComponent(ws.id)}`, {
            method: 'PATCH', body: { version: ws.version, renderConfig: { ...ws.renderConfig, contextLayers: next } },
          });
          saved = out;
          ctx.onSaved?.(out);
          // Drawn once saved: a layer the server refuses is never fetched (nor reported broken).
          void ctx.layers.set(effective(layersOf(out)));
          say(null);
          return true;
        } catch (e) {
          const cur = (e as ApiError).body as { error?: { current?: WorkspaceLike } } | null;
          if (e instanceof ApiError && e.status === 409 && cur?.error?.current && attempt === 0) {
            ws = cur.error.current;
            saved = ws;
            ctx.onSaved?.(ws);
            continue;
          }
          if (e instanceof ApiError && e.status === 409) say('The workspace was changed meanwhile and your change was not saved: try again.');
          else if (e instanceof ApiError && e.status === 400) say(`Not saved: ${plain(e.message)}`);
          else say(`Not saved: ${(e as Error).message}`);
          return false;
        }
      }
    } finally {
      busy = false;
      render();
    }
  }

  // Changes made elsewhere (another user, through the app's copy of the workspace) are drawn within a second.
  let seen = current()?.version ?? 0;
  const poll = setInterval(() => {
    const ws = current();
    if (!ws || ws.version === seen || busy) return;
    seen = ws.version;
    void ctx.layers.set(effective(layersOf(ws)));
    render();
  }, 1000);
  const offChange = ctx.layers.onChange(() => render());
  render();
  return () => {
    clearInterval(poll);
    offChange();
    root.remove();
  };
}
