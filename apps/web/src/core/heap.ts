/** Binary max-heap keyed by priority (the traversal's queue: largest screen-space error first). */
export class Heap<T> {
  private a: { p: number; v: T }[] = [];
  get size() { return this.a.length; }
  push(v: T, p: number) {
    const a = this.a; a.push({ p, v });
    let i = a.length - 1;
    while (i > 0) { const j = (i - 1) >> 1; if (a[j].p >= a[i].p) break; [a[i], a[j]] = [a[j], a[i]]; i = j; }
  }
  pop(): T | undefined {
    const a = this.a; if (!a.length) return undefined;
    const top = a[0]; const last = a.pop()!;
    if (a.length) {
      a[0] = last; let i = 0;
      for (;;) {
        const l = 2 * i + 1, r = l + 1; let m = i;
        if (l < a.length && a[l].p > a[m].p) m = l;
        if (r < a.length && a[r].p > a[m].p) m = r;
        if (m === i) break; [a[i], a[m]] = [a[m], a[i]]; i = m;
      }
    }
    return top.v;
  }
}
