#!/usr/bin/env bash
# Installs what Vantage needs and lacks: Debian packages, npm dependencies, the WASM kernels.
# Safe to run any number of times; each step is skipped when already done.
set -euo pipefail
cd "$(dirname "$0")/.."

# python3-owslib: the real OGC API client tests/owslib.test.ts drives the processes API with.
APT_PACKAGES=(emscripten node-acorn libnanoflann-dev libeigen3-dev chromium python3-owslib)

missing=()
for p in "${APT_PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing Debian packages: ${missing[*]}" >&2
  SUDO=""
  [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

# npm ci when node_modules is missing or older than the lock file.
if [ ! -f node_modules/.package-lock.json ] || [ package-lock.json -nt node_modules/.package-lock.json ]; then
  echo "setup: npm ci" >&2
  npm ci --no-audit --no-fund --loglevel=error
fi

bash wasm/build.sh
node scripts/build.mjs
