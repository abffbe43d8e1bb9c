/**
 * Modal dialogs and toasts. A dialog is role="dialog" aria-modal with its title as label; focus moves into it,
 * Tab cycles inside it, Esc closes it, and focus returns to where it was. An action may be async: its buttons
 * wait, a thrown error is shown in the dialog (role="alert") and the dialog stays open, `false` keeps it open.
 */
import { h } from './dom.ts';

export interface DialogAction {
  label: string;
  /** Runs on click; the dialog closes afterwards unless it returns false or throws. Without it: just close. */
  run?: () => unknown | Promise<unknown>;
  primary?: boolean;
  id?: string;
}

export interface DialogHandle {
  root: HTMLElement;
  close(): void;
  /** Show a message (an error by default) in the dialog's alert line; null clears it. */
  message(text: string | null, kind?: 'error' | 'info'): void;
  closed: Promise<void>;
}

const FOCUSABLE = 'a[href], button:not([disabled]), input:not([disabled]), select:not([disabled]), textarea:not([disabled]), [tabindex]:not([tabindex="-1"])';
let seq = 0;
const open: DialogHandle[] = [];

export function openDialog(opts: { title: string; body: HTMLElement; actions?: DialogAction[]; id?: string; wide?: boolean; onClose?: () => void }): DialogHandle {
  const titleId = `vt-dialog-title-${++seq}`;
  const before = document.activeElement as HTMLElement | null;
  const alert = h('p', { className: 'vt-dialog-msg', attrs: { role: 'alert' } });
  const bar = h('div', { className: 'vt-dialog-actions' });
  const close = h('button', { type: 'button', className: 'vt-dialog-x', textContent: '×', title: 'Close' });
  close.setAttribute('aria-label', 'Close');
  const box = h('div', { className: `vt-dialog${opts.wide ? ' wide' : ''}` },
    h('div', { className: 'vt-dialog-head' }, h('h2', { id: titleId, textContent: opts.title }), close),
    h('div', { className: 'vt-dialog-body' }, opts.body), alert, bar);
  box.setAttribute('role', 'dialog');
  box.setAttribute('aria-modal', 'true');
  box.setAttribute('aria-labelledby', titleId);
  if (opts.id) box.id = opts.id;
  const backdrop = h('div', { className: 'vt-backdrop' }, box);
  let done!: () => void;
  const closed = new Promise<void>((r) => (done = r));
  let isClosed = false;
  const handle: DialogHandle = {
    root: box,
    closed,
    close() {
      if (isClosed) return;
      isClosed = true;
      backdrop.remove();
      document.removeEventListener('keydown', onKey, true);
      open.splice(open.indexOf(handle), 1);
      opts.onClose?.();
      if (before && document.contains(before)) before.focus();
      done();
    },
    message(text, kind = 'error') {
      alert.textContent = text ?? '';
      alert.className = `vt-dialog-msg ${text ? kind : ''}`;
    },
  };
  close.onclick = () => handle.close();
  backdrop.addEventListener('mousedown', (e) => { if (e.target === backdrop) handle.close(); });
  for (const a of opts.actions ?? [{ label: 'Close' }]) {
    const b = h('button', { type: 'button', textContent: a.label, className: a.primary ? 'primary' : '' });
    if (a.id) b.id = a.id;
    b.onclick = async () => {
      if (!a.run) return handle.close();
      const buttons = Array.from(bar.querySelectorAll('button'));
      buttons.forEach((x) => (x.disabled = true));
      handle.message(null);
      try {
        const r = await a.run();
        if (r !== false) handle.close();
      } catch (e) {
        handle.message((e as Error).message ?? String(e));
      } finally {
        buttons.forEach((x) => (x.disabled = false));
      }
    };
    bar.append(b);
  }
  // Enter in a text field runs the primary action (forms without a <form> element).
  box.addEventListener('keydown', (e) => {
    if (e.key === 'Enter' && e.target instanceof HTMLInputElement && e.target.type !== 'checkbox') {
      const p = bar.querySelector<HTMLButtonElement>('button.primary');
      if (p && !p.disabled) { e.preventDefault(); p.click(); }
    }
  });
  function onKey(e: KeyboardEvent): void {
    if (open[open.length - 1] !== handle) return;
    if (e.key === 'Escape') { e.preventDefault(); e.stopPropagation(); handle.close(); return; }
    if (e.key !== 'Tab') return;
    const items = Array.from(box.querySelectorAll<HTMLElement>(FOCUSABLE)).filter((x) => x.offsetParent !== null);
    if (!items.length) return;
    const first = items[0], last = items[items.length - 1];
    if (e.shiftKey && (document.activeElement === first || !box.contains(document.activeElement))) { e.preventDefault(); last.focus(); }
    else if (!e.shiftKey && (document.activeElement === last || !box.contains(document.activeElement))) { e.preventDefault(); first.focus(); }
  }
  document.addEventListener('keydown', onKey, true);
  document.body.append(backdrop);
  open.push(handle);
  const first = opts.body.querySelector<HTMLElement>('input, select, textarea') ?? bar.querySelector<HTMLElement>('button.primary') ?? close;
  first.focus();
  return handle;
}

let toasts: HTMLElement | null = null;

/** A short line at the bottom of the screen, read out by screen readers; gone after a few seconds. */
export function toast(text: string, kind: 'info' | 'error' = 'info'): void {
  if (!toasts || !document.contains(toasts)) {
    toasts = h('div', { className: 'vt-toasts', id: 'toasts' });
    toasts.setAttribute('role', 'status');
    toasts.setAttribute('aria-live', 'polite');
    document.body.append(toasts);
  }
  const t = h('div', { className: `vt-toast ${kind}`, textContent: text });
  toasts.append(t);
  setTimeout(() => t.remove(), kind === 'error' ? 8000 : 5000);
}

/** Ask before something that cannot be undone: resolves true when the user confirms. */
export function confirmDialog(title: string, text: string, confirm = 'Delete'): Promise<boolean> {
  return new Promise((resolve) => {
    let yes = false;
    const d = openDialog({
      title, id: 'confirm-dialog',
      body: h('p', { textContent: text }),
      actions: [{ label: 'Cancel' }, { label: confirm, primary: true, id: 'confirm-yes', run: () => { yes = true; } }],
      onClose: () => resolve(yes),
    });
    void d;
  });
}
