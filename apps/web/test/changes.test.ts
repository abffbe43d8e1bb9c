/**
 * The workspace change stream client (api.ts `followWorkspace`) against a scripted server: fetch and the
 * clock are the test's own, so that reconnects and their waits can be counted.
 */
import { afterEach, beforeEach, describe, expect, it, vi } from 'vitest';
import { accessEndedLine, followWorkspace, type AccessEnded } from '../src/api.ts';

/** One answer of the scripted server: a stream of these SSE blocks, an HTTP status, or a refused connection. */
type Answer = string[] | number | 'refused';

const change = (seq: number) => `id: ${seq}\nevent: element.created\ndata: ${JSON.stringify({ type: 'element.created', by: 'u1', element: { id: `e${seq}` } })}`;
const ended = (code: string) => `event: access.ended\ndata: ${JSON.stringify({ type: 'access.ended', code, message: `server says ${code}` })}`;

/** Answers requests in order; past the script, a connection that never answers (nothing more is expected). */
function server(script: Answer[]) {
  const urls: string[] = [];
  const fetch = vi.fn(async (url: string): Promise<Response> => {
    urls.push(url);
    const a = script[urls.length - 1];
    if (a === undefined) return new Promise<Response>(() => {});
    if (a === 'refused') throw new TypeError('fetch failed');
    if (typeof a === 'number') return new Response('{"error":"no"}', { status: a });
    return new Response(a.map((b) => `${b}\n\n`).join(''), { headers: { 'Content-Type': 'text/event-stream' } });
  });
  vi.stubGlobal('fetch', fetch);
  return urls;
}

/** Follows workspace w1 from seq 3; what arrived and how the stream ended. */
function follow() {
  const events: string[] = [];
  const ends: AccessEnded[] = [];
  const stop = followWorkspace('w1', 3, (e) => events.push(e.element!.id), (e) => ends.push(e));
  return { events, ends, stop };
}

/** Runs the client for `ms` of fake time, letting every stream read and timer in between settle. */
const elapse = (ms: number) => vi.advanceTimersByTimeAsync(ms);

beforeEach(() => { vi.useFakeTimers(); });
afterEach(() => { vi.useRealTimers(); vi.unstubAllGlobals(); });

describe('workspace change stream', () => {
  it('stops when the server ends access (revoked link), and says why', async () => {
    const urls = server([[change(4), change(5), ended('link_revoked')]]);
    const f = follow();
    await elapse(60_000);
    expect(f.events).toEqual(['e4', 'e5']);
    expect(urls).toEqual(['/api/workspaces/w1/events?since=3']); // no reconnect
    expect(f.ends).toEqual([{ type: 'access.ended', code: 'link_revoked', message: 'server says link_revoked' }]);
    expect(accessEndedLine(f.ends[0])).toBe('This share link was revoked or has expired');
    f.stop();
  });

  it('every code but server_stopping is final', async () => {
    for (const code of ['session_ended', 'token_revoked', 'user_disabled', 'access_removed']) {
      const urls = server([[ended(code)]]);
      const f = follow();
      await elapse(60_000);
      expect(urls).toHaveLength(1);
      expect(f.ends.map((e) => e.code)).toEqual([code]);
      expect(accessEndedLine(f.ends[0])).not.toMatch(/server says/); // a line of the viewer's own
      f.stop();
    }
  });

  it('a stopping server is reconnected to with backoff, resuming after the last change', async () => {
    const urls = server([[change(4), ended('server_stopping')], 'refused', 'refused', 503, [change(5)], 'refused']);
    const f = follow();
    await elapse(999);
    expect(urls).toHaveLength(1);
    await elapse(1); // 1 s after the stop, then 2, 4 and 8 s while the server is away
    expect(urls).toHaveLength(2);
    await elapse(2000 + 4000 - 1);
    expect(urls).toHaveLength(3);
    await elapse(1);
    expect(urls).toHaveLength(4);
    await elapse(8000);
    expect(urls).toHaveLength(5);
    expect(urls.slice(1).every((u) => u.endsWith('?since=4'))).toBe(true);
    expect(f.events).toEqual(['e4', 'e5']);
    // Back and streaming again: the next drop waits 1 s anew.
    await elapse(1000);
    expect(urls).toHaveLength(6);
    expect(urls[5]).toMatch(/since=5$/);
    expect(f.ends).toEqual([]);
    f.stop();
  });

  it('a reconnect refused for want of access (404) is final too', async () => {
    const urls = server([[change(4)], 404]);
    const f = follow();
    await elapse(60_000);
    expect(urls).toHaveLength(2);
    expect(f.ends.map((e) => e.code)).toEqual(['no_access']);
    expect(accessEndedLine(f.ends[0])).toBe('This workspace is no longer available to you');
    f.stop();
  });

  it('stop() ends following', async () => {
    const urls = server([[change(4)], [change(5)]]);
    const f = follow();
    await elapse(0);
    f.stop();
    await elapse(60_000);
    expect(urls).toHaveLength(1);
    expect(f.events).toEqual(['e4']);
  });
});
