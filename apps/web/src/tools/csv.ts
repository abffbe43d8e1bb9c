/** CSV of a measurement (RFC 4180: comma, CRLF, quotes doubled) and its download; numbers in full precision. */

export type Cell = string | number | null | undefined;

const cell = (v: Cell): string => {
  if (v === null || v === undefined) return '';
  const s = typeof v === 'number' ? (Number.isFinite(v) ? String(v) : '') : v;
  return /[",\r\n]/.test(s) || /^\s|\s$/.test(s) ? `"${s.replace(/"/g, '""')}"` : s;
};

export function toCsv(rows: Cell[][]): string {
  return rows.map((r) => r.map(cell).join(',')).join('\r\n') + '\r\n';
}

/** Offer text as a file download (a blob link: the data is in this tab already). */
export function download(name: string, text: string, type = 'text/csv'): void {
  const url = URL.createObjectURL(new Blob([text], { type: `${type};charset=utf-8` }));
  const a = document.createElement('a');
  a.href = url;
  a.download = name;
  a.style.display = 'none';
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 10_000);
}

/** A number for a person: up to `digits` decimals, with its unit. */
export const fmt = (v: number | null | undefined, unit: string, digits = 3): string =>
  v === null || v === undefined || !Number.isFinite(v) ? '–' : `${v.toLocaleString('en-US', { maximumFractionDigits: digits })}${unit ? ` ${unit}` : ''}`;

export const xyz = (p: readonly number[]): string => p.map((v) => v.toFixed(3)).join(', ');
