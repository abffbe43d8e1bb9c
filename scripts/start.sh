#!/usr/bin/env bash
# Starts Vantage on the embedded default: a generated demo scene ingested into a local store
# (sqlite catalog + files under .vantage/), served with the web viewer. Installs what it lacks first.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
STORE="${VANTAGE_STORE:-.vantage/store}"
POINTS="${VANTAGE_DEMO_POINTS:-2M}"
DEMO=".vantage/demo-${POINTS}.laz"
mkdir -p .vantage
if [ ! -f "$DEMO" ]; then
  npx vantage generate --points "$POINTS" --out "$DEMO"
fi
if ! npx vantage datasets "$STORE" --json 2>/dev/null | grep -q "\"id\": \"demo-${POINTS,,}\""; then
  npx vantage ingest "$DEMO" --into "$STORE"
fi
# Datasets are private by default; the demo is for everyone who opens the viewer.
npx vantage access "demo-${POINTS,,}" --store "$STORE" --public >/dev/null
npx vantage datasets "$STORE"
# Serve the store and the viewer; open the printed URL in a browser.
exec npx vantage serve --store "$STORE" --port "${VANTAGE_PORT:-8080}" --host "${VANTAGE_HOST:-127.0.0.1}"
