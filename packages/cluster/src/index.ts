export { freePort, httpAnswers, spawnService, stopPid, tcpOpen, waitReady, type RunningService, type ServiceProcess, type SpawnOptions } from './services/process.ts';
export { postgresBinDir, startPostgres, stopPostgres, type PostgresOptions, type RunningPostgres } from './services/postgres.ts';
