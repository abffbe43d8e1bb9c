/**
 * Redis pub-sub between the server processes of a cluster: what one replica tells the others at once (the
 * change feed moved, a presence heartbeat). Fire-and-forget by nature: a message published while a process is
 * disconnected is lost to it, so receivers never depend on it alone (change streams resume from the `changes`
 * table by seq and poll it as a safety net; presence is refreshed by the next heartbeat).
 *
 * One connection to publish and one subscriber connection per process (a Redis connection in subscribe mode
 * can do nothing else), whatever the number of channels and listeners; ioredis reconnects both and
 * re-subscribes the channels by itself.
 */
import type { Redis } from 'ioredis';
import { connectRedis } from './connection.ts';

export interface PubSub {
  publish(channel: string, message: string): Promise<void>;
  /** Calls `fn` with every message on the channel (this process's own included); resolves to the unsubscribe. */
  subscribe(channel: string, fn: (message: string) => void): Promise<() => Promise<void>>;
  close(): Promise<void>;
}

export async function openPubSub(redisUrl: string): Promise<PubSub> {
  const pub = await connectRedis(redisUrl, { blocking: false, what: '--redis', name: 'vantage-pub' });
  let sub: Redis;
  try {
    // Blocking-style options: a SUBSCRIBE waits out a reconnect rather than failing.
    sub = await connectRedis(redisUrl, { blocking: true, what: '--redis', name: 'vantage-sub' });
  } catch (e) {
    pub.disconnect();
    throw e;
  }
  const listeners = new Map<string, Set<(message: string) => void>>();
  sub.on('message', (channel: string, message: string) => {
    for (const fn of listeners.get(channel) ?? []) {
      try { fn(message); } catch { /* one listener's failure must not stop the others */ }
    }
  });
  let closed = false;
  return {
    async publish(channel, message) {
      if (closed) return;
      await pub.publish(channel, message);
    },
    async subscribe(channel, fn) {
      if (closed) throw new Error('pub-sub: closed');
      let set = listeners.get(channel);
      if (!set) {
        listeners.set(channel, (set = new Set()));
        await sub.subscribe(channel);
      }
      set.add(fn);
      return async () => {
        const s = listeners.get(channel);
        if (!s?.delete(fn) || s.size) return;
        listeners.delete(channel);
        if (!closed) await sub.unsubscribe(channel).catch(() => undefined);
      };
    },
    async close() {
      if (closed) return;
      closed = true;
      listeners.clear();
      await Promise.all([pub.quit().catch(() => pub.disconnect()), sub.quit().catch(() => sub.disconnect())]);
    },
  };
}
