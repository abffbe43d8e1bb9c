/** Compact control panel and stats overlay (plain DOM). */
import { selectableAttributes } from './api.ts';
import { classesShown, classSources } from './classlist.ts';
import { ASPRS, RAMPS, SIZE_MODES, STYLES } from './material.ts';
import { NAV_MODES } from './controls.ts';
import { PRESETS, rampFor } from './state.ts';
import type { ViewState } from './state.ts';
import type { Viewer } from './viewer.ts';

function el<K extends keyof HTMLElementTagNameMap>(tag: K, props: Partial<HTMLElementTagNameMap[K]> & Record<string, unknown> = {}, ...kids: (Node | string)[]): HTMLElementTagNameMap[K] {
  const e = document.createElement(tag);
  Object.assign(e, props);
  for (const k of kids) e.append(k);
  return e;
}

const row = (label: string, ...kids: (Node | string)[]) => el('label', { className: 'row' }, el('span', {}, label), ...kids);

function select(options: readonly string[], value: string, on: (v: string) => void, id: string): HTMLSelectElement {
  const s = el('select', { id });
  for (const o of options) s.append(el('option', { value: o, textContent: o }));
  s.value = value;
  s.onchange = () => on(s.value);
  return s;
}

function num(value: number, on: (v: number) => void, id: string, step = 'any'): HTMLInputElement {
  const i = el('input', { type: 'number', id, step, value: String(value) });
  i.onchange = () => { const v = Number(i.value); if (Number.isFinite(v)) on(v); };
  return i;
}

function range(min: number, max: number, step: number, value: number, on: (v: number) => void, id: string): HTMLInputElement {
  const i = el('input', { type: 'range', id, min: String(min), max: String(max), step: String(step), value: String(value) });
  i.oninput = () => on(Number(i.value));
  return i;
}

