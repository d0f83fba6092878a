"""The heading rule (estimation/heading_observability.cpp) on every motion
family, the recorded sets and the two joints whose heading nothing
determines: which runs it would solve, flag or refuse, and each run's error
with the check off (every run here is made with --max-heading-sigma 0, and
the rule is applied to the report's own figures, so a wrong refusal shows
as a refused run with a small error).

  scripts/validate.py --only-heading
"""
import concurrent.futures as cf
import json
import os

import numpy as np

from validation.common import ROOT, angle_deg, dfjimu_score, quats, run


def refusal(e):
    """Why a run failed: the message after 'estimation failed: ' and the
    joint it names, up to its advice."""
    m = str(e).splitlines()[-1].split("estimation failed: ")[-1]
    if m.startswith("joint "):
        m = m.split(": ", 1)[-1]
    return m.split(";")[0].split(" (")[0].split(":")[0]

# The rule's levels: heading_observability.hpp (kMaxHeadingSigmaDeg,
# kWarnHeadingSigmaDeg, kHeadingMinZ, kHeadingFlatZ), read from the source so the table
# cannot drift from the binary.
def _constants():
    text = open(os.path.join(ROOT, "src", "jointkin", "estimation", "heading_observability.hpp")).read()
    out = {}
    for name in ("kMaxHeadingSigmaDeg", "kWarnHeadingSigmaDeg", "kHeadingMinZ", "kHeadingFlatZ"):
        out[name] = float(text.split(name + " = ")[1].split(";")[0])
    return out


LEVELS = _constants()

# Two-sensor families (simulate MOTION --vary) and their slow or fast variants.
FAMILIES = [("gait", ()), ("jog", ()), ("chair", ()), ("cycling", ()), ("robot", ()),
            ("robot", ("--speed", "0.5")), ("robot", ("--speed", "0.25")), ("arm", ()),
            ("arm", ("--speed", "0.5")), ("arm", ("--speed", "2")), ("pendulum", ()),
            ("pendulum", ("--speed", "0.5")), ("arbitrary", ())]
# Joints of the four-sensor limb whose centre stays put (the truth's side:
# refused or flagged on every seed).
STILL_JOINTS = [("cycling", "pelvis,thigh_l", "pelvis-thigh_l", "ergometer hip"),
                ("chair", "shank_l,foot_l", "shank_l-foot_l", "chair-rise ankle")]


def verdict(h):
    """What the rule makes of a report's heading_observability: refused,
    flagged or solved (checkHeadingObservability)."""
    if h is None:
        return "not computed"
    s, z = h.get("sigma_deg"), h.get("profile_min_z")
    if s is None or z is None or z < LEVELS["kHeadingFlatZ"] or s > LEVELS["kMaxHeadingSigmaDeg"]:
        return "refused"
    if z < LEVELS["kHeadingMinZ"] or s > LEVELS["kWarnHeadingSigmaDeg"]:
        return "flagged"
    return "solved"


def _tag(*parts):
    return "_".join(str(p).strip("-").replace(",", "-").replace(".", "p") for p in parts if p != "")


def two_sensor_run(tmp, motion, extra, grade, seed, method, duration):
    pre = os.path.join(tmp, "h_" + _tag(motion, *extra, grade, seed))
    if not os.path.exists(pre + ".json"):
        run(["simulate", motion, "--vary", "--seed", str(seed), "--grade", grade, "--duration",
             "%g" % duration, "-o", pre] + list(extra))
    meta = json.load(open(pre + ".json"))
    out, rep = pre + "_" + method + ".csv", pre + "_" + method + ".json"
    try:
        run([method, pre + ".csv", "-o", out, "--report", rep, "--max-heading-sigma", "0"])
    except RuntimeError as e:
        return dict(fail=refusal(e))
    t, q = quats(out, "q_")
    _, qt = quats(pre + "_truth.csv", "q_")
    start = meta["static_s"] + (0.0 if method == "smooth" else 10.0)
    err = angle_deg(q, qt)[t >= start]
    r = json.load(open(rep))
    return dict(rms=float(np.sqrt(np.mean(err ** 2))), h=r.get("heading_observability"))


def still_joint_run(tmp, motion, chain, joint, grade, seed, method, duration):
    pre = os.path.join(tmp, "hl_" + _tag(motion, grade, seed))
    if not os.path.exists(pre + ".json"):
        run(["simulate", motion, "--limb", "--vary", "--seed", str(seed), "--grade", grade,
             "--duration", "%g" % duration, "-o", pre])
    out = pre + "_" + _tag(chain, method)
    rep = out + ".json"
    try:
        run([method, pre + ".csv", "--chain", chain, "-o", out + ".csv", "--report", rep,
             "--max-heading-sigma", "0"])
    except RuntimeError as e:
        return dict(fail=refusal(e))
    meta = json.load(open(pre + ".json"))
    t, q = quats(out + "_" + joint + ".csv", "q_")
    # (numpy drops the "-" of a column name)
    _, qt = quats(pre + "_truth.csv", joint.replace("-", "") + "_q_")
    start = meta["static_s"] + (0.0 if method == "smooth" else 10.0)
    err = angle_deg(q, qt)[t >= start]
    r = json.load(open(rep))
    h = [j.get("heading_observability") for j in r["joints"] if j["name"] == joint][0]
    return dict(rms=float(np.sqrt(np.mean(err ** 2))), h=h)


