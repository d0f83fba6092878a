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
echo "## Where the time and memory go (the report's profile; the faster of 2 runs)"
echo
python3 "$root/scripts/profile_stages.py" --exe "$jk" "$tmp/g7.csv" "$tmp/g60.csv"
echo
echo "## End to end (best of 3; wall s / peak RSS MB)"
echo
echo "| command | 7 min (42,000 samples) | 1 hour (360,000 samples) |"
echo "|---|---|---|"
for cmd in info joint-center filter smooth "smooth --anatomical --side left --gait"; do
  row="| \`jointkin $cmd\` |"
  for trial in g7 g60; do
    best=""
    for i in 1 2 3; do
      case $cmd in
        info|joint-center) args=("$cmd" "$tmp/$trial.csv" -o "$tmp/out.json") ;;
        smooth\ --anatomical*) args=(smooth "$tmp/$trial.csv" --anatomical --side left --gait -o "$tmp/out.csv") ;;
        *) args=("$cmd" "$tmp/$trial.csv" -o "$tmp/out.csv") ;;
      esac
      line=$( { /usr/bin/time -f "%e %M" "$jk" -q "${args[@]}" >/dev/null; } 2>&1 | tail -1)
      if [ -z "$best" ] || awk -v a="${line% *}" -v b="${best% *}" 'BEGIN{exit !(a<b)}'; then best="$line"; fi
      if [ "$trial" = g60 ] && [ "${cmd%% *}" = smooth ]; then break; fi  # one run of the longest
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

# A function for "best of N" of one command line: prints "WALL_S RSS_KB".
best_of() {
  local n=$1 best="" line
  shift
  for ((i = 0; i < n; i++)); do
    line=$( { /usr/bin/time -f "%e %M" "$@" >/dev/null; } 2>&1 | tail -1)
    if [ -z "$best" ] || awk -v a="${line% *}" -v b="${best% *}" 'BEGIN{exit !(a<b)}'; then best="$line"; fi
  done
  echo "$best"
}

echo
echo "## Every motion family, 7 minutes at 100 Hz (best of 3; wall s / peak RSS MB)"
echo
echo "\`jointkin simulate MOTION --vary --seed 1 --duration 420\` (good grade), r estimated."
echo
echo "| motion | \`smooth\` | \`filter\` |"
echo "|---|---|---|"
for m in gait jog chair cycling robot arbitrary; do
  "$jk" -q simulate "$m" --vary --seed 1 --duration 420 -o "$tmp/f_$m"
  s=$(best_of 3 "$jk" -q smooth "$tmp/f_$m.csv" -o "$tmp/out.csv")
  f=$(best_of 3 "$jk" -q filter "$tmp/f_$m.csv" -o "$tmp/out.csv")
  echo "| $m | ${s% *} s / $(( ${s#* } / 1024 )) MB | ${f% *} s / $(( ${f#* } / 1024 )) MB |"
done

echo
echo "## High rates: 60 s of gait (one run; wall s / peak RSS MB)"
echo
echo "| rate | \`smooth\` | \`filter\` |"
echo "|---|---|---|"
for rate in 1000 10000; do
  "$jk" -q simulate gait --duration 60 --rate "$rate" --seed 2 -o "$tmp/r$rate"
  s=$(best_of 1 "$jk" -q smooth "$tmp/r$rate.csv" -o "$tmp/out.csv")
  f=$(best_of 1 "$jk" -q filter "$tmp/r$rate.csv" -o "$tmp/out.csv")
  echo "| $rate Hz | ${s% *} s / $(( ${s#* } / 1024 )) MB | ${f% *} s / $(( ${f#* } / 1024 )) MB |"
done

echo
echo "## Chains: N sensors, 100 Hz gait (best of 2 at 7 min, one run at 1 hour; wall s / peak RSS MB)"
echo
echo "\`jointkin simulate gait --limb\` (pelvis, thigh_l, shank_l, foot_l), \`smooth\` and \`filter\`"
echo "with their chain defaults on the first N sensors (\`--chain\`)."
echo
echo "| sensors (joints) | \`smooth\` 7 min (42,000 samples) | \`smooth\` 1 hour (360,000 samples) | \`filter\` 7 min | \`filter\` 1 hour |"
echo "|---|---|---|---|---|"
"$jk" -q simulate gait --limb --duration 420 --seed 1 -o "$tmp/l7"
"$jk" -q simulate gait --limb --duration 3600 --seed 5 -o "$tmp/l60"
for chain in pelvis,thigh_l pelvis,thigh_l,shank_l pelvis,thigh_l,shank_l,foot_l; do
  n=$(( $(tr -cd , <<<"$chain" | wc -c) + 1 ))
  a=$(best_of 2 "$jk" -q smooth "$tmp/l7.csv" --chain "$chain" -o "$tmp/lo")
  b=$(best_of 1 "$jk" -q smooth "$tmp/l60.csv" --chain "$chain" -o "$tmp/lo")
  c=$(best_of 2 "$jk" -q filter "$tmp/l7.csv" --chain "$chain" -o "$tmp/lo")
  d=$(best_of 1 "$jk" -q filter "$tmp/l60.csv" --chain "$chain" -o "$tmp/lo")
  echo "| $n ($((n - 1))) | ${a% *} s / $(( ${a#* } / 1024 )) MB | ${b% *} s / $(( ${b#* } / 1024 )) MB | ${c% *} s / $(( ${c#* } / 1024 )) MB | ${d% *} s / $(( ${d#* } / 1024 )) MB |"
done