export function buildPanel(viewer: Viewer, root: HTMLElement): () => void {
  const v = () => viewer.view;
  const set = (p: Partial<ViewState>) => { viewer.update(p); refresh(); };
  const panel = el('div', { className: 'panel', id: 'panel' });
  const body = el('div', { className: 'body' });
  const toggle = el('button', { className: 'toggle', id: 'panel-toggle', textContent: '☰ View', title: 'Show / hide the view settings' });
  // Phones: the panel starts folded (it would cover most of the view); the button opens it.
  const small = window.matchMedia('(max-width: 600px)').matches;
  const setOpen = (open: boolean) => {
    body.classList.toggle('hidden', !open);
    panel.classList.toggle('collapsed', !open);
    toggle.setAttribute('aria-expanded', String(open));
  };
  setOpen(!small);
  toggle.onclick = () => setOpen(body.classList.contains('hidden'));
  panel.append(toggle, body);
  root.append(panel);
  // What zoom to extent must keep the data out from under: the panel as it is now, in canvas pixels.
  viewer.coveredBy = () => {
    if (!panel.isConnected || getComputedStyle(panel).display === 'none' || getComputedStyle(panel).visibility === 'hidden') return null;
    const c = viewer.renderer.domElement.getBoundingClientRect(), r = panel.getBoundingClientRect();
    return { x0: r.left - c.left, y0: r.top - c.top, x1: r.right - c.left, y1: r.bottom - c.top };
  };
  const touch = window.matchMedia('(pointer: coarse)').matches || navigator.maxTouchPoints > 0;

  const refresh = () => {
    body.replaceChildren();
    if (!viewer.cloud) return;
    // The first dataset's (another workspace may have been opened since the panel was built).
    const info = viewer.cloud.info, shared = viewer.workspace;
    // The dataset's attributes, then those of its layers (`<layer>.<attribute>`, fetched per node when chosen).
    const attributes = selectableAttributes(info);
    const numericDims = attributes.map((a) => a.name);
    // Where classes can come from: the dataset's own classification, and layers' (a classify plan's `classes`).
    // Of every dataset of the scene: the style colours each by its own layer of that name.
    const scene = viewer.datasets.map((d) => d.info);
    const sources = classSources(scene);
    // Layers with change-detection results, of any dataset of the scene (by name: the outlines are drawn for
    // every dataset with a layer of that name): their significance flag filters, their regions outline.
    const changeLayers = [...new Map(viewer.datasets.flatMap((d) => d.info.layers ?? [])
      .filter((l) => l.attributes.some((a) => a.name === 'change_distance' || a.name === 'change_significant')).map((l) => [l.name, l])).values()];
    const s = v();
    // Datasets placed where they may not belong (no CRS, one proj4 cannot use) are said so at the top of the
    // panel (not over the view, where the app's bars are); a folded panel's button carries a mark.
    const odd = viewer.datasets.length > 1 ? viewer.datasets.filter((d) => d.placement.note) : [];
    const warning = odd.map((d) => `${d.info.name}: ${d.placement.note}`).join(' · ');
    toggle.textContent = odd.length ? '☰ View ⚠' : '☰ View';
    toggle.title = odd.length ? `Show / hide the view settings (${warning})` : 'Show / hide the view settings';
    if (odd.length) body.append(el('div', { className: 'scene-notice', id: 'scene-notice', textContent: warning }));
    if (shared) {
      body.append(el('div', { className: 'title', id: 'workspace', textContent: `Workspace “${shared.workspace.name}”${viewer.view.share ? ` (${shared.scope} link)` : ''}` }));
      // Its annotations and measurements are listed by the tools (tools/list.ts: fly to, show, edit, delete): one list.
    }
    if (viewer.datasets.length > 1 || viewer.failed.length) body.append(datasetList(viewer));
    else body.append(el('div', { className: 'title', textContent: `${info.name} · ${info.pointCount.toLocaleString()} pts` }));
    body.append(el('h4', { textContent: 'Level of detail' }));
    body.append(row('Preset', select([...Object.keys(PRESETS), 'custom'], s.preset, (x) => set({ preset: x as ViewState['preset'] }), 'preset')));
    body.append(row('Max SSE (px)', num(s.maxSSE, (x) => set({ maxSSE: Math.max(0.05, x) }), 'sse', '0.1')));
    body.append(row('Point budget', num(s.pointBudget, (x) => set({ pointBudget: Math.max(1e4, Math.round(x)) }), 'budget', '100000')));
    body.append(row('Memory (MB)', num(s.memoryMB, (x) => set({ memoryMB: Math.max(16, x) }), 'mem', '64')));
    body.append(el('h4', { textContent: 'Style' }));
    body.append(row('Colour', select(STYLES, s.style, (x) => set({ style: x as ViewState['style'] }), 'style')));
    if (s.style === 'intensity') {
      const d = info.dimensions.find((x) => x.name === 'intensity');
      const r = s.intensityRange ?? [d?.min ?? 0, d?.max ?? 65535];
      body.append(row('Range', num(r[0], (x) => set({ intensityRange: [x, r[1]] }), 'imin'), num(r[1], (x) => set({ intensityRange: [r[0], x] }), 'imax')));
    }
    if (s.style === 'attribute') {
      body.append(row('Attribute', select(numericDims, s.attribute, (x) => {
        const a = attributes.find((y) => y.name === x);
        set({ attribute: x, valueRange: null, ramp: a ? rampFor(a.min, a.max, s.ramp) : s.ramp });
      }, 'attr')));
      const r = viewer.valueRangeOf(s.attribute);
      body.append(row('Range', num(r[0], (x) => set({ valueRange: [x, r[1]] }), 'vmin'), num(r[1], (x) => set({ valueRange: [r[0], x] }), 'vmax')));
      const clip = el('input', { type: 'checkbox', id: 'clip', checked: s.clip, title: 'hide points outside the range (and points without a value)' });
      clip.onchange = () => set({ clip: clip.checked });
      body.append(row('Only in range', clip));
    }
    if (s.style === 'attribute' || s.style === 'elevation') body.append(row('Ramp', select(RAMPS, s.ramp, (x) => set({ ramp: x as ViewState['ramp'] }), 'ramp')));
    if (s.style === 'elevation') {
      const r = s.elevRange ?? [info.min[2], info.max[2]];
      body.append(row('Z range', num(+r[0].toFixed(2), (x) => set({ elevRange: [x, r[1]] }), 'zmin'), num(+r[1].toFixed(2), (x) => set({ elevRange: [r[0], x] }), 'zmax')));
    }
    if (s.style === 'classification') {
      if (sources.length > 1) body.append(row('Class attribute', select(sources, s.classAttr, (x) => set({ classAttr: x }), 'classAttr')));
      const list = el('div', { className: 'classes' });
      for (const c of classesShown(scene, s.classAttr)) {
        const meta = ASPRS[c] ?? { name: `Class ${c}`, color: [200, 200, 200] };
        const cb = el('input', { type: 'checkbox', checked: !s.hidden.includes(c) });
        cb.onchange = () => set({ hidden: cb.checked ? s.hidden.filter((h) => h !== c) : [...s.hidden, c] });
        list.append(el('label', { className: 'cls' }, cb, el('i', { style: `background:rgb(${meta.color.join(',')})` } as Record<string, unknown>), `${c} ${meta.name}`));
      }
      body.append(list);
    }
    if (changeLayers.length) {
      body.append(el('h4', { textContent: 'Changes' }));
      // The layer of the attribute shown, else the first with changes.
      const shown = changeLayers.find((l) => s.attribute.startsWith(`${l.name}.`)) ?? changeLayers[0];
      const flag = shown.attributes.some((a) => a.name === 'change_significant') ? `${shown.name}.change_significant` : null;
      if (flag) {
        const sig = el('input', { type: 'checkbox', id: 'significant', checked: s.mask === flag, title: `only points with ${flag} = 1` });
        sig.onchange = () => set({ mask: sig.checked ? flag : null });
        body.append(row('Significant only', sig));
      }
      const reg = el('input', { type: 'checkbox', id: 'regions', checked: s.regions === shown.name, title: `outline the change regions of layer ${shown.name}` });
      reg.onchange = () => set({ regions: reg.checked ? shown.name : null });
      body.append(row('Change regions', reg));
    }
    body.append(row('Size mode', select(SIZE_MODES, s.sizeMode, (x) => set({ sizeMode: x as ViewState['sizeMode'] }), 'sizeMode')));
    body.append(row('Size', range(0.2, 4, 0.1, s.size, (x) => viewer.update({ size: x }), 'size')));
    body.append(row('Shape', select(['round', 'square'], s.round ? 'round' : 'square', (x) => set({ round: x === 'round' }), 'shape')));
    body.append(el('h4', { textContent: 'Eye-Dome Lighting' }));
    const edl = el('input', { type: 'checkbox', id: 'edl', checked: s.edl });
    edl.onchange = () => set({ edl: edl.checked });
    body.append(row('Enabled', edl));
    body.append(row('Strength', range(0, 3, 0.05, s.edlStrength, (x) => viewer.update({ edlStrength: x }), 'edlStrength')));
    body.append(row('Radius', range(0.5, 4, 0.1, s.edlRadius, (x) => viewer.update({ edlRadius: x }), 'edlRadius')));
    body.append(el('h4', { textContent: 'Ambient occlusion (SSAO)' }));
    const ssao = el('input', { type: 'checkbox', id: 'ssao', checked: s.ssao });
    ssao.onchange = () => set({ ssao: ssao.checked });
    body.append(row('Enabled', ssao));
    body.append(row('Strength', range(0, 3, 0.05, s.ssaoStrength, (x) => viewer.update({ ssaoStrength: x }), 'ssaoStrength')));
    body.append(row('Radius (m)', range(0.2, 10, 0.1, s.ssaoRadius, (x) => viewer.update({ ssaoRadius: x }), 'ssaoRadius')));
    body.append(el('h4', { textContent: 'Navigation' }));
    body.append(row('Mode', select(NAV_MODES, s.nav, (x) => set({ nav: x as ViewState['nav'] }), 'nav')));
    const stats = el('input', { type: 'checkbox', id: 'show-stats', checked: statsShown, title: 'points, nodes, memory and frame time over the view' });
    stats.onchange = () => showStats(root, stats.checked);
    body.append(row('Stats', stats));
    const fit = el('button', { textContent: 'Zoom to extent', id: 'fit' });
    fit.onclick = () => viewer.zoomToExtent();
    const copy = el('button', { textContent: 'Copy link', id: 'copy' });
    copy.onclick = async () => { viewer.writeUrl(); try { await navigator.clipboard.writeText(location.href); copy.textContent = 'Copied'; } catch { prompt('Link to this view', location.href); } };
    body.append(el('div', { className: 'buttons' }, fit, copy));
    body.append(el('div', { className: 'hint', id: 'hint', textContent: touch
      ? 'orbit: one finger orbits · pinch zooms · two fingers pan · earth: one finger pans · fly: drag looks'
      : 'orbit: drag / right-drag pan / wheel zooms to cursor · earth: drag pans · fly: drag looks · WASD/QE move (shift: faster)' }));
  };
  refresh();
  viewer.onScene = refresh;
  // The automatic range of a diverging ramp settles when the root node's values arrive: show it then.
  viewer.onRangeChange = refresh;
  return refresh;
}