def summarise(results):
    """solved / flagged / refused / failed counts, the solved runs' p90 and
    the flagged and refused runs' errors with the check off."""
    c = dict(solved=[], flagged=[], refused=[], fail=[])
    for r in results:
        if "fail" in r:
            c["fail"].append(r["fail"])
            continue
        c[verdict(r["h"]) if verdict(r["h"]) in c else "solved"].append(r["rms"])
    p90 = "%.3f" % np.percentile(c["solved"], 90) if c["solved"] else "–"
    errs = lambda v: ", ".join("%.2f" % x for x in sorted(v)) if v else "–"
    zs = [r["h"]["profile_min_z"] for r in results if "h" in r and r["h"] and
          r["h"].get("profile_min_z") is not None]
    sig = [r["h"]["sigma_deg"] for r in results if "h" in r and r["h"] and
           r["h"].get("sigma_deg") is not None]
    zr = "%.2g–%.3g" % (min(zs), max(zs)) if zs else "–"
    sr = "%.3g" % max(sig) if sig else "–"
    fails = "; ".join(sorted(set(c["fail"]))) if c["fail"] else ""
    return [str(len(c["solved"])), str(len(c["flagged"])), str(len(c["refused"])),
            str(len(c["fail"])) + (" (" + fails + ")" if fails else ""), p90,
            errs(c["flagged"]), errs(c["refused"]), zr, sr]


def recorded_runs(shared, tmp, sets):
    rows = []
    for s in sets:
        for method in ("smooth", "filter"):
            out = os.path.join(tmp, "hr_%s_%s.csv" % (s, method))
            rep = out + ".json"
            try:
                run([method, os.path.join(shared, s + ".csv"), "-o", out, "--report", rep,
                     "--max-heading-sigma", "0"])
            except RuntimeError as e:
                rows.append((s, method, dict(fail=refusal(e))))
                continue
            _, q = quats(out, "q_")
            rows.append((s, method, dict(rms=dfjimu_score(q, os.path.join(shared, s + "_ref.csv"), 1),
                                         h=json.load(open(rep)).get("heading_observability"))))
    return rows


def heading_tables(shared, tmp, lines, seeds, duration, sets):
    lines += ["## Heading observability: solved, flagged, refused", "",
              "The rule (docs/algorithms.md, Pipeline step 8): after the solve, the link's cost "
              "along a turn of sensor 2 about the vertical, r and the biases re-fitted at each "
              "heading and a horizontal offset per 2-s block (the tilts the estimate fitted); "
              "refused when some heading 22.5° or more from the estimate's raises the cost by "
              "less than %g times its spread over the blocks (`profile_min_z`; a flat profile) "
              "or the local 1-σ exceeds %g°; flagged (a warning, exit 0) when that rise is below "
              "%g spreads or the 1-σ above %g°. Every run below was made with "
              "the check off (`--max-heading-sigma 0`) and the rule applied to its report, so "
              "the error of a refused or flagged run is what the user would have got. %g s per "
              "trial, `simulate MOTION --vary`, r estimated, %d seeds per row; error = RMS "
              "angle between estimated and true `q_S1S2` from the first movement (filter: 10 s "
              "after it)." % (LEVELS["kHeadingFlatZ"], LEVELS["kMaxHeadingSigmaDeg"],
                               LEVELS["kHeadingMinZ"], LEVELS["kWarnHeadingSigmaDeg"], duration,
                               len(seeds)), "",
              "| family | grade | method | solved | flagged | refused | failed | solved p90 [°] | "
              "flagged: error [°] | refused: error [°] | profile_min_z | largest σ [°] |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    jobs = []
    with cf.ThreadPoolExecutor(max_workers=2) as ex:
        for motion, extra in FAMILIES:
            for grade in ("good", "consumer"):
                for method in ("smooth", "filter"):
                    fut = [ex.submit(two_sensor_run, tmp, motion, extra, grade, s, method, duration)
                           for s in seeds]
                    jobs.append(((motion + (" " + " ".join(extra) if extra else ""), grade, method), fut))
        for motion, chain, joint, label in STILL_JOINTS:
            for grade in ("good", "consumer"):
                for method in ("smooth", "filter"):
                    fut = [ex.submit(still_joint_run, tmp, motion, chain, joint, grade, s, method,
                                     duration) for s in seeds]
                    jobs.append(((label + " (`--limb`)", grade, method), fut))
        for key, fut in jobs:
            lines.append("| " + " | ".join(list(key) + summarise([f.result() for f in fut])) + " |")
    lines.append("")
    if sets:
        rec = recorded_runs(shared, tmp, sets)
        lines += ["On the 15 recorded dfjimu sets (error as in \"Joint angles on the recorded "
                  "sets\", shift 1):", "",
                  "| method | solved | flagged | refused | failed | solved p90 [°] | flagged: "
                  "error [°] | refused: error [°] | profile_min_z | largest σ [°] |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        for method in ("smooth", "filter"):
            lines.append("| " + method + " | " + " | ".join(
                summarise([r for s, m, r in rec if m == method])) + " |")
        lines.append("")
