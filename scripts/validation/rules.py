"""The rules that pick a default or flag a run, on every motion family (and
on data interpolated from lower native rates, and trials without a still
start): the automatic low-pass of the rates (`--lowpass auto`), the joint-
centre fit's near-hinge test (`--jc-hinge-ratio`), the initial still
period's detection, and the filter's lost-lock monitor (`--lost-lock-nis`).
Each against the same runs with the rule off or replaced (fixed cut-offs,
`--jc-hinge-ratio 0`, the true still period given, `--lost-lock-nis 0`), so
a rule that hurts shows as a worse error than without it.

  scripts/validate.py --only-rules
"""
import concurrent.futures as cf
import json
import os
import threading

import numpy as np

from validation.common import angle_deg, quats, run

FAMILIES = ["gait", "jog", "chair", "cycling", "robot", "arm", "pendulum", "arbitrary"]
GRADES = ["good", "consumer"]
# Simulated variants (column label, simulate's options).
SAMPLINGS = [("100 Hz", ()), ("acc 25 / gyr 50 Hz, linear", ("--acc-rate", "25", "--gyr-rate", "50"))]
STARTS = [("5 s still", ()), ("no still start", ("--static-seconds", "0"))]
# The near-hinge test also where the joint is a hinge (`simulate --dof 1`).
HINGES = [("", ()), ("--dof 1", ("--dof", "1"))]
# The lock monitor offline and as a live start-up would run (the first 20 s
# give the start: `filter --calib-seconds 20`, as `filter --online`).
LOCK_MODES = [("offline", ()), ("first 20 s", ("--calib-seconds", "20"))]
# The low-pass alternatives the automatic choice is held against.
LOWPASS = [("auto", ()), ("off", ("--lowpass", "off")), ("5 Hz", ("--lowpass", "5")),
           ("15 Hz", ("--lowpass", "15"))]

_LOCKS = {}
_LOCKS_GUARD = threading.Lock()


def _simulated(tmp, motion, grade, seed, duration, extra):
    pre = os.path.join(tmp, "r_%s_%s_%d_%s" % (motion, grade, seed,
                                                "".join(c for c in "".join(extra) if c.isalnum())))
    with _LOCKS_GUARD:
        lock = _LOCKS.setdefault(pre, threading.Lock())
    with lock:
        if not os.path.exists(pre + ".json"):
            run(["simulate", motion, "--vary", "--grade", grade, "--seed", str(seed),
                 "--duration", "%g" % duration, "-o", pre] + list(extra))
    return pre


_RESULTS = {}


def _scored(pre, method, tag, opts):
    """RMS error of one run [deg] and its report, or None and the reason; a
    run asked for twice (the same output) is made once."""
    out = pre + "_" + method + "_" + tag
    with _LOCKS_GUARD:
        lock = _LOCKS.setdefault(out, threading.Lock())
    with lock:
        if out not in _RESULTS:
            _RESULTS[out] = _score_once(pre, method, out, opts)
        return _RESULTS[out]


def _score_once(pre, method, out, opts):
    meta = json.load(open(pre + ".json"))
    try:
        run([method, pre + ".csv", "-o", out + ".csv", "--report", out + ".json"] + list(opts))
    except RuntimeError as e:
        return None, str(e).splitlines()[-1][-120:]
    _, qt = quats(pre + "_truth.csv", "q_")
    t, q = quats(out + ".csv", "q_")
    start = meta["static_s"] + (0.0 if method == "smooth" else 10.0)
    err = angle_deg(q, qt)[t >= start]
    return float(np.sqrt(np.mean(err ** 2))), json.load(open(out + ".json"))


def _p90(xs):
    xs = [x for x in xs if x is not None]
    return "%.3f" % np.percentile(xs, 90) if xs else "–"


def _failed(xs):
    n = sum(1 for x in xs if x is None)
    return " (%d failed)" % n if n else ""


def _on_off_row(cells, rs, flag):
    """A table row of a rule's runs with it on and off: how many it flagged,
    both p90s, and the flagged runs' errors on / off."""
    fl = [r for r in rs if r[flag]]
    pairs = ", ".join("%s / %s" % tuple("%.3f" % v if v is not None else "failed"
                                          for v in (r["on"], r["off"])) for r in fl) or "–"
    cells = list(cells) + ["%d of %d" % (len(fl), len(rs)),
                           _p90([r["on"] for r in rs]) + _failed([r["on"] for r in rs]),
                           _p90([r["off"] for r in rs]) + _failed([r["off"] for r in rs]), pairs]
    return "| " + " | ".join(cells) + " |"


