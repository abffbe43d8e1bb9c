export { alive, freePort, httpAnswers, spawnService, stopPid, tcpOpen, waitReady, type RunningService, type ServiceProcess, type SpawnOptions } from './services/process.ts';
export { postgresBinDir, startPostgres, stopPostgres, type PostgresOptions, type RunningPostgres } from './services/postgres.ts';
export { NGINX_BIN, NGINX_STATUS_PATH, nginxConfig, startNginx, type NginxOptions, type RunningNginx } from './services/nginx.ts';
export { redisPing, startRedis, stopRedis, REDIS_SERVER, type RedisOptions } from './services/redis.ts';
export { startSeaweedfs, weedBinary, type SeaweedfsService } from './services/seaweedfs.ts';
export { CLUSTER_FLAGS, clusterEnv, clusterSettings, describeClusterSettings, isClusterMode, redactUrl, type ClusterSetting, type ClusterSettings } from './config.ts';
export { REPO_ROOT, WORKER_READY, clusterPort, startLocalCluster, startServer, startWorker, type LocalCluster, type LocalClusterOptions } from './local.ts';
