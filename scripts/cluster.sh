#!/usr/bin/env bash
# The local cluster: SeaweedFS (S3), PostgreSQL, Redis, `vantage serve` replicas behind nginx and `vantage worker`
# processes, all on loopback, data under ${VANTAGE_CLUSTER_DIR:-.vantage/cluster}; the load balancer at
# http://127.0.0.1:${VANTAGE_CLUSTER_PORT:-8081}. scripts/cluster.ts says what each command does.
#   scripts/cluster.sh up       installs what it lacks, starts what is not running, returns once every part answers
#   scripts/cluster.sh down     stops every part (the data stays)
#   scripts/cluster.sh status   each part and whether it answers (exit code 0 only when all do)
set -euo pipefail
cd "$(dirname "$0")/.."
case "${1:-}" in
  up)
    # VANTAGE_CLUSTER_NO_SETUP=1 skips the install checks (a machine that is set up already).
    if [ -z "${VANTAGE_CLUSTER_NO_SETUP:-}" ]; then
      bash scripts/setup.sh
      bash scripts/setup-cluster.sh
    fi ;;
  down|status) ;;
  *) echo "usage: scripts/cluster.sh up|down|status" >&2; exit 2 ;;
esac
exec node --import tsx scripts/cluster.ts "$1"
