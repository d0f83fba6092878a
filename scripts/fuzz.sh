#!/usr/bin/env bash
# Fuzzes the readers with libFuzzer (clang, AddressSanitizer + UBSan): the
# trial CSV, the per-sensor/vendor formats, the reference/angles CSV, JSON and
# the chain CSV with its tree file, a knee calibration from JSON, a trial from
# arrays (the library's and the Python module's entry for numpy arrays).
#   scripts/fuzz.sh [SECONDS_PER_TARGET] [TARGET...]     (default 600, all seven)
# Seed corpus: the repository's fixtures. Findings (crash-*, leak-*, timeout-*)
# go to build-fuzz/findings/TARGET/; the exit status is non-zero if any.
# JOINTKIN_FUZZ_SEED=N makes a run reproducible (libFuzzer -seed=N).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
secs="${1:-600}"
shift || true
targets=("$@")
((${#targets[@]})) || targets=(fuzz_trial_csv fuzz_imu_formats fuzz_reference fuzz_json fuzz_chain_csv
                                 fuzz_knee_calibration fuzz_trial_arrays)
"$root/scripts/setup.sh" fuzz
build="$root/build-fuzz"
CXX=clang++ cmake -S "$root" -B "$build" -DJOINTKIN_FUZZ=ON -DJOINTKIN_BUILD_TESTS=OFF \
  -DJOINTKIN_BUILD_BENCH=OFF -DCMAKE_BUILD_TYPE=RelWithDebInfo >/dev/null
cmake --build "$build" -j "$(nproc)" --target "${targets[@]}" >/dev/null

seeds() {  # the fixtures each target starts from
  case $1 in
    fuzz_trial_csv) find "$root/sample_data" "$root/tests/data" -name '*.csv' ! -name '*_ref.csv' ;;
    fuzz_imu_formats) find "$root/tests/data/formats" -type f ! -name '*.md' ;;
    fuzz_reference) find "$root/sample_data" "$root/tests/data" -name '*_ref.csv' ;;
    fuzz_json) find "$root/sample_data" "$root/tests/data" -name '*.json' ;;
    fuzz_chain_csv) find "$root/tests/data/chain" -type f ;;
    fuzz_knee_calibration) grep -rl '"q_S1F"' "$root/sample_data" "$root/tests/data" --include='*.json' || true ;;
    fuzz_trial_arrays) find "$root/tests/data/fuzz" -name 'trial_arrays*' 2>/dev/null || true ;;
  esac
}
status=0
for t in "${targets[@]}"; do
  corpus="$build/corpus/$t" findings="$build/findings/$t"
  mkdir -p "$corpus" "$findings"
  # Seeds cut to 64 KiB (the fuzzer's input limit below).
  seeds "$t" | while read -r f; do [ -f "$f" ] && head -c 65536 "$f" > "$corpus/seed_$(basename "$f")"; done
  echo "fuzz: $t for $secs s" >&2
  # Trials parse slowly under the sanitizers: shorter inputs, more of them.
  max_len=65536; [ "$t" = fuzz_trial_csv ] || [ "$t" = fuzz_chain_csv ] && max_len=8192
  if ! ASAN_OPTIONS=detect_leaks=1 "$build/$t" "$corpus" -max_total_time="$secs" -max_len="$max_len" \
      -timeout=10 -rss_limit_mb=2048 -artifact_prefix="$findings/" -print_final_stats=1 \
      ${JOINTKIN_FUZZ_SEED:+-seed=$JOINTKIN_FUZZ_SEED} \
      > "$build/$t.log" 2>&1; then
    echo "fuzz: $t FOUND a problem: see $build/$t.log and $findings/" >&2
    status=1
  fi
  grep -E "^stat::number_of_executed_units|^stat::peak_rss_mb|Done [0-9]+ runs" "$build/$t.log" | sed "s/^/$t: /" >&2 || true
done
exit $status
