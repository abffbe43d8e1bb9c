/** The small sheet of a picked point: its dataset, position, distance and every attribute, as text. */
import { pickRows, type PickedPoint } from '../panorama/requests.ts';

export class PointSheet {
  readonly root: HTMLDivElement;
  private readonly body: HTMLDivElement;
  private readonly title: HTMLElement;

  constructor(parent: HTMLElement) {
    this.root = document.createElement('div');
    this.root.id = 'thin-sheet';
    this.root.hidden = true;
    this.root.setAttribute('role', 'dialog');
    this.root.setAttribute('aria-label', 'Picked point');
    const head = document.createElement('div');
    head.className = 'head';
    this.title = document.createElement('b');
    const close = document.createElement('button');
    close.type = 'button'; close.id = 'thin-sheet-close'; close.textContent = 'Close';
    close.addEventListener('click', () => this.hide());
    head.append(this.title, close);
    this.body = document.createElement('div');
    this.body.className = 'rows';
    this.root.append(head, this.body);
    this.root.addEventListener('pointerdown', (e) => e.stopPropagation());
    parent.append(this.root);
  }

  hide(): void { this.root.hidden = true; }

  /** A point, or the line that says there is none there. */
  show(p: PickedPoint | null): void {
    this.body.replaceChildren();
    this.root.hidden = false;
    if (!p) { this.title.textContent = 'No point there'; return; }
    this.title.textContent = 'Point';
    for (const [k, v] of pickRows(p)) {
      const row = document.createElement('div');
      const a = document.createElement('span'), b = document.createElement('span');
      a.textContent = k; b.textContent = v;
      row.append(a, b);
      row.dataset.name = k;
      this.body.append(row);
    }
  }
}
