#!/usr/bin/env bash
# Prints the path of a SeaweedFS `weed` binary (the S3-compatible object store of the cluster mode and its tests),
# building it first when this machine has none. Built once per machine from the Go module proxy at a pinned version,
# cached outside the repository (never committed): about 8.5 min and 2.7 GB of module cache on the 2-core VM.
# `go install …/weed@VERSION` refuses this module (its go.mod has replace directives), so the module is downloaded,
# copied to a writable folder and built there.
set -euo pipefail
MODULE=github.com/seaweedfs/seaweedfs
VERSION=${SEAWEEDFS_VERSION:-v0.0.0-20261109003541-7506e5f91cd6}
CACHE=${VANTAGE_TOOLS_CACHE:-${XDG_CACHE_HOME:-$HOME/.cache}/vantage}
BIN="$CACHE/seaweedfs-$VERSION/weed"

if [ -n "${VANTAGE_WEED:-}" ] && [ -x "$VANTAGE_WEED" ]; then echo "$VANTAGE_WEED"; exit 0; fi
if [ -x "$BIN" ] && "$BIN" version >/dev/null 2>&1; then echo "$BIN"; exit 0; fi
command -v go >/dev/null || { echo "seaweedfs: Go is not installed (needed once to build SeaweedFS $VERSION)" >&2; exit 1; }

mkdir -p "$CACHE"
exec 9>"$CACHE/seaweedfs.lock"
flock 9   # two test processes building at once would both spend 8 minutes
if [ -x "$BIN" ] && "$BIN" version >/dev/null 2>&1; then echo "$BIN"; exit 0; fi

echo "seaweedfs: building weed $VERSION once for this machine (about 8 min; cached in $CACHE)" >&2
dir=$(go mod download -json "$MODULE@$VERSION" | sed -n 's/^[[:space:]]*"Dir": "\(.*\)",$/\1/p')
[ -d "$dir" ] || { echo "seaweedfs: go mod download of $MODULE@$VERSION gave no folder" >&2; exit 1; }
work="$CACHE/seaweedfs-$VERSION.src"
rm -rf "$work" && cp -r "$dir" "$work" && chmod -R u+w "$work"
(cd "$work" && GOFLAGS=-mod=mod go build -o "$BIN.tmp" ./weed) >&2
mv "$BIN.tmp" "$BIN"
rm -rf "$work"
echo "$BIN"
