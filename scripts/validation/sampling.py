"""Data sampled as recorders deliver it (simulate --acc-rate/--gyr-rate,
--acc-lag): the same seeds sampled cleanly, with the accelerometers at 25 Hz
and the gyros at 50 Hz linearly interpolated onto 100 Hz, and with each
accelerometer 0-20 ms behind its gyro (drawn per seed and sensor); smoother
and filter, r estimated.

  scripts/validate.py --only-sampling
"""
import concurrent.futures as cf
import json
import os
import threading

import numpy as np

from validation.common import angle_deg, quats, run
from validation.heading import refusal

FAMILIES = ["gait", "jog", "chair", "cycling", "robot", "arm", "pendulum", "arbitrary"]
# (column, simulate's options, the estimator's options)
VARIANTS = [("clean", (), ()), ("clean at 25 Hz", ("--rate", "25"), ()),
            ("acc 25 / gyr 50 Hz, linear", ("--acc-rate", "25", "--gyr-rate", "50"), ()),
            ("25 / 50 Hz as delivered", ("--acc-rate", "25", "--gyr-rate", "50"), ("--as-delivered",)),
            ("acc 25.8 / gyr 49.8 Hz, linear", ("--acc-rate", "25.8", "--gyr-rate", "49.8"), ()),
            ("25.8 / 49.8 Hz as delivered", ("--acc-rate", "25.8", "--gyr-rate", "49.8"), ("--as-delivered",)),
            ("acc 0–20 ms behind gyro", "lags", ()),
            ("the same, lags given", "lags", "given")]


def seed_lags_ms(seed):
    """Each sensor's accelerometer lag for a seed [ms], uniform in 0-20 (own stream)."""
    rng = np.random.default_rng(1000 + seed)
    return [float(x) for x in np.round(rng.uniform(0.0, 20.0, 2), 2)]


_LOCKS = {}
_LOCKS_GUARD = threading.Lock()


def one(tmp, motion, variant, extra, est_extra, seed, duration):
    lags = None
    if extra == "lags":
        lags = seed_lags_ms(seed)
        extra = ("--acc-lag", "%g,%g" % tuple(lags))
        if est_extra == "given":
            est_extra = extra
    pre = os.path.join(tmp, "s_%s_%d_%s" % (motion, seed, "".join(c for c in " ".join(extra) if c.isalnum())))
    with _LOCKS_GUARD:
        lock = _LOCKS.setdefault(pre, threading.Lock())
    with lock:
        if not os.path.exists(pre + ".json"):
            run(["simulate", motion, "--vary", "--seed", str(seed), "--duration", "%g" % duration,
                 "-o", pre] + list(extra))
    meta = json.load(open(pre + ".json"))
    _, qt = quats(pre + "_truth.csv", "q_")
    out = {}
    for method in ("smooth", "filter"):
        out_pre = pre + "_" + method + ("_d" if est_extra else "")
        try:
            run([method, pre + ".csv", "-o", out_pre + ".csv", "--report", out_pre + ".json"] +
                list(est_extra))
        except RuntimeError as e:
            out[method] = dict(fail=refusal(e))
            continue
        t, q = quats(out_pre + ".csv", "q_")
        start = meta["static_s"] + (0.0 if method == "smooth" else 10.0)
        err = angle_deg(q, qt)[t >= start]
        rep = json.load(open(out_pre + ".json"))
        out[method] = dict(rms=float(np.sqrt(np.mean(err ** 2))),
                           found=rep.get("sampling", {}).get("acc1", {}).get("native_hz", 0.0),
                           lag_err=(max(abs(1e3 * f - t) for f, t in zip(
                               rep.get("acc_lag", {}).get("compensated_s", [0.0, 0.0]), lags))
                               if lags and not est_extra else None),
                           compensated=rep.get("acc_lag", {}).get("source") == "estimated")
    return out


def p90_cell(res):
    """The 90th percentile of the runs' RMS errors as a cell (failed runs
    counted apart), and the number (nan where none ran)."""
    ok = [r["rms"] for r in res if "rms" in r]
    p90 = np.percentile(ok, 90) if ok else float("nan")
    cell = "%.3f" % p90 if ok else "–"
    if len(ok) < len(res):
        cell += " (%d failed)" % (len(res) - len(ok))
    return cell, p90


def lag_error_cell(res):
    """Median / max of the runs' lag errors [ms]."""
    errs = [r["lag_err"] for r in res if r.get("lag_err") is not None]
    return "%.2f / %.2f" % (np.median(errs), max(errs)) if errs else "–"


def compensated_cell(res):
    """How many of the (lag-free) runs had a lag found and compensated."""
    return "%d of %d" % (sum(1 for r in res if r.get("compensated")), len(res))


