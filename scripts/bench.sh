#!/usr/bin/env bash
# Speed and memory: Google Benchmark micro-benchmarks, then the CLI end to
# end (wall time and peak RSS) on simulated 7-minute and 1-hour 100 Hz gait.
# Prints Markdown for docs/performance.md.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${JOINTKIN_BUILD_DIR:-$root/build}"
"$root/scripts/build.sh"
command -v /usr/bin/time >/dev/null || { echo "bench: needs /usr/bin/time (apt-get install time)" >&2; exit 2; }
jk="$build/jointkin"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT

echo "## Micro-benchmarks (jointkin_bench, 7-minute 100 Hz gait, 42,500 samples)"
echo
echo '```'
"$build/jointkin_bench" --benchmark_min_time=0.5 2>/dev/null | sed -n '/^Benchmark/,$p'
echo '```'
echo

"$jk" -q simulate gait --duration 420 --seed 1 -o "$tmp/g7"
"$jk" -q simulate gait --duration 3600 --seed 5 -o "$tmp/g60"
echo "## End to end (best of 3; wall s / peak RSS MB)"
echo
echo "| command | 7 min (42,000 samples) | 1 hour (360,000 samples) |"
echo "|---|---|---|"
for cmd in info joint-center filter smooth; do
  row="| \`jointkin $cmd\` |"
  for trial in g7 g60; do
    best=""
    for i in 1 2 3; do
      case $cmd in
        info|joint-center) args=("$cmd" "$tmp/$trial.csv" -o "$tmp/out.json") ;;
        *) args=("$cmd" "$tmp/$trial.csv" -o "$tmp/out.csv") ;;
      esac
      line=$( { /usr/bin/time -f "%e %M" "$jk" -q "${args[@]}" >/dev/null; } 2>&1 | tail -1)
      if [ -z "$best" ] || awk -v a="${line% *}" -v b="${best% *}" 'BEGIN{exit !(a<b)}'; then best="$line"; fi
      if [ "$trial" = g60 ] && [ "$cmd" = smooth ]; then break; fi  # one run of the longest
    done
    row="$row ${best% *} s / $(( ${best#* } / 1024 )) MB |"
  done
  echo "$row"
done
echo
echo "Without the huge-page heap (\`JOINTKIN_HUGEPAGES=0\`), 7 min, best of 3:"
for cmd in filter smooth; do
  best=""
  for i in 1 2 3; do
    line=$( { JOINTKIN_HUGEPAGES=0 /usr/bin/time -f "%e %M" "$jk" -q "$cmd" "$tmp/g7.csv" \
      -o "$tmp/out.csv" >/dev/null; } 2>&1 | tail -1)
    if [ -z "$best" ] || awk -v a="${line% *}" -v b="${best% *}" 'BEGIN{exit !(a<b)}'; then best="$line"; fi
  done
  echo "- \`jointkin $cmd\`: ${best% *} s / $(( ${best#* } / 1024 )) MB"
done
