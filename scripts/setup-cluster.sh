#!/usr/bin/env bash
# Installs what cluster mode and its tests need and lack: Debian's PostgreSQL, Redis and nginx (their
# binaries only: tests and scripts/cluster.sh start their own instances on loopback, with data in their own
# folders, and stop them), and a SeaweedFS `weed` binary (built once per machine, scripts/seaweedfs.sh).
# Safe to run any number of times; each step is skipped when already done.
set -euo pipefail
cd "$(dirname "$0")/.."

missing=()
command -v redis-server >/dev/null || [ -x /usr/bin/redis-server ] || missing+=(redis-server)
ls /usr/lib/postgresql/*/bin/postgres >/dev/null 2>&1 || missing+=(postgresql)
command -v nginx >/dev/null || [ -x /usr/sbin/nginx ] || missing+=(nginx-light)
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing Debian packages: ${missing[*]}" >&2
  SUDO=""
  [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  $SUDO apt-get update -qq
  # policy-rc.d keeps the packages' own system services from starting: ours run on ports of their own.
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

bash scripts/seaweedfs.sh >/dev/null