def sampling_tables(tmp, lines, seeds, duration, lag_seeds=20):
    lines += ["## Data sampled as recorders deliver it", "",
              "The same seeds (`simulate MOTION --vary`, good grade, %g s, r estimated) sampled "
              "cleanly at 100 Hz and at 25 Hz (both channels); with the accelerometers sampled at 25 Hz and the gyros at 50 Hz "
              "(and at 25.8 / 49.8 Hz), each channel linearly interpolated onto 100 Hz "
              "(`--acc-rate`, `--gyr-rate`; the estimate finds them resampled and interpolates them "
              "again from their native samples, Pipeline step 2; `as delivered`: the same trials with "
              "`--as-delivered`, the channels used as they are); and with each accelerometer behind its gyro "
              "by 0–20 ms, drawn per seed and sensor (`--acc-lag L1,L2`; `lags given`: the same trials "
              "with the true lags given to the estimator, `--acc-lag L1,L2`, what the data allow "
              "once the lag is known). 90th percentile of the RMS angle error over %d seeds [°] "
              "(failed runs counted apart); `found`: the native rate the pipeline found for sensor "
              "1's accelerometer (median; docs/algorithms.md, Pipeline step 2); `lag error`: the "
              "compensated lag against the simulated one on the lagged trials, the larger of the "
              "two sensors' (median / max over the seeds, ms; estimated after the smoother's solve "
              "or the filter's calibration solve, Pipeline step 2); `lag-free compensated`: the clean "
              "trials on which a lag was found and compensated (there is none)." % (
                  duration, len(seeds)), "",
              "| family | method | " + " | ".join(v for v, _, _ in VARIANTS) + " | found [Hz] | lag error [ms] | lag-free compensated |",
              "|---|---|" + "---|" * len(VARIANTS) + "---|---|---|"]
    with cf.ThreadPoolExecutor(max_workers=2) as ex:
        # (Variants that share a simulation run it in turn: the first makes it.)
        futs = {}
        for m in FAMILIES:
            for v, e, x in VARIANTS:
                futs[(m, v)] = [ex.submit(one, tmp, m, v, e, x, s, duration) for s in seeds]
        for m in FAMILIES:
            for method in ("smooth", "filter"):
                row = [m, method]
                found = []
                for v, _, _ in VARIANTS:
                    res = [f.result()[method] for f in futs[(m, v)]]
                    row.append(p90_cell(res)[0])
                    found += [r["found"] for r in res if r.get("found")]
                row.append("%.1f" % np.median(found) if found else "–")
                row.append(lag_error_cell([f.result()[method] for v, _, _ in VARIANTS if "behind" in v
                                           for f in futs[(m, v)]]))
                row.append(compensated_cell([f.result()[method] for f in futs[(m, "clean")]]))
                lines.append("| " + " | ".join(row) + " |")
    lines.append("")
    lag_table(tmp, lines, list(range(1, lag_seeds + 1)), duration, len(seeds))


def lag_table(tmp, lines, seeds, duration, shared):
    """The lagged trials again over more seeds: clean, lagged (the lags
    estimated) and lags given, p90 and the ratio to clean."""
    lag_variants = [v for v in VARIANTS if v[0] == "clean" or v[1] == "lags"]
    lines += ["### Lagged trials over %d seeds" % len(seeds), "",
              "The clean and lagged columns above again over seeds 1–%d (the same trials for seeds "
              "1–%d), %g s; `ratio`: lagged p90 / clean p90; `lag error` as above; `lag-free "
              "compensated`: the clean trials on which a lag was found and compensated." % (
                  seeds[-1], shared, duration), "",
              "| family | method | clean | lagged, lags estimated | lags given | ratio | lag error [ms] "
              "| lag-free compensated |", "|---|---|---|---|---|---|---|---|"]
    with cf.ThreadPoolExecutor(max_workers=2) as ex:
        futs = {(m, v): [ex.submit(one, tmp, m, v, e, x, s, duration) for s in seeds]
                for m in FAMILIES for v, e, x in lag_variants}
        for m in FAMILIES:
            for method in ("smooth", "filter"):
                row, p90 = [m, method], []
                for v, _, _ in lag_variants:
                    cell, value = p90_cell([f.result()[method] for f in futs[(m, v)]])
                    row.append(cell)
                    p90.append(value)
                row.append("%.2f" % (p90[1] / p90[0]))
                row.append(lag_error_cell([f.result()[method] for f in futs[(m, lag_variants[1][0])]]))
                row.append(compensated_cell([f.result()[method] for f in futs[(m, "clean")]]))
                lines.append("| " + " | ".join(row) + " |")
    lines.append("")
