/**
 * Check of an uploaded KML file: well-formed XML (XML 1.0 §2: one root element, tags nested and closed,
 * quoted attributes, no attribute twice, only the five predefined entities and character references) whose
 * root is <kml>. A DOCTYPE is refused outright, so no external entity (XXE) or entity expansion ("billion
 * laughs") can ever reach the browser's XML parser that Cesium's KmlDataSource uses; KML needs neither.
 * Errors name the line and column. This is a checker, not a parser: nothing is built from the file.
 */
import { isUtf8 } from 'node:buffer';
import { ContextFileError, utf16 } from './geojson-check.ts';

const NAME = /^[A-Za-z_:\u00C0-\uFFFF][A-Za-z0-9_:.\u00B7\u00C0-\uFFFF-]*/;
const PREDEFINED = new Set(['lt', 'gt', 'amp', 'quot', 'apos']);

/** Line and column (1-based) of an offset, for the error message. */
function where(s: string, i: number): string {
  let line = 1, col = 1;
  for (let k = 0; k < i && k < s.length; k++) {
    if (s.charCodeAt(k) === 10) { line++; col = 1; } else col++;
  }
  return `line ${line}, column ${col}`;
}

/** Entity and character references in text or an attribute value, from `from` to `to`. */
function references(s: string, from: number, to: number, fail: (i: number, m: string) => never): void {
  for (let i = s.indexOf('&', from); i !== -1 && i < to; i = s.indexOf('&', i + 1)) {
    const semi = s.indexOf(';', i);
    const ref = semi === -1 || semi > to ? '' : s.slice(i + 1, semi);
    if (/^#[0-9]{1,7}$/.test(ref) || /^#x[0-9A-Fa-f]{1,6}$/.test(ref)) {
      const cp = ref[1] === 'x' ? parseInt(ref.slice(2), 16) : parseInt(ref.slice(1), 10);
      if (cp === 0 || cp > 0x10ffff) fail(i, `&${ref}; is not a character`);
      continue;
    }
    if (PREDEFINED.has(ref)) continue;
    if (!ref) fail(i, 'a "&" starts a reference (&amp; &lt; …): write "&amp;" for the character');
    fail(i, `the entity &${ref.slice(0, 40)}; is not defined (KML files use only &lt; &gt; &amp; &quot; &apos;)`);
  }
}

