#!/usr/bin/env python3
"""Docs.ReportKeys: the report JSON that docs/conventions.md describes
("Report JSON") is the report that smooth and filter write.

The section's first paragraph names the top-level keys in order (backticked,
outside parentheses and braces) and, in the parentheses or braces after
each, what it holds. Reports are made on simulated trials (smooth with a
reference, the anatomical angles, gait cycles and the OpenSim export; the
filter offline and online; a trial resampled from native rates; a pair of
per-sensor files), and:

- every top-level key of every report is documented, in the documented order;
- every documented top-level key occurs in some report (OPTIONAL: with why);
- every key-like name documented inside a key's parentheses occurs in that
  key's object of some report, as a key at any depth or as a string value.

  tests/docs/check_report_keys.py [--exe build/jointkin]
"""
import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

# Documented names that the reports made here cannot show -> why.
OPTIONAL = {
    "calibration.hinge": "only for near-hinge motion (a trial whose r is unobservable along an axis)",
    "calibration.note": "only for near-hinge motion",
    "gait.error": "only when no gait is found",
    "initial_alignment.window_start_s": "the alignment's window: only when the filter did not start from a smoother solve",
}
# Names in backticks that are values of a key, not keys.
VALUES = {"native", "linear", "hold", "given", "estimated", "none", "alignment", "smoother"}
# Commands named inside a key's description.
COMMANDS = {"info"}

KEY = re.compile(r"^[A-Za-z_][A-Za-z0-9_.]*(?:/[A-Za-z0-9_]+)?$")


def documented(doc=ROOT / "docs/conventions.md"):
    """[(top-level key, [names inside its parentheses])] in order."""
    text = doc.read_text()
    start = text.index("## Report JSON")
    body = text[text.index("\n", start) + 1:]
    body = body[:body.index("\n\n")]
    out, depth, i = [], 0, 0
    while i < len(body):
        c = body[i]
        if c == "`":
            j = body.index("`", i + 1)
            name = body[i + 1:j].replace("\n", " ")
            if depth == 0:
                out.append((name, []))
            elif out:
                out[-1][1].append(name)
            i = j + 1
            continue
        if c in "({":
            depth += 1
        elif c in ")}":
            depth -= 1
        i += 1
    return out


def expand(name):
    """gyr_bias_sigma1/2 -> gyr_bias_sigma1, gyr_bias_sigma2;
    principal_axis_S1/S2 -> principal_axis_S1, principal_axis_S2."""
    if "/" not in name:
        return [name]
    head, alt = name.split("/", 1)
    m = re.match(r"^(.*?)(\d+)$" if alt.isdigit() else r"^(.*?)([A-Za-z]\d+)$", head)
    if not m:
        return [head, alt]
    return [head, m.group(1) + alt]


def occurs(name, v):
    if isinstance(v, dict):
        return any(k == name or occurs(name, x) for k, x in v.items())
    if isinstance(v, list):
        return any(occurs(name, x) for x in v)
    return isinstance(v, str) and v == name


def reports(exe, d):
    def run(*args, stdin=None):
        p = subprocess.run([exe, "-q"] + list(args), cwd=d, capture_output=True, text=True,
                           stdin=open(os.path.join(d, stdin)) if stdin else None)
        if p.returncode:
            raise SystemExit("FAIL jointkin %s: exit %d: %s" % (" ".join(args), p.returncode, p.stderr.strip()))

    run("simulate", "gait", "--duration", "60", "-o", "w")
    run("simulate", "gait", "--duration", "60", "--acc-rate", "25", "--gyr-rate", "50", "-o", "rs")
    run("simulate", "gait", "--duration", "60", "--per-sensor", "-o", "ps")
    run("smooth", "w.csv", "--ref", "w_ref.csv", "--anatomical", "--side", "left", "--gait",
        "--format", "opensim", "-o", "s_os", "--report", "s.json")
    run("filter", "w.csv", "--report", "f.json", "-o", "f.csv")
    run("filter", "--online", "--report", "o.json", stdin="w.csv")
    run("smooth", "rs.csv", "--report", "rs_s.json", "-o", "rs_s.csv")
    run("smooth", "--imu1", "ps_imu1.csv", "--imu2", "ps_imu2.csv", "--report", "ps_s.json",
        "-o", "ps_s.csv")
    return {n: json.load(open(os.path.join(d, n))) for n in
            ("s.json", "f.json", "o.json", "rs_s.json", "ps_s.json")}


def check(doc_keys, reps):
    failures = []
    order = [k for k, _ in doc_keys]
    for name, r in reps.items():
        at = -1
        for k in r:
            if k not in order:
                failures.append("%s: top-level key '%s' is not in conventions.md's Report JSON" % (name, k))
                continue
            i = order.index(k)
            if i < at:
                failures.append("%s: '%s' comes after '%s'; conventions.md lists it before" % (name, k, order[at]))
            at = max(at, i)
    for k, inner in doc_keys:
        holders = [r[k] for r in reps.values() if k in r]
        if not holders and k not in OPTIONAL:
            failures.append("conventions.md lists '%s', which none of the reports has" % k)
            continue
        for n in inner:
            # (another top-level key named in passing: "as in `solver`")
            if not KEY.match(n) or n in VALUES or n in COMMANDS or n in order:
                continue
            for e in expand(n):
                if "%s.%s" % (k, e) in OPTIONAL:
                    continue
                if not any(occurs(e, h) for h in holders):
                    failures.append("conventions.md puts '%s' in '%s'; no report has it there" % (e, k))
    return failures


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--exe", default=os.environ.get("JOINTKIN_EXE", str(ROOT / "build/jointkin")))
    a = ap.parse_args()
    doc_keys = documented()
    d = tempfile.mkdtemp(prefix="jointkin_report_keys_")
    try:
        failures = check(doc_keys, reports(os.path.abspath(a.exe), d))
    finally:
        shutil.rmtree(d, ignore_errors=True)
    for f in failures:
        print("FAIL", f)
    print("%d documented top-level keys, %d names inside them; %d failures" % (
        len(doc_keys), sum(len(i) for _, i in doc_keys), len(failures)))
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