/** The scene's datasets: show / hide, zoom to, and where the placement may be off (no CRS, reprojected). */
function datasetList(viewer: Viewer): HTMLElement {
  const box = el('div', { className: 'datasets', id: 'datasets' });
  box.append(el('h4', { textContent: 'Datasets' }));
  for (const d of viewer.datasets) {
    const cb = el('input', { type: 'checkbox', checked: d.member.visible, title: 'show / hide' });
    cb.dataset.id = d.id;
    cb.onchange = () => viewer.datasetVisible(d.id, cb.checked);
    const zoom = el('button', { className: 'zoom', textContent: 'Zoom to', title: `frame ${d.info.name}` });
    zoom.onclick = () => viewer.zoomToExtent(d.id);
    const item = el('div', { className: 'ds' }, el('label', { className: 'ds-name' }, cb, `${d.info.name} · ${d.info.pointCount.toLocaleString()} pts`), zoom);
    item.dataset.id = d.id;
    box.append(item, datasetStyleRow(viewer, d));
    const p = d.placement;
    const note = p.note ?? (p.reprojected ? `reprojected into the workspace frame (within ${p.errorM < 0.001 ? '1 mm' : `${p.errorM.toFixed(3)} m`})` : null);
    if (note) box.append(el('div', { className: p.note ? 'ds-note warn' : 'ds-note', textContent: note }));
  }
  for (const f of viewer.failed) box.append(el('div', { className: 'ds-note warn', textContent: `${f.id}: ${f.message}` }));
  return box;
}