def _flagged(futures, flag):
    """(runs the rule flagged, runs) over a table's futures."""
    rs = [f.result() for fs in futures.values() for f in fs]
    return sum(1 for r in rs if r[flag]), len(rs)


def lowpass_case(tmp, motion, grade, seed, duration, sampling):
    pre = _simulated(tmp, motion, grade, seed, duration, sampling)
    out = {}
    for name, opts in LOWPASS:
        e, rep = _scored(pre, "smooth", "lp" + "".join(c for c in name if c.isalnum()), opts)
        out[name] = e
        if name == "auto" and rep and isinstance(rep, dict):
            pp = rep.get("preprocess", {})
            out["chosen"] = [pp.get("dgyr_lowpass%d" % i, {}).get("cutoff_hz", 0.0) for i in (1, 2)]
    return out


def hinge_case(tmp, motion, grade, seed, duration, extra):
    pre = _simulated(tmp, motion, grade, seed, duration, extra)
    e, rep = _scored(pre, "smooth", "lpauto", ())  # the low-pass table's default run
    e0, _ = _scored(pre, "smooth", "nohinge", ("--jc-hinge-ratio", "0"))
    hinge = bool(isinstance(rep, dict) and rep.get("joint_center", {}).get("hinge"))
    return dict(on=e, off=e0, hinge=hinge)


def still_case(tmp, motion, grade, seed, duration, start):
    pre = _simulated(tmp, motion, grade, seed, duration, start)
    meta = json.load(open(pre + ".json"))
    e, _ = _scored(pre, "smooth", "lpauto", ())
    info = json.loads(run(["info", pre + ".csv"]))
    found = (info.get("initial_still") or {}).get("end_s")
    truth = float(meta["static_s"])
    given = None
    if truth > 0:
        given, _ = _scored(pre, "smooth", "still", ("--static-seconds", "%g" % truth))
    return dict(auto=e, given=given, found=found, truth=truth)


def lock_case(tmp, motion, grade, seed, duration, mode):
    pre = _simulated(tmp, motion, grade, seed, duration, ())
    tag = "".join(c for c in "".join(mode) if c.isalnum())
    e, rep = _scored(pre, "filter", "lock" + tag, mode)
    e0, _ = _scored(pre, "filter", "nolock" + tag, tuple(mode) + ("--lost-lock-nis", "0"))
    relocks = rep.get("filter", {}).get("relocks", 0) if isinstance(rep, dict) else 0
    return dict(on=e, off=e0, relocks=relocks)


