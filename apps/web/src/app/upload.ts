/**
 * The upload dialog: LAS/LAZ files picked or dropped, each read in the browser first (header, VLRs, CRS:
 * lasinfo.ts) so that a file that is not LAS/LAZ is refused at once and one without a CRS can be given an EPSG
 * code; then uploaded (uploader.ts) with its progress (MB/s) and the ingest's (stage, points/s, ETA) until
 * the dataset is published: a toast, and the library shows it.
 */
import { openDialog, toast, type DialogHandle } from './dialog.ts';
import { button, bytes, count, duration, h } from './dom.ts';
import { normaliseEpsg, readFileInfo, type FileInfo } from './lasinfo.ts';
import { addUpload, adoptServerUploads, cancelUpload, forgetUpload, onUploadsChange, unfinishedUploads, uploadJobs, type Job } from './uploader.ts';
import type { AppContext } from './types.ts';

const LAS_NAME = /\.(las|laz)$/i;

interface Picked { file: File; info: FileInfo | null; error: string | null; crs: HTMLInputElement; name: HTMLInputElement; row: HTMLElement }

const published = new Set<Job>();
let hooked = false;

export function uploadDialog(ctx: AppContext): void {
  if (!hooked) {
    hooked = true;
    // Whether or not the dialog is open: a published dataset is announced and the library refreshed.
    onUploadsChange(() => {
      for (const j of uploadJobs()) {
        if (j.phase !== 'published' || published.has(j)) continue;
        published.add(j);
        toast(`${j.metadata.name ?? j.file.name} is published`);
        ctx.refresh();
      }
    });
  }
  const picked: Picked[] = [];
  const input = h('input', { type: 'file', id: 'upload-input', multiple: true, accept: '.las,.laz' });
  const drop = h('label', { className: 'vt-drop', id: 'upload-drop' }, input, h('span', { textContent: 'Drop LAS / LAZ files here or click to pick them' }));
  const pending = h('ul', { className: 'vt-uploads', id: 'upload-pending' });
  const active = h('ul', { className: 'vt-uploads', id: 'upload-list' });
  const resume = h('div', { id: 'upload-unfinished' });
  const dlg: DialogHandle = openDialog({
    title: 'Upload point clouds', id: 'upload-dialog', wide: true,
    body: h('div', {}, resume, drop, pending, active),
    actions: [{ label: 'Close' }, { label: 'Upload', primary: true, id: 'upload-start', run: () => { start(); return false; } }],
  });
  input.onchange = () => { void pick(Array.from(input.files ?? [])); input.value = ''; };
  drop.addEventListener('dragover', (e) => { e.preventDefault(); drop.classList.add('over'); });
  drop.addEventListener('dragleave', () => drop.classList.remove('over'));
  drop.addEventListener('drop', (e) => { e.preventDefault(); drop.classList.remove('over'); void pick(Array.from(e.dataTransfer?.files ?? [])); });

  async function pick(files: File[]): Promise<void> {
    for (const file of files) {
      const crs = h('input', { className: 'vt-up-crs', placeholder: 'EPSG code, e.g. 25832', size: 16 });
      const name = h('input', { className: 'vt-up-name', value: file.name.replace(LAS_NAME, ''), size: 24 });
      crs.setAttribute('aria-label', `CRS of ${file.name}`);
      name.setAttribute('aria-label', `Dataset name for ${file.name}`);
      const p: Picked = { file, info: null, error: null, crs, name, row: h('li', { className: 'vt-up', dataset: { file: file.name } }) };
      picked.push(p);
      pending.append(p.row);
      try {
        if (!LAS_NAME.test(file.name)) throw new Error(`${file.name} is not a .las or .laz file`);
        p.info = await readFileInfo(file);
      } catch (e) {
        p.error = `Not a LAS/LAZ file: ${(e as Error).message}`;
      }
      renderPicked(p);
    }
  }

  function renderPicked(p: Picked): void {
    const remove = button('Remove', () => { picked.splice(picked.indexOf(p), 1); p.row.remove(); }, { className: 'vt-small' });
    if (p.error || !p.info) {
      p.row.replaceChildren(h('b', { textContent: p.file.name }), ' ', remove, h('p', { className: 'vt-up-error', attrs: { role: 'alert' }, textContent: p.error ?? '' }));
      return;
    }
    const i = p.info;
    const crsLine = i.crs
      ? h('span', { className: 'vt-up-found', textContent: `CRS in the file: ${i.crs}`, title: i.wkt ?? '' })
      : h('span', { className: 'vt-up-missing', textContent: 'No CRS in the file: give its EPSG code to place it on the map (else it is ingested without one).' });
    p.crs.placeholder = i.epsg ? `EPSG:${i.epsg} (override)` : 'EPSG code, e.g. 25832';
    p.row.replaceChildren(...([
      h('div', { className: 'vt-row' }, h('b', { textContent: p.file.name }), h('span', { className: 'vt-note', textContent: `${bytes(p.file.size)} · ${i.kind} · ${count(i.header.pointCount)} points` }), remove),
      h('div', { className: 'vt-row' }, crsLine),
      i.wkt ? h('details', {}, h('summary', { textContent: 'WKT' }), h('pre', { className: 'vt-wkt', textContent: i.wkt })) : null,
      h('div', { className: 'vt-row' }, h('label', {}, 'Name ', p.name), h('label', {}, i.crs ? 'Override CRS ' : 'EPSG ', p.crs)),
      ...i.warnings.map((w) => h('p', { className: 'vt-up-warn', textContent: w }))] as (HTMLElement | null)[]).filter((x): x is HTMLElement => !!x));
  }

  function start(): void {
    const ready = picked.filter((p) => p.info && !p.error);
    if (!ready.length) { dlg.message(picked.length ? 'None of the files can be uploaded (see each file).' : 'Pick LAS or LAZ files first.'); return; }
    for (const p of ready) {
      const code = p.crs.value.trim();
      const crs = code ? normaliseEpsg(code) : null;
      if (code && !crs) { dlg.message(`${p.file.name}: “${code}” is not an EPSG code (a number such as 25832).`); p.crs.focus(); return; }
    }
    dlg.message(null);
    for (const p of ready) {
      const meta: Record<string, string> = { filename: p.file.name };
      if (p.name.value.trim()) meta.name = p.name.value.trim();
      const crs = p.crs.value.trim() ? normaliseEpsg(p.crs.value) : null;
      if (crs) meta.crs = crs;
      if (ctx.workspace && ctx.workspace.level !== 'view') meta.workspace = ctx.workspace.id;
      addUpload(p.file, meta, renderJobs);
      picked.splice(picked.indexOf(p), 1);
      p.row.remove();
    }
    void showUnfinished();
  }

  function jobRow(j: Job): HTMLElement {
    const total = j.state?.size ?? j.file.size;
    const s = j.state;
    let line = '';
    let frac = total ? j.sent / total : 0;
    if (j.phase === 'waiting') line = 'Waiting…';
    else if (j.phase === 'uploading') line = `Uploading: ${bytes(j.sent)} of ${bytes(total)} (${Math.floor(frac * 100)} %)${j.rate ? ` · ${(j.rate / 1e6).toFixed(1)} MB/s` : ''}${j.resumedAt ? ` · resumed at ${bytes(j.resumedAt)}` : ''}`;
    else if (j.phase === 'offline') line = `Connection lost at ${bytes(j.sent)}: resumes when the network is back`;
    else if (j.phase === 'processing' && s) {
      frac = s.pointsTotal ? (s.pointsDone ?? 0) / s.pointsTotal : 0;
      line = `${s.stage ?? s.status}${s.pointsTotal ? `: ${count(s.pointsDone ?? 0)} of ${count(s.pointsTotal)} points` : ''}${s.pointsPerSecond ? ` · ${count(s.pointsPerSecond)} points/s` : ''}${s.etaSeconds !== undefined ? ` · ${duration(s.etaSeconds)} left` : ''}`;
    } else if (j.phase === 'processing') line = 'Uploaded; waiting for the ingest…';
    else if (j.phase === 'published') { line = 'Published'; frac = 1; }
    else if (j.phase === 'cancelled') line = 'Cancelled';
    const bar = h('progress', { className: 'vt-up-bar', max: 1, value: frac });
    const busy = ['waiting', 'uploading', 'offline', 'processing'].includes(j.phase);
    return h('li', { className: `vt-up ${j.phase}`, dataset: { file: j.file.name, phase: j.phase, ...(j.id ? { upload: j.id } : {}) } },
      h('div', { className: 'vt-row' }, h('b', { textContent: j.metadata.name ?? j.file.name }),
        j.phase === 'published' && s?.dataset ? button('Open', () => ctx.openDataset(s.dataset!), { className: 'vt-small primary vt-up-open' }) : null,
        busy ? button('Cancel', () => void cancelUpload(j), { className: 'vt-small' }) : null),
      bar, h('div', { className: 'vt-up-status', textContent: line }),
      j.error ? h('p', { className: j.phase === 'failed' ? 'vt-up-error' : 'vt-up-warn', attrs: { role: 'alert' }, textContent: j.error }) : null);
  }

  function renderJobs(): void {
    if (!document.contains(active)) return;
    active.replaceChildren(...uploadJobs().map(jobRow));
  }

  async function showUnfinished(): Promise<void> {
    const mine = new Set(uploadJobs().map((j) => j.id));
    const list = (await unfinishedUploads()).filter((u) => !mine.has(u.uploadUrl ? decodeURIComponent(u.uploadUrl.split('/').pop()!) : null));
    if (!list.length) { resume.replaceChildren(); return; }
    resume.replaceChildren(h('p', { textContent: 'Unfinished uploads: pick the same file again to resume it.' }),
      h('ul', { className: 'vt-uploads', id: 'upload-resumable' }, ...list.map((u) => h('li', { dataset: { file: u.metadata.filename ?? '' } },
        `${u.metadata.filename ?? '?'} (${bytes(u.size)}, started ${new Date(u.creationTime).toLocaleString()}) `,
        button('Forget', async () => { await forgetUpload(u); void showUnfinished(); }, { className: 'vt-small' })))));
  }

  const off = onUploadsChange(renderJobs);
  renderJobs();
  void showUnfinished();
  void adoptServerUploads(renderJobs);
  void dlg.closed.then(off);
}
