#!/usr/bin/python3
"""Measures the regression sets and writes tests/regression/expected.json.

  scripts/update_regression.py      (after scripts/build.sh)

Run it only after an intended change of the estimators, and say so in the commit: the
regression test (tests/regression/test_regression.cpp) fails when a metric gets worse than the
stored value by more than the tolerance.
"""
import json, os, subprocess, sys, tempfile
import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EXE = os.path.join(ROOT, "build", "jointkin")
SETS = ["sample_data/sim_gait", "sample_data/dfjimu/3D_01", "tests/data/dfjimu/1D_01",
        "tests/data/dfjimu/2D_01"]
TOLERANCE_DEG = 0.2


def package_score(angles, ref):
    """RMS angle of estimate[t+1] against conj(q1) q2 of the reference [deg]."""
    e = np.genfromtxt(angles, delimiter=",", names=True)
    q = np.stack([e["q_w"], e["q_x"], e["q_y"], e["q_z"]], 1)
    r = np.genfromtxt(ref, delimiter=",", names=True)
    w1, x1, y1, z1 = r["q1_w"], -r["q1_x"], -r["q1_y"], -r["q1_z"]
    w2, x2, y2, z2 = r["q2_w"], r["q2_x"], r["q2_y"], r["q2_z"]
    qr = np.stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                   w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2], 1)
    a, b = q[1:], qr[:-1]
    ok = np.all(np.isfinite(b), 1)
    d = np.abs(np.sum(a[ok] * b[ok], 1) / np.linalg.norm(b[ok], axis=1)).clip(0, 1)
    return float(np.sqrt(np.mean(np.degrees(2 * np.arccos(d)) ** 2)))


def main():
    out = {"tolerance_deg": TOLERANCE_DEG,
           "note": "measured by scripts/update_regression.py; a value may not get worse by more "
                   "than tolerance_deg",
           "sets": []}
    with tempfile.TemporaryDirectory() as tmp:
        for s in SETS:
            for method in ["smooth", "filter"]:
                base = os.path.join(ROOT, s)
                angles, rep = os.path.join(tmp, "a.csv"), os.path.join(tmp, "r.json")
                subprocess.run([EXE, "-q", method, base + ".csv", "-o", angles, "--report", rep,
                                "--ref", base + "_ref.csv"], check=True)
                ev = json.load(open(rep))["evaluation"]
                out["sets"].append({
                    "trial": s, "method": method,
                    "error_rms_deg": round(ev["error_angle_deg"]["rms"], 4),
                    "rmse_deg": [round(ev["rmse_deg"][k], 4) for k in "xyz"],
                    "package_score_deg": round(package_score(angles, base + "_ref.csv"), 4)})
    path = os.path.join(ROOT, "tests", "regression", "expected.json")
    with open(path + ".tmp", "w") as f:
        json.dump(out, f, indent=1)
        f.write("\n")
    os.replace(path + ".tmp", path)
    print("wrote", path)


if __name__ == "__main__":
    main()
