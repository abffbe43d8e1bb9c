#!/usr/bin/env bash
# Starts Vantage on the embedded default: a generated two-epoch demo site ingested into a local store
# (sqlite catalog + files under .vantage/), classified (layer "classes" on epoch 2) and compared (layer
# "change" on epoch 1: M3C2 epoch 1 -> epoch 2, with change regions), served with the web viewer.
# Installs what it lacks first; every step already done is skipped, so running it again just serves.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
STORE="${VANTAGE_STORE:-.vantage/store}"
POINTS="${VANTAGE_DEMO_POINTS:-2M}"
DEMO=".vantage/demo-${POINTS}.laz"
E1="demo-${POINTS,,}-epoch1"
E2="demo-${POINTS,,}-epoch2"
PORT="${VANTAGE_PORT:-8080}"
HOST="${VANTAGE_HOST:-127.0.0.1}"
mkdir -p .vantage

# generate --epochs 2 writes demo-2M-epoch1.laz, demo-2M-epoch2.laz (and demo-2M-changes.json, the truth).
F1=".vantage/demo-${POINTS}-epoch1.laz"
F2=".vantage/demo-${POINTS}-epoch2.laz"
if [ ! -f "$F1" ] || [ ! -f "$F2" ]; then
  npx vantage generate --points "$POINTS" --epochs 2 --out "$DEMO"
fi

# Datasets and their layers as the store has them now (one line each: "id layer layer …").
inventory() {
  npx vantage datasets "$STORE" --json 2>/dev/null | node -e '
    let s = ""; process.stdin.on("data", (d) => (s += d)).on("end", () => {
      for (const d of JSON.parse(s || "{\"datasets\":[]}").datasets) console.log([d.id, ...(d.layers ?? [])].join(" "));
    });' || true
}
# has ID [LAYER]: the dataset is in the store (and has that layer), as of the last inventory.
INV="$(inventory)"
has() { grep -qE "^$1( .*)?${2:+ $2}( |\$)" <<<"$INV"; }

has "$E1" || npx vantage ingest "$F1" --into "$STORE"
has "$E2" || npx vantage ingest "$F2" --into "$STORE"
INV="$(inventory)"

# The plans of pipelines/ on the stored datasets: their file reader and writer become readers.dataset and
# writers.attributes (the twin switch), so the results are layers the viewer colours by.
if ! has "$E2" classes; then
  echo "classifying $E2 (pipelines/classify.json -> layer classes)" >&2
  npx vantage run pipelines/classify.json --set read.dataset="$E2" --set read.store="$STORE" \
    --set write.layer=classes --set write.store="$STORE"
fi
if ! has "$E1" change; then
  echo "comparing $E1 with $E2 (pipelines/change-detection.json -> layer change)" >&2
  npx vantage run pipelines/change-detection.json --set before.dataset="$E1" --set before.store="$STORE" \
    --set after.dataset="$E2" --set after.store="$STORE" --set write.layer=change --set write.store="$STORE"
fi

# Context rasters (pipelines/context.json: DTM, DSM, orthophoto beside each dataset; the globe's terrain and
# imagery), after the classification so that epoch 2's DTM stands on the classifier's ground.
for id in "$E1" "$E2"; do
  if ! compgen -G "$STORE/datasets/$id@*/rasters/index.json" >/dev/null; then
    echo "building the context rasters of $id (pipelines/context.json)" >&2
    npx vantage run pipelines/context.json --set read.dataset="$id" --set read.store="$STORE" --set write.store="$STORE"
  fi
done

# Datasets are private by default; the demo is for everyone who opens the viewer.
for id in "$E1" "$E2"; do npx vantage access "$id" --store "$STORE" --public >/dev/null; done
npx vantage datasets "$STORE"

# A store without users gets one administrator, so the web app can be signed in to at once (upload, workspaces,
# measurements, share links). Its first password is random, written once to a file only this user can read, never
# into the store; the app's "Change password" replaces it (then delete the file).
PWFILE=".vantage/admin-password"
if [ "$(npx vantage user list --store "$STORE" --json | node -e 'let s="";process.stdin.on("data",(d)=>(s+=d)).on("end",()=>console.log(JSON.parse(s).users.length))')" = 0 ]; then
  (umask 077; node -e 'process.stdout.write(require("node:crypto").randomBytes(15).toString("base64url"))' > "$PWFILE")
  npx vantage user add admin --store "$STORE" --admin --display-name Administrator --password-stdin < "$PWFILE" >/dev/null
fi
SIGNIN='sign in with the top bar'
[ -f "$PWFILE" ] && SIGNIN="$SIGNIN as admin, password in $PWFILE (change it in the app, then delete the file)"
BASE="http://${HOST}:${PORT}/"
cat >&2 <<EOF

Open the viewer:
  classes of epoch 2:  ${BASE}#ds=${E2}&style=classification&cls=classes.classification
  changes epoch 1->2:  ${BASE}#ds=${E1}&style=attribute&attr=change.change_distance&ramp=diverging&regions=change
The web app (library, upload, workspaces, measuring, sharing): ${BASE}#library, ${SIGNIN}.
On a phone (server-rendered panoramas, no point downloads): ${BASE}thin#ds=${E2}&style=classification&cls=classes.classification
In a WebXR headset (stereo panoramas): ${BASE}xr#ds=${E2}

EOF
# Serve the store and the viewer; open one of the URLs above in a browser (the panel's "Significant only"
# then hides the points without a significant change).
exec npx vantage serve --store "$STORE" --port "$PORT" --host "$HOST"
