/**
 * The one rule for object keys, shared by every backend: store-relative paths with '/', no empty, '.' or '..'
 * segment, no leading '/', no backslash or control character. A key that passes is a safe relative file path
 * under a LocalBlobStore's folder and the same object name in a bucket, so both backends address the same keys.
 */
export function checkKey(key: string, what = 'key'): string {
  if (typeof key !== 'string' || key.length === 0) throw new Error(`storage ${what} is empty`);
  if (key.length > 1024) throw new Error(`storage ${what} "${key.slice(0, 40)}…" is longer than 1024 characters`);
  // eslint-disable-next-line no-control-regex
  if (/[\\\u0000-\u001f\u007f]/.test(key)) throw new Error(`storage ${what} "${key}" has a backslash or a control character`);
  if (key.startsWith('/')) throw new Error(`storage ${what} "${key}" starts with "/" (keys are relative)`);
  for (const part of key.split('/')) {
    if (part === '' || part === '.' || part === '..') throw new Error(`storage ${what} "${key}" has an empty, "." or ".." segment`);
  }
  return key;
}

/** A list/delete prefix: '' (everything) or a key prefix; it may end with '/' or in the middle of a name. */
export function checkPrefix(prefix: string): string {
  if (prefix === '') return prefix;
  checkKey(prefix.endsWith('/') ? prefix.slice(0, -1) : prefix, 'prefix');
  return prefix;
}
