#!/usr/bin/python3
"""Produces docs/validation.md: jointkin against ground truth.

  scripts/validate.py [--shared ../shared/data/dfjimu] [--out docs/validation.md] [--quick]

Recorded sets (dfjimu, with an optical reference and measured r) and
simulated set-ups (jointkin simulate, with exact truth). Every number in the
output is measured by this run with the binary in build/.
"""
import argparse, glob, json, os, subprocess, sys, tempfile, time
import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EXE = os.path.join(ROOT, "build", "jointkin")
SETS = ["1D_01", "1D_02", "1D_03", "1D_04", "1D_05", "2D_01", "2D_02", "2D_03", "2D_05",
        "2D_07", "3D_01", "3D_02", "3D_03", "3D_04", "3D_05"]
# The public dfjimu package's own scores (issue 6 / 7 of jointkin), in degrees.
PEER_SMOOTH = [4.12, 2.17, 1.70, 2.47, 3.12, 3.05, 3.17, 2.79, 4.60, 2.39, 3.55, 2.00, 2.64, 5.42, 2.38]
PEER_FILTER = [4.15, 2.11, 1.88, 2.42, 4.68, 3.00, 9.81, 15.86, 6.17, 4.42, 4.11, 4.66, 3.71, 5.39, 3.03]


def run(args):
    r = subprocess.run([EXE, "-q"] + args, capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(" ".join(args) + ": " + r.stderr.strip())
    return r.stdout


def quats(path, prefix=""):
    d = np.genfromtxt(path, delimiter=",", names=True)
    return d["t"], np.stack([d[prefix + "w"], d[prefix + "x"], d[prefix + "y"], d[prefix + "z"]], 1)


def qmul(a, b):
    w1, x1, y1, z1 = a.T
    w2, x2, y2, z2 = b.T
    return np.stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2], 1)


def angle_deg(a, b):
    ok = np.all(np.isfinite(a), 1) & np.all(np.isfinite(b), 1)
    d = np.abs(np.sum(a[ok] * b[ok], 1) / np.linalg.norm(a[ok], axis=1) / np.linalg.norm(b[ok], axis=1))
    return np.degrees(2 * np.arccos(d.clip(0, 1)))


def dfjimu_score(est, ref_path, shift):
    """RMS angle between estimate[t+shift] and conj(q1) q2 of the reference [deg]."""
    _, q1 = quats(ref_path, "q1_")
    _, q2 = quats(ref_path, "q2_")
    qr = qmul(q1 * np.array([1, -1, -1, -1]), q2)
    a = est[shift:]
    b = qr[: len(qr) - shift] if shift else qr
    return float(np.sqrt(np.mean(angle_deg(a, b) ** 2)))


def perp(err, axis):
    axis = np.asarray(axis) / np.linalg.norm(axis)
    return err - err.dot(axis) * axis


