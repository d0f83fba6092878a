#!/usr/bin/env bash
# Set-up, build, then the main job on the bundled sample data:
# joint angles by the smoother for a simulated gait trial and a real recording.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${JOINTKIN_BUILD_DIR:-$root/build}"
out="${JOINTKIN_DEMO_OUT:-$root/out/demo}"
"$root/scripts/build.sh"
jk="$build/jointkin"
mkdir -p "$out"

for trial in sim_gait dfjimu/3D_01; do
  name="$(basename "$trial")"
  "$jk" info "$root/sample_data/$trial.csv" -o "$out/${name}_info.json"
  "$jk" smooth "$root/sample_data/$trial.csv" -o "$out/${name}_smooth.csv" \
    --report "$out/${name}_smooth.json"
  "$jk" filter "$root/sample_data/$trial.csv" -o "$out/${name}_filter.csv" \
    --report "$out/${name}_filter.json"
done

# Two per-sensor files, sensor 2 on a clock 12.5 s ahead: paired (offset
# estimated), then smoothed.
"$jk" -q simulate gait --duration 60 --seed 3 --per-sensor --imu2-clock 12.5 -o "$out/pair_sim"
"$jk" smooth --imu1 "$out/pair_sim_imu1.csv" --imu2 "$out/pair_sim_imu2.csv" \
  -o "$out/pair_sim_smooth.csv" --report "$out/pair_sim_smooth.json"

# Anatomical knee angles of the simulated (left) knee, scored against its
# anatomical truth, with gait cycles and the OpenSim files.
"$jk" smooth "$root/sample_data/sim_gait.csv" --anatomical --side left --gait \
  -o "$out/sim_gait_anatomical.csv" --report "$out/sim_gait_anatomical.json"
"$jk" -q evaluate --anatomical "$out/sim_gait_anatomical.csv" \
  --ref "$root/sample_data/sim_gait_truth.csv" -o "$out/sim_gait_anatomical_eval.json"
"$jk" -q smooth "$root/sample_data/sim_gait.csv" --anatomical --side left --format opensim \
  -o "$out/sim_gait.mot"

# Accuracy of the simulated trial against its known truth.
/usr/bin/python3 - "$out" "$root/sample_data" <<'PY'
import sys, numpy as np
out, data = sys.argv[1], sys.argv[2]
def q(path):
    d = np.genfromtxt(path, delimiter=",", names=True)
    return d["t"], np.stack([d["q_w"], d["q_x"], d["q_y"], d["q_z"]], 1)
_, truth = q(data + "/sim_gait_truth.csv")
for method in ("smooth", "filter"):
    t, est = q(out + "/sim_gait_%s.csv" % method)
    err = np.degrees(2 * np.arccos(np.abs(np.sum(est * truth, 1)).clip(0, 1)))[t >= 5.0]
    print("sim_gait %s: error against the truth %.2f deg RMS, %.2f deg max" %
          (method, np.sqrt(np.mean(err ** 2)), err.max()))
import json
a = json.load(open(out + "/sim_gait_anatomical_eval.json"))["anatomical"]["rmse_deg"]
print("sim_gait anatomical (smooth): RMSE flexion %.2f, adduction %.2f, rotation %.2f deg" %
      (a["flexion"], a["adduction"], a["rotation"]))
PY
echo "results in $out:"
ls -1 "$out"
