/**
 * Connections to Redis for the queue: one URL syntax (redis://[user:pass@]host:port[/db]), checked up front
 * with an error naming the parameter, and a PING within a few seconds so that a wrong address is an error
 * rather than ioredis reconnecting forever in the background.
 */
import { Redis, type RedisOptions } from 'ioredis';

/** The URL checked: redis:// or rediss://, a host, an optional port and database number. */
export function checkRedisUrl(url: string, what = '--redis'): URL {
  let u: URL;
  try {
    u = new URL(url);
  } catch {
    throw new Error(`${what} "${url}" is not a URL; expected redis://host:port (e.g. redis://127.0.0.1:6379)`);
  }
  if (u.protocol !== 'redis:' && u.protocol !== 'rediss:') throw new Error(`${what} "${url}": the scheme must be redis:// or rediss://, not ${u.protocol}//`);
  if (!u.hostname) throw new Error(`${what} "${url}" names no host; expected redis://host:port`);
  if (u.pathname && u.pathname !== '/' && !/^\/\d+$/.test(u.pathname)) throw new Error(`${what} "${url}": the path must be a database number (/0), not ${u.pathname}`);
  return u;
}

/**
 * An ioredis connection. `blocking`: what BullMQ's workers and QueueEvents need (`maxRetriesPerRequest: null`,
 * commands wait out a reconnect instead of failing after 20 tries); the producer side keeps ioredis's
 * default so that an add against a Redis that went away fails instead of hanging.
 */
export async function connectRedis(url: string, o: { blocking: boolean; what?: string; name?: string }): Promise<Redis> {
  checkRedisUrl(url, o.what);
  const opts: RedisOptions = {
    lazyConnect: true,
    connectionName: o.name,
    ...(o.blocking ? { maxRetriesPerRequest: null } : {}),
  };
  const redis = new Redis(url, opts);
  // Errors while connected are reconnected by ioredis; the first connection's are reported below.
  redis.on('error', () => undefined);
  const timeout = new Promise<never>((_, reject) => setTimeout(() => reject(new Error('timeout')), 5000).unref());
  try {
    await Promise.race([redis.connect().then(() => redis.ping()), timeout]);
  } catch (e) {
    redis.disconnect();
    const why = (e as Error).message === 'timeout' ? 'no answer within 5 s' : (e as Error).message;
    throw new Error(`${o.what ?? '--redis'} ${url}: cannot reach Redis (${why})`);
  }
  return redis;
}