def joint_center_tables(shared, tmp, lines):
    lines += ["## Joint centre (`jointkin joint-center`)", "",
              "Recorded sets: estimated `r1`, `r2` against the set-up's measured vectors "
              "(`NAME.json`). For the 1-DoF sets the error is given perpendicular to the hinge "
              "axis the tool reports (the position along the axis is not observable).", "",
              "| set | |Δr1| cm | |Δr2| cm | ⊥ axis Δr1 cm | ⊥ axis Δr2 cm | σ6/σ5 | hinge | time s |",
              "|---|---|---|---|---|---|---|---|"]
    for s in SETS:
        j = json.loads(run(["joint-center", os.path.join(shared, s + ".csv")]))
        m = json.load(open(os.path.join(shared, s + ".json")))
        e1 = np.subtract(j["r1"], m["r1"]); e2 = np.subtract(j["r2"], m["r2"])
        c = j["conditioning"]
        p1 = p2 = ""
        if c["hinge"]:
            p1 = "%.2f" % (100 * np.linalg.norm(perp(e1, c["axis1"])))
            p2 = "%.2f" % (100 * np.linalg.norm(perp(e2, c["axis2"])))
        lines.append("| %s | %.2f | %.2f | %s | %s | %.3f | %s | %.3f |" % (
            s, 100 * np.linalg.norm(e1), 100 * np.linalg.norm(e2), p1, p2, c["weakest_to_next"],
            "yes" if c["hinge"] else "no", j["time_s"]))
    lines += ["", "Simulated (`jointkin simulate`, 180 s, 100 Hz): error against the true vectors; "
              "for near-hinge motion also perpendicular to the weakest direction of the problem.", "",
              "| motion | DoF | grade | seed | |Δr1| cm | |Δr2| cm | ⊥ weak Δr1 cm | ⊥ weak Δr2 cm | σ6/σ5 | hinge |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    for motion, dof in [("gait", 3), ("gait", 1), ("robot", 2), ("arbitrary", 3), ("arbitrary", 1)]:
        for grade in ["good", "consumer"]:
            seed = 11
            pre = os.path.join(tmp, "jc_%s_%d_%s" % (motion, dof, grade))
            run(["simulate", motion, "--dof", str(dof), "--grade", grade, "--seed", str(seed),
                 "--duration", "180", "-o", pre])
            j = json.loads(run(["joint-center", pre + ".csv"]))
            m = json.load(open(pre + ".json"))
            e = np.concatenate([np.subtract(j["r1"], m["r1"]), np.subtract(j["r2"], m["r2"])])
            v = np.array(j["conditioning"]["weakest_direction"])
            p = e - e.dot(v) * v
            lines.append("| %s | %d | %s | %d | %.2f | %.2f | %.2f | %.2f | %.3f | %s |" % (
                motion, dof, grade, seed, 100 * np.linalg.norm(e[:3]), 100 * np.linalg.norm(e[3:]),
                100 * np.linalg.norm(p[:3]), 100 * np.linalg.norm(p[3:]),
                j["conditioning"]["weakest_to_next"], "yes" if j["conditioning"]["hinge"] else "no"))
    lines.append("")


def recorded_angle_tables(shared, tmp, lines):
    lines += ["## Joint angles on the recorded sets", "",
              "Scored as the data's own package scores them: RMS of the angle between the "
              "estimated `q_S1S2` and the reference's `conj(q1) ⊗ q2`, no alignment, estimate "
              "shifted by one sample (estimate[t+1] against reference[t]); shift 0 beside it. "
              "r estimated by jointkin. Peer: the public dfjimu implementation (Gauss-Newton "
              "smoother, 10 iterations / MEKF, given r).", "",
              "| set | smooth (shift 1) | smooth (shift 0) | peer smoother | filter (shift 1) | filter (shift 0) | peer filter |",
              "|---|---|---|---|---|---|---|"]
    sm, fi = [], []
    aligned = []
    for i, s in enumerate(SETS):
        row = [s]
        arow = [s]
        for method, peer in [("smooth", PEER_SMOOTH[i]), ("filter", PEER_FILTER[i])]:
            out = os.path.join(tmp, "%s_%s.csv" % (s, method))
            ref = os.path.join(shared, s + "_ref.csv")
            rep = out + ".json"
            run([method, os.path.join(shared, s + ".csv"), "-o", out, "--ref", ref, "--report", rep])
            ev = json.load(open(rep))["evaluation"]
            arow += ["%.2f / %.2f / %.2f" % tuple(ev["rmse_deg"][k] for k in "xyz"),
                     "%.2f" % ev["error_angle_deg"]["rms"],
                     "%.3f" % min(ev["r2_coefficient"][k] for k in "xyz")]
            _, q = quats(out, "q_")
            s1, s0 = dfjimu_score(q, ref, 1), dfjimu_score(q, ref, 0)
            (sm if method == "smooth" else fi).append((s1, s0, peer))
            row += ["%.2f%s" % (s1, " (worse)" if s1 > peer else ""), "%.2f" % s0, "%.2f" % peer]
        lines.append("| " + " | ".join(row) + " |")
        aligned.append("| " + " | ".join(arow) + " |")
    sm, fi = np.array(sm), np.array(fi)
    lines.append("| **mean** | **%.2f** | %.2f | %.2f | **%.2f** | %.2f | %.2f |" % (
        *sm.mean(0), *fi.mean(0)))
    lines += ["", "Paper-style metrics (sections IV-B, V-C): after removing the constant "
              "misalignments of the reference bodies (eq. 11) and the best time shift "
              "(`jointkin evaluate`), per intrinsic X-Y'-Z'' axis.", "",
              "| set | smooth RMSE x/y/z ° | smooth error ° | smooth min R² | filter RMSE x/y/z ° | "
              "filter error ° | filter min R² |", "|---|---|---|---|---|---|---|"] + aligned
    lines += ["", "Reading this table: on the 1-DoF sets the joint turns about one axis, so rotating both "
              "misalignments about it leaves eq. 11 unchanged; the fit is free along that direction "
              "and the Euler x and z errors, large and opposite, largely cancel (compare the error "
              "angle). On the 2-DoF sets one Euler axis barely moves, so its R² (1 − residual / "
              "variance) is meaningless; the least R² is shown to make that visible. 1D_01 has an "
              "optical-tracking glitch at t ≈ 14.9 s (q1 jumps by ~100° between two samples), which "
              "sets its maximum error."]
    lines.append("")


def simulate_and_score(tmp, args, seed):
    """Simulates one trial and runs both methods; per method: RMS, max, growth,
    convergence time and wall time, measured as the table header says."""
    pre = os.path.join(tmp, "sim_%s_%d" % ("_".join(a.strip("-") for a in args[:1]), seed))
    run(["simulate"] + args + ["--seed", str(seed), "-o", pre])
    meta = json.load(open(pre + ".json"))
    t_truth, q_truth = quats(pre + "_truth.csv", "q_")
    res = {}
    for method in ["smooth", "filter"]:
        out = pre + "_" + method + ".csv"
        t0 = time.time()
        run([method, pre + ".csv", "-o", out])
        wall = time.time() - t0
        t, q = quats(out, "q_")
        err = angle_deg(q, q_truth)
        start = meta["static_s"] + (0.0 if method == "smooth" else 10.0)
        m = t >= start
        e, tm = err[m], t[m]
        first = e[tm < tm[0] + 60]; last = e[tm > tm[-1] - 60]
        rms = lambda v: float(np.sqrt(np.mean(v ** 2)))
        conv = ""
        if method == "filter":
            moving = t >= meta["static_s"]
            bad = np.nonzero(moving & (err >= 2.0))[0]
            conv = "%.1f" % ((t[bad[-1]] if len(bad) else meta["static_s"]) - meta["static_s"])
            if len(bad) and bad[-1] == len(t) - 1:
                conv = "never"
        res[method] = dict(rms=rms(e), max=float(e.max()), growth=rms(last) - rms(first),
                           conv=conv, wall=wall)
    return res


def simulated_angle_tables(tmp, lines, quick):
    lines += ["## Joint angles on simulated trials", "",
              "Error = angle between estimated and true `q_S1S2` (`PREFIX_truth.csv`), from the "
              "first movement (smoother) or 10 s after it (filter); r estimated by jointkin. "
              "\"Growth\" = RMS of the last minute minus RMS of the first minute. "
              "\"Converged\" (filter) = seconds from the first movement until the error stays "
              "below 2° for the rest of the trial.", "",
              "| set-up | method | RMS ° | max ° | growth ° | converged s | wall s |",
              "|---|---|---|---|---|---|---|"]
    setups = [("gait 7 min, good", ["gait", "--duration", "420", "--grade", "good"]),
              ("gait 7 min, consumer", ["gait", "--duration", "420", "--grade", "consumer"]),
              ("robot 5 min, good", ["robot", "--duration", "300"]),
              ("robot half speed 5 min, good", ["robot", "--duration", "300", "--speed", "0.5"]),
              ("robot quarter speed 5 min, good", ["robot", "--duration", "300", "--speed", "0.25"]),
              ("arbitrary 5 min, good", ["arbitrary", "--duration", "300"]),
              ("gait 1 hour, good", ["gait", "--duration", "3600", "--grade", "good"])]
    if quick:
        setups = setups[:1]
    for name, args in setups:
        res = simulate_and_score(tmp, args, 21)
        for method in ["smooth", "filter"]:
            r = res[method]
            lines.append("| %s | %s | %.3f | %.3f | %+.3f | %s | %.2f |" % (
                name, method, r["rms"], r["max"], r["growth"], r["conv"], r["wall"]))
    lines.append("")
    if quick:
        return
    # The targets over several seeds: the spread of the RMS error.
    targets = [("gait 7 min, good", setups[0][1], 0.3, 0.5),
               ("gait 7 min, consumer", setups[1][1], 1.0, 2.0),
               ("robot half speed 5 min, good", setups[3][1], 1.0, 1.5)]
    seeds = list(range(1, 7))
    lines += ["### Over seeds %d–%d" % (seeds[0], seeds[-1]), "",
              "RMS error as above; min / median / max over the seeds, and how many exceed the "
              "target of the smoother and filter issues.", "",
              "| set-up | method | target ° | min ° | median ° | max ° | above target |",
              "|---|---|---|---|---|---|---|"]
    for name, args, t_smooth, t_filter in targets:
        per = [simulate_and_score(tmp, args, s) for s in seeds]
        for method, target in (("smooth", t_smooth), ("filter", t_filter)):
            v = np.array([p[method]["rms"] for p in per])
            above = ", ".join("seed %d: %.2f" % (s, x) for s, x in zip(seeds, v) if x > target)
            lines.append("| %s | %s | %.1f | %.3f | %.3f | %.3f | %s |" % (
                name, method, target, v.min(), np.median(v), v.max(), above or "none"))
    lines.append("")


FAMILIES = ["gait", "jog", "chair", "cycling", "robot", "arbitrary"]


def run_trial(tmp, motion, seed, grade, rate, duration, given=False, extra=(), methods=("smooth", "filter")):
    """One randomised trial (simulate --vary): per method the RMS angle error
    (from the first movement; filter from 10 s after it), r and b errors, or
    the failure."""
    pre = os.path.join(tmp, "v_%s_%s_%d_%g" % (motion, grade, seed, rate))
    if not os.path.exists(pre + ".json"):
        run(["simulate", motion, "--vary", "--seed", str(seed), "--grade", grade, "--rate",
             "%g" % rate, "--duration", "%g" % duration, "-o", pre])
    meta = json.load(open(pre + ".json"))
    _, q_truth = quats(pre + "_truth.csv", "q_")
    res = {}
    for method in methods:
        out = pre + "_%s%s%s.csv" % (method, "_given" if given else "", "_".join(extra))
        rep = out + ".json"
        args = [method, pre + ".csv", "-o", out, "--report", rep] + list(extra)
        if given:
            args += ["--r1", ",".join("%.9g" % v for v in meta["r1"]),
                     "--r2", ",".join("%.9g" % v for v in meta["r2"])]
        try:
            run(args)
        except RuntimeError as e:
            res[method] = dict(fail=str(e).splitlines()[-1][-160:])
            continue
        t, q = quats(out, "q_")
        err = angle_deg(q, q_truth)
        start = meta["static_s"] + (0.0 if method == "smooth" else 10.0)
        rms = float(np.sqrt(np.mean(err[t >= start] ** 2)))
        r = json.load(open(rep))
        cal = r["calibration"]
        e = np.concatenate([np.subtract(cal["r1"], meta["r1"]), np.subtract(cal["r2"], meta["r2"])])
        jc = r.get("joint_center", {})
        if jc.get("conditioning", {}).get("hinge"):
            v = np.array(jc["conditioning"]["weakest_direction"])
            e = e - e.dot(v) * v  # across the hinge's unobservable direction
        dr = 100 * max(np.linalg.norm(e[:3]), np.linalg.norm(e[3:]))
        db = max(np.linalg.norm(np.subtract(cal["acc_bias1"], meta["acc_bias1"])),
                 np.linalg.norm(np.subtract(cal["acc_bias2"], meta["acc_bias2"])))
        res[method] = dict(rms=rms, dr=dr, db=db, wall=r["time_s"]["total"],
                           relocks=r["filter"].get("relocks", 0) if method == "filter" else 0)
    return res


def dist(v):
    v = np.asarray(v, float)
    if len(v) == 0:
        return "–", "–", "–"
    return "%.3f" % np.median(v), "%.3f" % np.percentile(v, 90), "%.3f" % v.max()


def randomised_tables(tmp, lines, seeds, rate_seeds, duration):
    lines += ["## Randomised families (`jointkin simulate MOTION --vary`)", "",
              "Each seed draws its own set-up: motion parameters (gait: stride 0.7–1.1 Hz, "
              "pauses 5–20 s with or without turning on the spot, knee ab/adduction and rotation "
              "2–10°, heel-strike impacts; jog: 1.25–1.5 Hz with harder impacts; chair rises: "
              "4–6 s seated at 88–96° knee flexion; ergometer cycling 55–85 rpm, fixed hip), "
              "sensor mounting, |r| 5–30 cm, biases up to the grade's maxima (good: 0.05 m/s², "
              "1°/s; consumer: 0.3 m/s², 3°/s). %g s per trial, r estimated. RMS angle error "
              "against the truth (smoother from the first movement, filter from 10 s after it): "
              "median / 90th percentile / max over the seeds; r error = the larger of |Δr1|, "
              "|Δr2| (across the unobservable direction when the fit reports near-hinge motion); "
              "b error = the larger of |Δb1|, |Δb2|. Failed = exit status not 0." % duration, "",
              "| motion | grade | seeds | smoother ° med / p90 / max | filter ° med / p90 / max | "
              "r cm med / p90 / max | b m/s² med / p90 / max | failed | filter re-locks | "
              "smoother s (median) |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    for motion in FAMILIES:
        for grade in ["good", "consumer"]:
            per = [run_trial(tmp, motion, s, grade, 100, duration) for s in seeds]
            sm = [p["smooth"] for p in per if "rms" in p["smooth"]]
            fi = [p["filter"] for p in per if "rms" in p["filter"]]
            failed = sum("fail" in p[m] for p in per for m in ("smooth", "filter"))
            reasons = sorted({p[m]["fail"] for p in per for m in ("smooth", "filter") if "fail" in p[m]})
            lines.append("| %s | %s | %d | %s | %s | %s | %s | %d%s | %d | %.2f |" % (
                motion, grade, len(seeds), " / ".join(dist([x["rms"] for x in sm])),
                " / ".join(dist([x["rms"] for x in fi])), " / ".join(dist([x["dr"] for x in sm])),
                " / ".join(dist([x["db"] for x in sm])), failed,
                (" (" + "; ".join(reasons)[:200] + ")") if reasons else "",
                sum(x["relocks"] for x in fi), np.median([x["wall"] for x in sm]) if sm else 0))
            print(motion, grade, "done", file=sys.stderr, flush=True)
    lines.append("")
    lines += ["### With the true r given (good grade)", "",
              "The smoother should never lose to the filter: trials where its RMS error exceeds "
              "the filter's by more than 0.01°.", "",
              "| motion | seeds | smoother ° med / p90 / max | filter ° med / p90 / max | smoother worse |",
              "|---|---|---|---|---|"]
    for motion in FAMILIES:
        per = [run_trial(tmp, motion, s, "good", 100, duration, given=True) for s in seeds]
        ok = [p for p in per if "rms" in p["smooth"] and "rms" in p["filter"]]
        worse = ["%d: %.2f vs %.2f" % (s, p["smooth"]["rms"], p["filter"]["rms"])
                 for s, p in zip(seeds, per) if p in ok and p["smooth"]["rms"] > p["filter"]["rms"] + 0.01]
        lines.append("| %s | %d | %s | %s | %d%s |" % (
            motion, len(seeds), " / ".join(dist([p["smooth"]["rms"] for p in ok])),
            " / ".join(dist([p["filter"]["rms"] for p in ok])), len(worse),
            (" (seeds " + ", ".join(worse) + ")") if worse else ""))
    lines.append("")
    lines += ["### Rates (gait, good grade)", "",
              "The same randomised gait sampled at each rate; %g s per trial." % duration, "",
              "| rate Hz | seeds | smoother ° med / p90 / max | filter ° med / p90 / max | failed | smoother s (median) |",
              "|---|---|---|---|---|---|"]
    for rate in [50, 100, 200, 500, 1000]:
        per = [run_trial(tmp, "gait", s, "good", rate, duration) for s in rate_seeds]
        sm = [p["smooth"] for p in per if "rms" in p["smooth"]]
        fi = [p["filter"] for p in per if "rms" in p["filter"]]
        failed = sum("fail" in p[m] for p in per for m in ("smooth", "filter"))
        lines.append("| %d | %d | %s | %s | %d | %.2f |" % (
            rate, len(rate_seeds), " / ".join(dist([x["rms"] for x in sm])),
            " / ".join(dist([x["rms"] for x in fi])), failed,
            np.median([x["wall"] for x in sm]) if sm else 0))
        print("rate", rate, "done", file=sys.stderr, flush=True)
    lines.append("")


BIAS_PRIORS = ["0.05", "0.2", "0.5", "1.0"]


def bias_prior_table(shared, tmp, lines, seeds, duration):
    """The smoother's error over the joint-centre fit's bias prior: the
    evidence for the default (--jc-acc-bias 0.5)."""
    lines += ["## The accelerometer-bias prior (`--jc-acc-bias`)", "",
              "The joint-centre fit's zero-mean prior on b1, b2 (std, m/s²) against the "
              "smoother's RMS angle error (median / 90th percentile over seeds %d–%d, "
              "randomised families, %g s, r estimated) and the recorded sets' mean (shift 1). "
              "No value is best everywhere; the default 0.5 covers consumer-grade offsets." % (
                  seeds[0], seeds[-1], duration), "",
              "| motion | grade | " + " | ".join("σ %s" % b for b in BIAS_PRIORS) + " |",
              "|---|---|" + "---|" * len(BIAS_PRIORS)]
    for motion in FAMILIES:
        for grade in ["good", "consumer"]:
            cells = []
            for b in BIAS_PRIORS:
                per = [run_trial(tmp, motion, s, grade, 100, duration, extra=("--jc-acc-bias", b),
                                 methods=("smooth",)) for s in seeds]
                v = [p["smooth"]["rms"] for p in per if "rms" in p["smooth"]]
                fails = len(per) - len(v)
                cells.append("%.3f / %.3f%s" % (np.median(v), np.percentile(v, 90),
                                                " (%d failed)" % fails if fails else "") if v else "–")
            lines.append("| %s | %s | %s |" % (motion, grade, " | ".join(cells)))
        print("bias prior", motion, "done", file=sys.stderr, flush=True)
    if os.path.isdir(shared):
        cells = []
        for b in BIAS_PRIORS:
            v = []
            for ref in sorted(glob.glob(os.path.join(shared, "*_ref.csv"))):
                out = os.path.join(tmp, "bp_%s_%s.csv" % (os.path.basename(ref), b))
                run(["smooth", ref.replace("_ref.csv", ".csv"), "-o", out, "--jc-acc-bias", b])
                v.append(dfjimu_score(quats(out, "q_")[1], ref, 1))
            cells.append("%.3f (mean)" % np.mean(v))
        lines.append("| recorded dfjimu | – | %s |" % " | ".join(cells))
    lines.append("")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--shared", default=os.path.join(ROOT, "..", "shared", "data", "dfjimu"))
    ap.add_argument("--out", default=os.path.join(ROOT, "docs", "validation.md"))
    ap.add_argument("--quick", action="store_true", help="one simulated set-up only")
    ap.add_argument("--seeds", type=int, default=20, help="seeds per randomised family")
    ap.add_argument("--rate-seeds", type=int, default=10, help="seeds per rate")
    ap.add_argument("--duration", type=float, default=180.0, help="randomised trials [s]")
    ap.add_argument("--only-randomised", action="store_true",
                    help="only the randomised families (a separate file, --out)")
    a = ap.parse_args()
    if not os.path.exists(EXE):
        sys.exit("build first: scripts/build.sh")
    lines = ["# Validation", "",
             "Produced by `scripts/validate.py` (%s, %s). Regenerate after any change "
             "to the estimators." % (time.strftime("%Y-%m-%d"), run(["--version"]).strip()), ""]
    with tempfile.TemporaryDirectory() as tmp:
        if a.only_randomised:
            randomised_tables(tmp, lines, list(range(1, a.seeds + 1)),
                              list(range(1, a.rate_seeds + 1)), a.duration)
        elif os.path.isdir(a.shared):
            joint_center_tables(a.shared, tmp, lines)
            recorded_angle_tables(a.shared, tmp, lines)
        else:
            lines += ["(recorded data not found at %s: skipped)" % a.shared, ""]
        if not a.only_randomised:
            simulated_angle_tables(tmp, lines, a.quick)
            if not a.quick:
                randomised_tables(tmp, lines, list(range(1, a.seeds + 1)),
                                  list(range(1, a.rate_seeds + 1)), a.duration)
                bias_prior_table(a.shared, tmp, lines, list(range(1, 6)), 120.0)
    with open(a.out + ".tmp", "w") as f:
        f.write("\n".join(lines) + "\n")
    os.replace(a.out + ".tmp", a.out)
    print("wrote", a.out)


if __name__ == "__main__":
    main()
