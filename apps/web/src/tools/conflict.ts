/**
 * The dialog of a stale write: someone else changed the element since I read it. It shows their version
 * beside mine; I keep mine (written again over theirs) or discard mine (theirs stays). Closing it discards
 * mine: nothing is overwritten without a click that says so.
 */
import type { WorkspaceElement } from '../api.ts';
import { openDialog } from '../app/dialog.ts';
import { h } from '../app/dom.ts';

/** A readable summary of an element's data (text, not HTML). */
function describe(data: unknown): string {
  const d = data as Record<string, any> | null; // eslint-disable-line @typescript-eslint/no-explicit-any
  if (!d) return '(deleted)';
  const lines: string[] = [];
  if (d.title !== undefined) lines.push(`Title: ${d.title}`);
  if (d.text) lines.push(`Text: ${d.text}`);
  if (d.name !== undefined) lines.push(`Name: ${d.name}`);
  if (d.type && d.target === undefined) lines.push(`Type: ${d.type}`);
  const pt = d.target?.position ?? d.position;
  if (pt) lines.push(`At: ${pt.map((v: number) => v.toFixed(3)).join(', ')}`);
  const many = d.target?.polygon ?? d.polygon ?? d.points ?? d.line;
  if (many) lines.push(`${many.length} vertices, first ${many[0].map((v: number) => v.toFixed(3)).join(', ')}`);
  return lines.join('\n') || JSON.stringify(d, null, 1);
}

export function resolveConflict(mine: unknown, theirs: WorkspaceElement, what: 'edit' | 'delete'): Promise<'mine' | 'theirs'> {
  return new Promise((resolve) => {
    let choice: 'mine' | 'theirs' = 'theirs';
    const col = (title: string, text: string, id: string) => h('div', { className: 'vt-conflict-col', id },
      h('h3', { textContent: title }), h('pre', { textContent: text }));
    const body = h('div', { className: 'vt-conflict' },
      h('p', { textContent: what === 'edit'
        ? 'Someone else changed this while you were editing it. Keep your version or take theirs?'
        : 'Someone else changed this since you opened it. Delete it anyway or keep their version?' }),
      h('div', { className: 'vt-conflict-cols' },
        col(`Their version (${theirs.version})`, describe(theirs.data), 'conflict-theirs'),
        col(what === 'edit' ? 'Mine' : 'Mine: delete', what === 'edit' ? describe(mine) : '(deleted)', 'conflict-mine')));
    openDialog({
      title: 'Changed by someone else', body, id: 'conflict-dialog', wide: true,
      onClose: () => resolve(choice),
      actions: [
        { label: what === 'edit' ? 'Discard mine' : 'Keep theirs', id: 'conflict-discard', run: () => { choice = 'theirs'; } },
        { label: what === 'edit' ? 'Keep mine' : 'Delete anyway', id: 'conflict-keep', primary: true, run: () => { choice = 'mine'; } },
      ],
    });
  });
}
