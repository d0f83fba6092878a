#!/usr/bin/env bash
# Configures and builds jointkin (Release) into build/ (or $JOINTKIN_BUILD_DIR).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${JOINTKIN_BUILD_DIR:-$root/build}"
"$root/scripts/setup.sh"
# Extra CMake arguments: $JOINTKIN_CMAKE_ARGS (e.g. -DJOINTKIN_SANITIZE=ON).
cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=Release ${JOINTKIN_CMAKE_ARGS:-} >/dev/null
cmake --build "$build" -j "$(nproc 2>/dev/null || echo 2)" -- --no-print-directory >&2
