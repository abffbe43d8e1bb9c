/**
 * Watching a job (GET /jobs/{id} every second): status, progress, the nodes' phases; pause / resume (Vantage's
 * POST …/pause|resume), cancel (DELETE, OGC dismiss); once it succeeded, "Open result" shows the dataset
 * coloured by the new layer: its class attribute in the ASPRS palette for a classification, else its first
 * attribute on a ramp.
 */
import { openDialog, toast } from './dialog.ts';
import { button, h } from './dom.ts';
import { api } from './session.ts';
import type { AppContext } from './types.ts';
import type { DatasetInfo } from '../api.ts';

interface JobStatus {
  jobID: string; status: 'accepted' | 'running' | 'successful' | 'failed' | 'dismissed'; message?: string; progress?: number;
  'vantage:state'?: string; 'vantage:nodes'?: { id: string; phase?: string; progress?: number }[];
}

/** The hash parameters that colour a dataset by a layer (state.ts's names: style, attr, cls). */
export async function resultView(dataset: string, layers: string[]): Promise<string> {
  const info = await api<DatasetInfo>(`/api/datasets/${encodeURIComponent(dataset)}`);
  const layer = [...(info.layers ?? [])].reverse().find((l) => layers.includes(l.name)) ?? info.layers?.[info.layers.length - 1];
  if (!layer || !layer.attributes.length) return '';
  const cls = layer.attributes.find((a) => /classification$/i.test(a.name));
  if (cls) return `style=classification&cls=${encodeURIComponent(`${layer.name}.${cls.name}`)}`;
  return `style=attribute&attr=${encodeURIComponent(`${layer.name}.${layer.attributes[0].name}`)}`;
}

/** `result`: where the job stores its layer (null when not known, e.g. a job from the list: no "Open result"). */
export function watchJob(ctx: AppContext, id: string, title: string, result: { dataset: string; layers: string[] } | null): void {
  const bar = h('progress', { id: 'job-progress', max: 100, value: 0 });
  const line = h('p', { id: 'job-status', className: 'vt-up-status' });
  line.setAttribute('aria-live', 'polite');
  const nodes = h('ul', { className: 'vt-note', id: 'job-nodes' });
  const pause = button('Pause', () => void control('pause'), { id: 'job-pause' });
  const resume = button('Resume', () => void control('resume'), { id: 'job-resume', hidden: true });
  const cancel = button('Cancel job', () => void control('cancel'), { id: 'job-cancel', className: 'danger' });
  const open = button('Open result', () => void openResult(), { id: 'job-open', className: 'primary', hidden: true });
  let stopped = false;
  const dlg = openDialog({
    title: `Job: ${title}`, id: 'job-dialog',
    body: h('div', {}, bar, line, nodes, h('div', { className: 'vt-row' }, pause, resume, cancel, open)),
    actions: [{ label: 'Close' }],
    onClose: () => { stopped = true; },
  });
  const show = (s: JobStatus) => {
    const paused = s['vantage:state'] === 'paused';
    bar.value = s.status === 'successful' ? 100 : s.progress ?? 0;
    line.textContent = `${paused ? 'paused' : s.status}${s.progress !== undefined && s.status === 'running' ? ` · ${s.progress} %` : ''}${s.message && s.message !== s.status && s.message !== 'paused' ? ` · ${s.message}` : ''}`;
    nodes.replaceChildren(...(s['vantage:nodes'] ?? []).map((n) => h('li', { textContent: `${n.id}: ${n.phase ?? ''}${n.progress !== undefined ? ` ${n.progress} %` : ''}` })));
    const live = s.status === 'accepted' || s.status === 'running';
    pause.hidden = !live || paused;
    resume.hidden = !live || !paused;
    cancel.hidden = !live;
    open.hidden = s.status !== 'successful' || !result;
    if (s.status === 'failed') dlg.message(s.message ?? 'The job failed');
    dlg.root.dataset.status = paused ? 'paused' : s.status;
  };
  // A poll answer older than a pause / resume / cancel answer is dropped: it would show the state before the click.
  let acted = 0;
  const poll = async () => {
    while (!stopped) {
      try {
        const before = acted;
        const s = await api<JobStatus>(`/jobs/${id}`);
        if (before !== acted) continue;
        show(s);
        if (!['accepted', 'running'].includes(s.status)) {
          if (s.status === 'successful') toast(`${title}: done`);
          return;
        }
      } catch (e) { dlg.message((e as Error).message); }
      await new Promise((r) => setTimeout(r, 1000));
    }
  };
  async function control(what: 'pause' | 'resume' | 'cancel'): Promise<void> {
    try {
      acted++;
      const s = await api<JobStatus>(what === 'cancel' ? `/jobs/${id}` : `/jobs/${id}/${what}`, { method: what === 'cancel' ? 'DELETE' : 'POST' });
      acted++;
      show(s);
    } catch (e) { dlg.message((e as Error).message); }
  }
  async function openResult(): Promise<void> {
    try {
      if (!result) return;
      const extra = await resultView(result.dataset, result.layers);
      dlg.close();
      ctx.openDataset(result.dataset, extra);
    } catch (e) { dlg.message((e as Error).message); }
  }
  void poll();
}
