#!/usr/bin/env bash
# Clock-offset estimation: simulated trials written as two per-sensor CSVs
# (`simulate --per-sensor --imu2-clock OFFSET`) and the recorded dfjimu sets
# split likewise, sensor 2's clock OFFSET seconds ahead (no overlap); `jointkin
# pair` estimates the offset. Prints a Markdown table
# (docs/formats.md). Usage: scripts/check_clock_offset.sh [OFFSET]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
jk="${JOINTKIN_BUILD_DIR:-$root/build}/jointkin"
offset="${1:-500.613}"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
# Pairs $tmp/a.csv and $tmp/b.csv; prints a table row (label, estimate, error, sharpness).
pair_row() {
  local label="$1"
  if "$jk" -q pair --imu1 "$tmp/a.csv" --imu2 "$tmp/b.csv" -o "$tmp/p.csv" \
    --report "$tmp/p.json" 2>"$tmp/err"; then
    /usr/bin/python3 - "$tmp/p.json" "$offset" "$label" <<'PY'
import json, sys
r = json.load(open(sys.argv[1])); e = r['clock_offset_estimate']; off = float(sys.argv[2])
print(f"| {sys.argv[3]} | {r['clock_offset_s']:.4f} | {abs(r['clock_offset_s'] + off) * 1000:.1f} "
      f"| {e['sharpness']:.1f} |")
PY
  else
    echo "| $label | refused (exit $?): not distinct | | |"
  fi
}
# A wide trial CSV -> the two per-sensor files, sensor 2's clock moved by $offset.
split_trial() {
  /usr/bin/python3 - "$1" "$offset" "$tmp/a.csv" "$tmp/b.csv" <<'PY'
import sys
import numpy as np
src, off, out1, out2 = sys.argv[1], float(sys.argv[2]), sys.argv[3], sys.argv[4]
d = np.genfromtxt(src, delimiter=',', names=True)
for s, path, o in ((1, out1, 0.0), (2, out2, off)):
    cols = [d['t'] + o] + [d[f'{q}{s}_{a}'] for q in ('acc', 'gyr') for a in 'xyz']
    np.savetxt(path, np.column_stack(cols), delimiter=',', fmt='%.10g',
               header='t,acc_x,acc_y,acc_z,gyr_x,gyr_y,gyr_z', comments='')
PY
}
echo "| simulated 90-s trial (seed 7), 100 Hz | estimate [s] | error [ms] | sharpness |"
echo "|---|---|---|---|"
for cfg in "gait" "gait --grade consumer" "gait --dof 1" "gait --speed 0.5" "arbitrary" "robot" \
  "robot --speed 0.5"; do
  # shellcheck disable=SC2086
  "$jk" -q simulate $cfg --duration 90 --seed 7 --per-sensor --imu2-clock "$offset" -o "$tmp/c"
  mv "$tmp/c_imu1.csv" "$tmp/a.csv"
  mv "$tmp/c_imu2.csv" "$tmp/b.csv"
  pair_row "$cfg"
done
# The recorded sets (50 Hz, Xsens MTw), when ../shared/data/dfjimu is there.
data="${DFJIMU:-$root/../shared/data/dfjimu}"
if [ -d "$data" ]; then
  echo
  echo "| recorded set (dfjimu), 50 Hz | estimate [s] | error [ms] | sharpness |"
  echo "|---|---|---|---|"
  for f in "$data"/[123]D_0[1-7].csv; do
    split_trial "$f"
    pair_row "$(basename "$f" .csv)"
  done
fi
