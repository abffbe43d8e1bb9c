export { freePort, httpAnswers, spawnService, stopPid, tcpOpen, waitReady, type RunningService, type ServiceProcess, type SpawnOptions } from './services/process.ts';
export { postgresBinDir, startPostgres, stopPostgres, type PostgresOptions, type RunningPostgres } from './services/postgres.ts';
export { NGINX_BIN, NGINX_STATUS_PATH, nginxConfig, startNginx, type NginxOptions, type RunningNginx } from './services/nginx.ts';
export { redisPing, startRedis, stopRedis, REDIS_SERVER, type RedisOptions } from './services/redis.ts';
export { startSeaweedfs, weedBinary, type SeaweedfsService } from './services/seaweedfs.ts';
