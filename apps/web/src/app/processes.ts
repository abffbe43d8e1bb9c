/**
 * Run a pipeline on a dataset: the processes the server lists (GET /processes), the chosen one's form built
 * from its description (procform.ts), executed asynchronously (Prefer: respond-async), then watched
 * (jobs.ts) with pause / resume / cancel and "Open result" once it succeeded.
 */
import { openDialog } from './dialog.ts';
import { button, field, h } from './dom.ts';
import { watchJob } from './jobs.ts';
import { processForm, type ProcessDescription, type ProcessForm } from './procform.ts';
import { api } from './session.ts';
import type { AppContext, DatasetItem } from './types.ts';

interface ProcessSummary { id: string; title: string; description: string }

export function processesDialog(ctx: AppContext, dataset: string): void {
  const pick = h('select', { id: 'proc-select' });
  const about = h('p', { className: 'vt-note', id: 'proc-about' });
  const holder = h('div', { id: 'proc-form' });
  let form: ProcessForm | null = null;
  let current: ProcessDescription | null = null;
  let datasets: DatasetItem[] = [];
  const recent = h('ul', { className: 'vt-jobs', id: 'proc-jobs' });
  const dlg = openDialog({
    title: 'Run a process', id: 'process-dialog', wide: true,
    body: h('div', {}, field('Process', pick), about, holder, h('details', {}, h('summary', { textContent: 'My recent jobs' }), recent)),
    actions: [{ label: 'Cancel' }, {
      label: 'Run', primary: true, id: 'proc-run',
      async run() {
        if (!form || !current) throw new Error('Choose a process.');
        const inputs = form.values();
        const job = await api<{ jobID: string }>(`/processes/${encodeURIComponent(current.id)}/execution`, {
          method: 'POST', headers: { Prefer: 'respond-async' }, body: { inputs },
        });
        const target = Object.entries(inputs).find(([k]) => k.endsWith('.dataset'))?.[1] as string | undefined ?? dataset;
        watchJob(ctx, job.jobID, current.title, { dataset: target, layers: Object.values(form.layers()) });
      },
    }],
  });
  const load = async (id: string) => {
    holder.replaceChildren(h('p', { className: 'vt-note', textContent: 'Loading…' }));
    try {
      current = await api<ProcessDescription>(`/processes/${encodeURIComponent(id)}`);
      about.textContent = current.description;
      form = processForm(current, datasets.map((d) => ({ id: d.id, name: d.name })), dataset);
      holder.replaceChildren(form.root);
    } catch (e) { dlg.message((e as Error).message); }
  };
  pick.onchange = () => void load(pick.value);
  // Jobs go on when their dialog is closed: the recent ones, to watch again (GET /jobs lists the caller's).
  void api<{ jobs: { jobID: string; processID: string; status: string; progress?: number; created?: string }[] }>('/jobs?limit=10').then((r) => {
    recent.replaceChildren(...r.jobs.map((j) => h('li', { dataset: { job: j.jobID } },
      `${j.processID}: ${j.status}${j.status === 'running' && j.progress !== undefined ? ` ${j.progress} %` : ''}${j.created ? `, ${new Date(j.created).toLocaleString()}` : ''} `,
      button('Watch', () => { dlg.close(); watchJob(ctx, j.jobID, j.processID, null); }, { className: 'vt-small' }))));
    if (!r.jobs.length) recent.append(h('li', { className: 'vt-note', textContent: 'None yet.' }));
  }, () => {});
  void (async () => {
    try {
      const [p, d] = await Promise.all([api<{ processes: ProcessSummary[] }>('/processes'), api<{ datasets: DatasetItem[] }>('/api/datasets')]);
      datasets = d.datasets;
      pick.append(...p.processes.map((x) => h('option', { value: x.id, textContent: x.title })));
      if (p.processes.length) await load(p.processes[0].id);
      else about.textContent = 'The server offers no processes.';
    } catch (e) { dlg.message((e as Error).message); }
  })();
}
