#!/usr/bin/env bash
# Build every wasm/src/<name>.cpp into wasm/build/<name>.wasm (standalone wasm,
# no emscripten JS glue; packages/wasm-kernels instantiates the modules itself).
#
#   bash wasm/build.sh          # incremental: skips up-to-date outputs
#   bash wasm/build.sh --force  # rebuild everything
#
# Exports are taken from the sources: every function declared with the
# KEXPORT macro, plus malloc/free. A source may carry per-file directives:
#   // wasm-build: exceptions=ignore   (drop -fno-exceptions, e.g. for nanoflann)
#   // wasm-build: env-imports         (undefined functions become env imports the loader provides)
# Only tested with Debian's emscripten 3.1.6.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
src_dir="$here/src"
out_dir="$here/build"
force=0
[[ "${1:-}" == "--force" ]] && force=1

EMCC="${EMCC:-emcc}"
if ! command -v "$EMCC" >/dev/null 2>&1; then
  echo "wasm/build.sh: '$EMCC' not found. Install emscripten first:" >&2
  echo "  sudo apt-get install emscripten node-acorn" >&2
  exit 127
fi
# Debian's emscripten needs node-acorn from the system node path.
export NODE_PATH="${NODE_PATH:+$NODE_PATH:}/usr/share/nodejs"

mkdir -p "$out_dir/include"
# Serialise concurrent invocations (e.g. several test files' beforeAll): later
# callers wait, then find everything up to date.
if command -v flock >/dev/null 2>&1; then
  exec 9>"$out_dir/.build.lock"
  flock 9
fi
# emcc uses its own sysroot, so /usr/include is not on the include path; expose
# only the header-only libraries we need (nanoflann; Eigen has its own dir).
if [[ -f /usr/include/nanoflann.hpp && ! -e "$out_dir/include/nanoflann.hpp" ]]; then
  ln -sf /usr/include/nanoflann.hpp "$out_dir/include/nanoflann.hpp"
fi
inc_flags=(-I"$out_dir/include" -I"$src_dir")
[[ -d /usr/include/eigen3 ]] && inc_flags+=(-isystem /usr/include/eigen3)

# No -msimd128: measured no gain for these kernels (a Morton code kernel, since
# removed, was even slower with clang 14's i64x2 autovectorisation; a 4-wide
# intrinsics scan of the kNN columns was 15-20 % slower than the scalar one) and
# it would exclude browsers without wasm SIMD.
common=(
  -std=c++17 -O3 -Wall -Wextra -Wno-unused-parameter
  --no-entry -sSTANDALONE_WASM
  -sALLOW_MEMORY_GROWTH=1 -sINITIAL_MEMORY=33554432 -sMAXIMUM_MEMORY=4294967296
  -sTOTAL_STACK=1048576  # emscripten 3.1.6 name (later: STACK_SIZE)
)
# This script's own content is a build input too.
self="${BASH_SOURCE[0]}"

shopt -s nullglob
sources=("$src_dir"/*.cpp)
# Headers in wasm/src are shared by the modules: each is an input of every module.
headers=("$src_dir"/*.h)
if (( ${#sources[@]} == 0 )); then
  echo "wasm/build.sh: no sources in $src_dir" >&2
  exit 1
fi

pids=()
names=()
built=0
for src in "${sources[@]}"; do
  name="$(basename "$src" .cpp)"
  out="$out_dir/$name.wasm"
  fresh=$(( ! force ))
  [[ -f "$out" && "$out" -nt "$src" && "$out" -nt "$self" ]] || fresh=0
  for h in "${headers[@]}"; do [[ "$out" -nt "$h" ]] || fresh=0; done
  if (( fresh )); then
    continue
  fi
  exports="$(grep -oE '^KEXPORT[^(]*\b([A-Za-z_][A-Za-z0-9_]*)[[:space:]]*\(' "$src" \
    | sed -E 's/[[:space:]]*\($//; s/.*[^A-Za-z0-9_]//' | sort -u | sed 's/^/_/' | paste -sd, -)"
  if [[ -z "$exports" ]]; then
    echo "wasm/build.sh: $src declares no KEXPORT functions" >&2
    exit 1
  fi
  flags=(-fno-exceptions)
  if grep -qE '^// wasm-build:.*exceptions=ignore' "$src"; then flags=(); fi
  if grep -qE '^// wasm-build:.*env-imports' "$src"; then flags+=(-sERROR_ON_UNDEFINED_SYMBOLS=0); fi
  echo "wasm/build.sh: building $name.wasm (exports: $exports)"
  # Build to a temp file and rename, so an interrupted build never leaves a
  # fresh-looking but broken output behind.
  (
    "$EMCC" "$src" "${common[@]}" "${flags[@]}" "${inc_flags[@]}" \
      -sEXPORTED_FUNCTIONS="$exports,_malloc,_free" -o "$out.tmp$$.wasm" \
      && mv -f "$out.tmp$$.wasm" "$out"
  ) &
  pids+=($!)
  names+=("$name")
  built=$((built + 1))
done

status=0
for i in "${!pids[@]}"; do
  if ! wait "${pids[$i]}"; then
    echo "wasm/build.sh: FAILED to build ${names[$i]}.wasm" >&2
    rm -f "$out_dir/${names[$i]}.wasm.tmp$$.wasm"
    status=1
  fi
done
(( status == 0 )) || exit $status
(( built == 0 )) && echo "wasm/build.sh: up to date ($out_dir)"
exit 0
