#!/usr/bin/env bash
# Installs what Vantage needs and lacks: Debian packages, npm dependencies, the WASM kernels.
# Safe to run any number of times; each step is skipped when already done.
set -euo pipefail
cd "$(dirname "$0")/.."

# python3-owslib: the real OGC API client tests/owslib.test.ts drives the processes API with.
# python3-venv: the venv below (laspy for the COPC tests).
APT_PACKAGES=(emscripten node-acorn libnanoflann-dev libeigen3-dev chromium python3-owslib python3-venv)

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

# A Python venv with laspy's COPC reader (lazrs): tests/export-copc.test.ts and tests/export-3dtiles-real.test.ts
# read Vantage's COPC back with it (tests/export-fixture.ts laspyPython finds it); npm run bench:export adds
# py3dtiles to it on demand. Pinned (numpy 2.3: what py3dtiles' numba accepts, so adding it changes nothing here);
# skipped while the import works; --clear rebuilds a broken one.
PY_VENV=.vantage/py
if ! "$PY_VENV/bin/python" -c "import laspy, lazrs" >/dev/null 2>&1; then
  echo "setup: Python venv $PY_VENV (laspy, lazrs, numpy)" >&2
  mkdir -p .vantage
  python3 -m venv --clear "$PY_VENV"
  "$PY_VENV/bin/python" -m pip install -q --disable-pip-version-check 'laspy[lazrs]==2.7.0' 'lazrs==0.8.2' 'numpy==2.3.5'
fi

bash wasm/build.sh
node scripts/build.mjs