/** Checks the bytes of a KML upload; answers the number of Placemarks (the features Cesium draws). */
export function parseKml(buf: Buffer): { features: number } {
  const stop: (m: string) => never = (m) => { throw new ContextFileError(m); };
  if (buf.length === 0) stop('the file is empty');
  if (buf[0] === 0x50 && buf[1] === 0x4b) stop('this is a ZIP archive (KMZ?): upload the .kml inside it');
  if (!isUtf8(buf)) stop(utf16(buf) ? 'the file is UTF-16: upload KML as UTF-8' : 'the file is not valid UTF-8 (upload KML as UTF-8)');
  let s = buf.toString('utf8');
  if (s.charCodeAt(0) === 0xfeff) s = s.slice(1);
  const fail: (i: number, m: string) => never = (i, m) => stop(`${where(s, i)}: ${m}`);

  const stack: { name: string; at: number }[] = [];
  let i = 0, root: string | null = null, rootClosed = false, placemarks = 0;
  const outside = () => stack.length === 0;
  while (i < s.length) {
    const lt = s.indexOf('<', i);
    const textEnd = lt === -1 ? s.length : lt;
    if (textEnd > i) {
      if (outside() && /\S/.test(s.slice(i, textEnd))) fail(i + s.slice(i, textEnd).search(/\S/), 'text outside the root element');
      if (s.slice(i, textEnd).includes(']]>')) fail(i + s.slice(i, textEnd).indexOf(']]>'), '"]]>" is not allowed in text');
      references(s, i, textEnd, fail);
    }
    if (lt === -1) break;
    i = lt;
    if (s.startsWith('<?', i)) {
      const end = s.indexOf('?>', i + 2);
      if (end === -1) fail(i, 'a processing instruction "<?" is never closed with "?>"');
      const pi = s.slice(i + 2, end);
      if (/^xml(\s|$)/i.test(pi)) {
        if (i !== 0) fail(i, 'the XML declaration <?xml …?> must come first in the file');
        const enc = /encoding\s*=\s*["']([^"']*)["']/.exec(pi)?.[1];
        if (enc && !/^utf-?8$/i.test(enc)) fail(i, `the file declares the encoding ${enc.slice(0, 40)}: upload KML as UTF-8`);
      }
      i = end + 2;
    } else if (s.startsWith('<!--', i)) {
      const end = s.indexOf('-->', i + 4);
      if (end === -1) fail(i, 'a comment "<!--" is never closed with "-->"');
      if (s.slice(i + 4, end).includes('--')) fail(i, '"--" is not allowed inside a comment');
      i = end + 3;
    } else if (s.startsWith('<![CDATA[', i)) {
      if (outside()) fail(i, 'CDATA outside the root element');
      const end = s.indexOf(']]>', i + 9);
      if (end === -1) fail(i, 'a CDATA section is never closed with "]]>"');
      i = end + 3;
    } else if (/^<!DOCTYPE/i.test(s.slice(i, i + 9)) || /^<!ENTITY/i.test(s.slice(i, i + 8))) {
      fail(i, 'DOCTYPE and ENTITY declarations are refused (they can read files or expand without bound; KML needs none)');
    } else if (s.startsWith('<!', i)) {
      fail(i, 'a markup declaration "<!" is not allowed here');
    } else if (s.startsWith('</', i)) {
      const m = NAME.exec(s.slice(i + 2, i + 2 + 400));
      if (!m) fail(i, 'an end tag "</" without a name');
      const name = m[0];
      const close = /^\s*>/.exec(s.slice(i + 2 + name.length, i + 2 + name.length + 100));
      if (!close) fail(i, `the end tag </${name} is not closed with ">"`);
      const open = stack.pop();
      if (!open) fail(i, `the end tag </${name}> has no start tag`);
      if (open.name !== name) fail(i, `the end tag </${name}> does not match <${open.name}> (opened at ${where(s, open.at)})`);
      if (outside()) rootClosed = true;
      i += 2 + name.length + close[0].length;
    } else {
      const m = NAME.exec(s.slice(i + 1, i + 1 + 400));
      if (!m) fail(i, 'a "<" that starts no tag: write "&lt;" for the character');
      const name = m[0];
      if (outside()) {
        if (rootClosed) fail(i, `a second root element <${name}>: a file has one`);
        if (name.replace(/^.*:/, '') !== 'kml') fail(i, `the root element is <${name}>, not <kml>: this is not a KML file`);
        root = name;
      }
      let j = i + 1 + name.length;
      const attrs = new Set<string>();
      for (;;) {
        const ws = /^\s*/.exec(s.slice(j, j + 1000))![0];
        j += ws.length;
        if (j >= s.length) fail(i, `the tag <${name} is never closed with ">"`);
        if (s.startsWith('/>', j)) { j += 2; break; }
        if (s[j] === '>') { stack.push({ name, at: i }); j += 1; break; }
        if (!ws) fail(j, `a space is needed before the next attribute of <${name}>`);
        const a = NAME.exec(s.slice(j, j + 400));
        if (!a) fail(j, `unexpected "${s[j]}" in the tag <${name}>`);
        if (attrs.has(a[0])) fail(j, `the attribute ${a[0]} appears twice in <${name}>`);
        attrs.add(a[0]);
        j += a[0].length;
        const eq = /^\s*=\s*/.exec(s.slice(j, j + 1000));
        if (!eq) fail(j, `the attribute ${a[0]} of <${name}> has no value (write ${a[0]}="…")`);
        j += eq[0].length;
        const q = s[j];
        if (q !== '"' && q !== "'") fail(j, `the value of ${a[0]} is not in quotes`);
        const end = s.indexOf(q, j + 1);
        if (end === -1) fail(j, `the value of ${a[0]} is never closed`);
        if (s.slice(j + 1, end).includes('<')) fail(j, `"<" inside the value of ${a[0]}: write "&lt;"`);
        references(s, j + 1, end, fail);
        j = end + 1;
      }
      if (name.replace(/^.*:/, '') === 'Placemark') placemarks++;
      if (outside()) rootClosed = true; // a self-closed root
      i = j;
    }
  }
  if (stack.length) fail(stack[stack.length - 1].at, `<${stack[stack.length - 1].name}> is never closed`);
  if (!root) stop('no <kml> root element: this is not a KML file');
  return { features: placemarks };
}
