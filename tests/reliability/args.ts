/** Tiny option parser and table printer shared by the campaign scripts (`--name value`, `--flag`, `--no-flag`). */
export function parseArgs(argv: string[], defaults: Record<string, string | number | boolean>): Record<string, string | number | boolean> {
  const o = { ...defaults };
  for (let i = 0; i < argv.length; i++) {
    const a = argv[i]!;
    if (!a.startsWith('--')) throw new Error(`unexpected argument "${a}"`);
    const [k, inline] = a.slice(2).split(/=(.*)/s);
    if (k!.startsWith('no-') && typeof defaults[k!.slice(3)] === 'boolean') { o[k!.slice(3)] = false; continue; }
    if (!(k! in defaults)) throw new Error(`unknown option --${k} (options: ${Object.keys(defaults).map((d) => `--${d}`).join(', ')})`);
    if (typeof defaults[k!] === 'boolean' && inline === undefined) { o[k!] = true; continue; }
    const v = inline ?? argv[++i];
    if (v === undefined) throw new Error(`--${k} needs a value`);
    if (typeof defaults[k!] === 'number') {
      const n = Number(v.replace(/_/g, '').replace(/k$/i, 'e3').replace(/m$/i, 'e6'));
      if (!Number.isFinite(n)) throw new Error(`--${k}: "${v}" is not a number`);
      o[k!] = n;
    } else o[k!] = v;
  }
  return o;
}

export function table(rows: (string | number)[][]): string {
  const s = rows.map((r) => r.map(String));
  const w = s[0]!.map((_, c) => Math.max(...s.map((r) => (r[c] ?? '').length)));
  return s.map((r) => r.map((v, c) => (c === 0 ? v.padEnd(w[c]!) : v.padStart(w[c]!))).join('  ')).join('\n');
}

export const mib = (b: number): string => `${(b / 2 ** 20).toFixed(0)} MiB`;
