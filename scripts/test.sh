#!/usr/bin/env bash
# Runs every test: type check, manifests against imports, then the vitest suites (unit, real-data, CLI). Installs what it lacks first.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
# PostgreSQL, Redis, nginx and SeaweedFS for the cluster tests (tests/cluster.test.ts and the suites that also run on PostgreSQL).
bash scripts/setup-cluster.sh
echo "== type check" >&2
npx tsc -p tsconfig.json --noEmit
echo "== package manifests" >&2
node scripts/check-deps.mjs
echo "== tests" >&2
mkdir -p .tmp
set +e
npx vitest run --reporter=default --reporter=json --outputFile.json=.tmp/vitest.json "$@"
rc=$?
set -e
if [ -f .tmp/vitest.json ]; then
  node -e 'const r=require("./.tmp/vitest.json"); console.log(`${r.numPassedTests} passed, ${r.numFailedTests} failed, ${r.numPendingTests + (r.numTodoTests||0)} skipped`)'
fi
exit $rc