/**
 * Whether the stats overlay shows: not at first on phones (≤ 600 px), where it would cover the bottom of a
 * small view under the tools; the panel's Stats box shows it. Per page, not in the link.
 */
let statsShown = !window.matchMedia('(max-width: 600px)').matches;

function showStats(root: HTMLElement, on: boolean): void {
  statsShown = on;
  const box = root.querySelector<HTMLElement>('#stats');
  if (box) box.hidden = !on;
}

/**
 * One dataset's own style (`viewer.datasetStyle`): colour style (or the scene's), point size (blank: the
 * scene's) and, for the attribute style, which of its attributes. Kept in the link (`dstyle=`).
 */
function datasetStyleRow(viewer: Viewer, d: Viewer['datasets'][number]): HTMLElement {
  const own = viewer.view.dsStyles[d.id] ?? {};
  const style = select(['inherit', ...STYLES], own.style ?? 'inherit', (x) => {
    if (x === 'inherit') return viewer.datasetStyle(d.id, { style: undefined, attribute: undefined });
    const names = selectableAttributes(d.info).map((a) => a.name);
    // The attribute style needs an attribute this dataset has: the scene's when it has it, else its first.
    const attribute = x === 'attribute' && !names.includes(viewer.styleOf(d.id).attribute) ? names[0] : undefined;
    viewer.datasetStyle(d.id, { style: x as ViewState['style'], ...(attribute ? { attribute } : {}) });
  }, `ds-style-${d.id}`);
  style.className = 'ds-style'; style.dataset.id = d.id; style.title = `colour of ${d.info.name}`;
  const size = el('input', { type: 'number', id: `ds-size-${d.id}`, className: 'ds-size', step: '0.1', min: '0.1', value: own.size !== undefined ? String(own.size) : '', placeholder: String(viewer.view.size), title: `point size of ${d.info.name} (blank: the scene's)` });
  size.dataset.id = d.id;
  size.onchange = () => {
    const v = Number(size.value);
    viewer.datasetStyle(d.id, { size: size.value.trim() && Number.isFinite(v) && v > 0 ? v : undefined });
  };
  const line = el('div', { className: 'ds-style-row' }, style, size);
  line.dataset.id = d.id;
  if (viewer.styleOf(d.id).style === 'attribute' && own.style === 'attribute') {
    const names = selectableAttributes(d.info).map((a) => a.name);
    const attr = select(names, viewer.styleOf(d.id).attribute, (x) => viewer.datasetStyle(d.id, { attribute: x }), `ds-attr-${d.id}`);
    attr.className = 'ds-attr'; attr.dataset.id = d.id;
    line.append(attr);
  }
  return line;
}

export function buildStats(viewer: Viewer, root: HTMLElement): void {
  const box = el('div', { className: 'stats', id: 'stats', hidden: !statsShown });
  root.append(box);
  const mb = (b: number) => (b / 2 ** 20).toFixed(1);
  setInterval(() => {
    if (box.hidden) return;
    const s = viewer.stats();
    box.textContent = [
      `points ${s.pointsDrawn.toLocaleString()} / ${viewer.view.pointBudget.toLocaleString()}`,
      `nodes ${s.nodesDrawn} drawn · ${s.nodesLoaded} loaded · ${s.inFlight} loading · depth ${s.maxLevelDrawn}`,
      `memory ${mb(s.memoryBytes)} / ${viewer.view.memoryMB} MB · received ${mb(s.bytesReceived)} MB`,
      `frame ${s.frameMs.toFixed(1)} ms · cpu ${s.renderMs.toFixed(1)} ms`,
    ].join('\n');
  }, 250);
}

/** One line over the view for something the user must know (access ended); a later one replaces it. */
export function showNotice(root: HTMLElement, line: string, detail: string): void {
  root.querySelector('#notice')?.remove();
  root.append(el('div', { className: 'notice', id: 'notice', textContent: line, title: detail }));
}
