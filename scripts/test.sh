#!/usr/bin/env bash
# Set-up, build, then the whole test suite (unit, CLI, accuracy, regression).
#   scripts/test.sh [CTEST_ARGS...]
#   scripts/test.sh --sanitize [CTEST_ARGS...]   the same suite built with
#       AddressSanitizer + UndefinedBehaviorSanitizer, in build-asan/
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
if [ "${1:-}" = --sanitize ]; then
  shift
  export JOINTKIN_BUILD_DIR="${JOINTKIN_BUILD_DIR:-$root/build-asan}"
  # (no Python module: python3 would need the ASan runtime preloaded)
  export JOINTKIN_CMAKE_ARGS="-DJOINTKIN_SANITIZE=ON -DJOINTKIN_BUILD_BENCH=OFF -DJOINTKIN_PYTHON=OFF"
  export ASAN_OPTIONS="detect_leaks=1:abort_on_error=1:strict_string_checks=1"
  export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1"
fi
build="${JOINTKIN_BUILD_DIR:-$root/build}"
"$root/scripts/build.sh"
# The one-node Slurm of Slurm.EndToEnd (the test skips, saying why, where it
# cannot start: not root, or the packages could not be installed).
"$root/scripts/setup.sh" slurm || echo "test.sh: Slurm not installed; Slurm.EndToEnd will skip" >&2
(cd "$build" && ctest --output-on-failure -j "$(nproc 2>/dev/null || echo 2)" "$@")
# The readers under AddressSanitizer + UBSan: a short, reproducible libFuzzer
# run of each target from the fixtures (the full runs: scripts/fuzz.sh 600).
# JOINTKIN_FUZZ_SECONDS=0 skips it.
secs="${JOINTKIN_FUZZ_SECONDS:-15}"
if [ "$secs" != 0 ] && [ -z "${JOINTKIN_CMAKE_ARGS:-}" ]; then
  JOINTKIN_FUZZ_SEED=1 "$root/scripts/fuzz.sh" "$secs"
fi