def rules_tables(tmp, lines, seeds, duration):
    lines += ["## Rules on motions they were not fitted on", "",
              "Every rule that picks a default or flags a run, on the eight two-sensor families "
              "(`simulate MOTION --vary`, %g s, %d seeds per row, r estimated), against the same "
              "runs with the rule off or replaced, so that a rule that costs accuracy shows. RMS "
              "angle error against the truth from the first movement (filter: 10 s after it), 90th "
              "percentile over the seeds [°]; failed runs counted apart. The heading rule has its "
              "own section (Heading observability)." % (duration, len(seeds)), ""]
    with cf.ThreadPoolExecutor(max_workers=2) as ex:
        lp = {(m, g, s): [ex.submit(lowpass_case, tmp, m, g, x, duration, e) for x in seeds]
              for m in FAMILIES for g in GRADES for s, e in SAMPLINGS if g == "good" or s == "100 Hz"}
        hg = {(m + (" " + h if h else ""), g): [ex.submit(hinge_case, tmp, m, g, x, duration, e)
                                                 for x in seeds]
              for m in FAMILIES for h, e in HINGES for g in GRADES}
        st = {(m, s): [ex.submit(still_case, tmp, m, "good", x, duration, e) for x in seeds]
              for m in FAMILIES for s, e in STARTS}
        lk = {(m, g, n): [ex.submit(lock_case, tmp, m, g, x, duration, e) for x in seeds]
              for m in FAMILIES for g in GRADES for n, e in LOCK_MODES}

        lines += ["### The rates' low-pass (`--lowpass auto`)", "",
                  "The cut-off of the rates before their angular acceleration, per sensor, from "
                  "the gyro's spectrum and noise floor (docs/algorithms.md, Pipeline step 3), "
                  "against no low-pass and two fixed cut-offs; smoother. `chose`: the automatic "
                  "cut-offs of sensors 1 / 2 (median; 0 = none); `worse`: seeds on which the "
                  "automatic choice's error exceeds the best of the three alternatives by more "
                  "than 25 %.", "",
                  "| family | grade | sampling | auto | off | 5 Hz | 15 Hz | chose [Hz] | worse |",
                  "|---|---|---|---|---|---|---|---|---|"]
        n_worse = n_lp = 0
        for (m, g, s), fs in lp.items():
            rs = [f.result() for f in fs]
            row = [m, g, s]
            for name, _ in LOWPASS:
                row.append(_p90([r[name] for r in rs]) + _failed([r[name] for r in rs]))
            ch = [r["chosen"] for r in rs if "chosen" in r]
            row.append("%.3g / %.3g" % (np.median([c[0] for c in ch]), np.median([c[1] for c in ch]))
                       if ch else "–")
            worse = 0
            for r in rs:
                alt = [r[n] for n, _ in LOWPASS[1:] if r[n] is not None]
                if r["auto"] is None or (alt and r["auto"] > 1.25 * min(alt)):
                    worse += 1
            row.append("%d of %d" % (worse, len(rs)))
            lines.append("| " + " | ".join(row) + " |")
            n_worse += worse
            n_lp += len(rs)
        lines += ["", "The automatic choice was worse than the best alternative by more than 25 %% on "
                  "%d of %d runs." % (n_worse, n_lp)]
        lines += ["", "### The joint-centre fit's near-hinge test (`--jc-hinge-ratio 0.2`)", "",
                  "Where the fit's weakest singular value is below 0.2 times the next, the "
                  "direction it leaves open is held near the sensors' closest point on the axis "
                  "(SmootherOptions::hinge_sigma); `--jc-hinge-ratio 0` never does. `near-hinge`: "
                  "seeds the test flagged; their errors with the test and without it.", "",
                  "| family | grade | near-hinge | p90 with the test | p90 without | near-hinge runs: with / without [°] |",
                  "|---|---|---|---|---|---|"]
        for (m, g), fs in hg.items():
            lines.append(_on_off_row([m, g], [f.result() for f in fs], "hinge"))
        lines += ["", "The test flagged %d of %d runs." % _flagged(hg, "hinge")]
        lines += ["", "### The initial still period", "",
                  "The still period the gyro biases and noise are taken from, detected (both "
                  "sensors still, StillOptions) against the simulated one given "
                  "(`--static-seconds`); good grade. `found`: the detected period's end against "
                  "the truth's (median / max of the difference over the seeds, s; none: not "
                  "found).", "",
                  "| family | start | p90 detected | p90 given | found − truth [s] |",
                  "|---|---|---|---|---|"]
        for (m, s), fs in st.items():
            rs = [f.result() for f in fs]
            d = [r["found"] - r["truth"] for r in rs if r["found"] is not None]
            nf = sum(1 for r in rs if r["found"] is None)
            cell = ("%.2f / %.2f" % (np.median(d), max(d, key=abs)) if d else "–") + (
                " (none on %d)" % nf if nf else "")
            lines.append("| %s | %s | %s%s | %s | %s |" % (
                m, s, _p90([r["auto"] for r in rs]), _failed([r["auto"] for r in rs]),
                _p90([r["given"] for r in rs]) if any(r["truth"] > 0 for r in rs) else "–", cell))
        lines += ["", "### The filter's lost-lock monitor (`--lost-lock-nis 100`)", "",
                  "Re-locks the filter where the link's normalised innovation squared, averaged "
                  "over 2 s, exceeds 100 (docs/algorithms.md); `--lost-lock-nis 0` never does. "
                  "The offline filter, and the filter started from the first 20 s alone "
                  "(`--calib-seconds 20`, as `filter --online` starts).", "",
                  "| family | grade | start | re-locked runs | p90 with the monitor | p90 without | re-locked runs: with / without [°] |",
                  "|---|---|---|---|---|---|---|"]
        for (m, g, n), fs in lk.items():
            lines.append(_on_off_row([m, g, n], [f.result() for f in fs], "relocks"))
        lines += ["", "The monitor re-locked %d of %d runs." % _flagged(lk, "relocks")]
    lines.append("")
