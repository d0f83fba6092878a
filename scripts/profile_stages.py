#!/usr/bin/env python3
"""Where `smooth` and `filter` spend their time and memory, stage by stage.

Runs each method on each trial REPEAT times and prints, from the report of
the fastest run, a Markdown table: per stage its seconds (summed over calls
and threads: the smoother's windows run side by side, so a stage can exceed
its share of the wall time) with its number of calls, and the process's peak
resident set when the stage last ended (the report's `profile` and `time_s`,
docs/conventions.md).

  scripts/profile_stages.py TRIAL.csv [TRIAL.csv ...] [--exe build/jointkin] [--repeat 2]
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time


def run(exe, method, trial, out_dir, repeat):
    """The report of the fastest of `repeat` runs, and its wall time."""
    best = None
    for i in range(repeat):
        rep = os.path.join(out_dir, "%s_%s_%d.json" % (method, os.path.basename(trial), i))
        t0 = time.monotonic()
        subprocess.run([exe, "-q", method, trial, "-o", os.path.join(out_dir, "angles.csv"),
                        "--report", rep], check=True)
        wall = time.monotonic() - t0
        if best is None or wall < best[1]:
            best = (json.load(open(rep)), wall)
    return best


def cell(seconds, calls=1, mb=None):
    return "%.3f s%s%s" % (seconds, " ×%d" % calls if calls > 1 else "", " / %d MB" % mb if mb else "")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("trials", nargs="+")
    ap.add_argument("--exe", default=os.path.join(os.path.dirname(__file__), "..", "build", "jointkin"))
    ap.add_argument("--repeat", type=int, default=2)
    a = ap.parse_args()
    cols, stages, cells = [], ["read"], {}
    with tempfile.TemporaryDirectory() as d:
        for method in ("smooth", "filter"):
            for trial in a.trials:
                col = "%s %s" % (method, os.path.basename(trial))
                cols.append(col)
                rep, wall = run(a.exe, method, trial, d, a.repeat)
                t = rep["time_s"]
                cells[(col, "read")] = cell(t["read"])
                for s in rep["profile"]:
                    if s["stage"] not in stages:
                        stages.append(s["stage"])
                    cells[(col, s["stage"])] = cell(s["seconds"], s["calls"], s["peak_rss_mb"])
                cells[(col, "write")] = cell(t["write"])
                cells[(col, "total (the report's)")] = cell(t["total"])
                cells[(col, "wall, whole process")] = cell(wall)
    stages += ["write", "total (the report's)", "wall, whole process"]
    print("| stage | " + " | ".join(cols) + " |")
    print("|---|" + "---|" * len(cols))
    for s in stages:
        print("| %s | %s |" % (s, " | ".join(cells.get((c, s), "—") for c in cols)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
