#!/usr/bin/python3
"""Clock drift between two per-sensor recordings: simulated trials written as
two per-sensor CSVs with sensor 2's clock 0.25 s ahead and PPM fast
(`simulate --per-sensor --imu2-clock 0.25 --imu2-drift PPM`), paired by
`smooth --imu1 --imu2` with the drift estimated (the default) and with the
offset kept constant (`--no-clock-drift`), against the same simulation's
synchronised trial CSV. Prints a Markdown table (docs/formats.md).

  scripts/check_clock_drift.py [--seeds 3] [--duration 420] [--ppm 0,20,50,100,200]
"""
import argparse, json, os, subprocess, sys, tempfile, time
import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EXE = os.environ.get("JOINTKIN_EXE", os.path.join(ROOT, "build", "jointkin"))


def run(args):
    r = subprocess.run([EXE, "-q"] + args, capture_output=True, text=True)
    return r.returncode, r.stderr


def error_deg(rep):
    return json.load(open(rep))["evaluation"]["error_angle_deg"]["rms"]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--duration", type=float, default=420.0)
    ap.add_argument("--ppm", default="0,20,50,100,200")
    a = ap.parse_args()
    ppms = [float(x) for x in a.ppm.split(",")]
    print("| drift ppm | seed | rate found ppm | windows | smooth ° (drift corrected) | "
          "`--no-clock-drift` ° | synchronised trial ° | pairing + smooth s |")
    print("|---|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for ppm in ppms:
            for seed in range(1, a.seeds + 1):
                pre = os.path.join(tmp, "s")
                run(["simulate", "gait", "--vary", "--seed", str(seed), "--duration",
                     "%g" % a.duration, "--per-sensor", "--imu2-clock", "0.25", "--imu2-drift",
                     "%g" % ppm, "-o", pre])
                files = ["--imu1", pre + "_imu1.csv", "--imu2", pre + "_imu2.csv"]
                cells = []
                t0 = time.time()
                rc, err = run(["smooth"] + files + ["-o", pre + "_e.csv", "--report", pre + "_e.json",
                                                    "--ref", pre + "_ref.csv"])
                wall = time.time() - t0
                if rc == 0:
                    p = json.load(open(pre + "_e.json"))["pairing"]
                    rate = "%.1f" % p["clock_rate_ppm"] if "clock_rate_ppm" in p and p.get(
                        "clock_offset_end_estimate", {}).get("applied") else "none applied"
                    cells += [rate, str(p.get("clock_rate_windows", "–")), "%.3f" % error_deg(pre + "_e.json")]
                else:
                    cells += ["–", "–", "exit %d" % rc]
                rc, err = run(["smooth"] + files + ["--no-clock-drift", "-o", pre + "_n.csv", "--report",
                                                    pre + "_n.json", "--ref", pre + "_ref.csv"])
                cells.append("%.3f" % error_deg(pre + "_n.json") if rc == 0 else "exit %d (%s)" % (
                    rc, "the error names the drift" if "drift apart in time" in err else
                    (err.strip().splitlines()[-1][-60:] if err.strip() else "")))
                rc, err = run(["smooth", pre + ".csv", "-o", pre + "_s.csv", "--report", pre + "_s.json",
                               "--ref", pre + "_ref.csv"])
                cells.append("%.3f" % error_deg(pre + "_s.json") if rc == 0 else "exit %d" % rc)
                print("| %g | %d | %s | %.1f |" % (ppm, seed, " | ".join(cells), wall), flush=True)


if __name__ == "__main__":
    main()
