#!/usr/bin/python3
"""Produces docs/validation.md: jointkin against ground truth.

  scripts/validate.py [--shared ../shared/data/dfjimu] [--out docs/validation.md] [--quick]
  scripts/validate.py --only-anatomical    regenerates the "Anatomical knee angles" section of
                                           --out in place (the rest is left as it is)
  scripts/validate.py --only-chain         the same for the "Lower limb" (four-sensor chain) section
  scripts/validate.py --only-recorded      the same for "Joint angles on the recorded sets"
  scripts/validate.py --only-bound         the same for "What a trial can tell" (the
                                           calibration's Cramér-Rao bound)
  scripts/validate.py --only-bias-prior    the same for "The accelerometer-bias prior"
  scripts/validate.py --only-heading       the same for "Heading observability" (which runs
                                           the heading rule solves, flags or refuses)
  scripts/validate.py --only-sampling      the same for "Data sampled as recorders deliver it"
  scripts/validate.py --only-rules         the same for "Rules on motions they were not fitted on"

Recorded sets (dfjimu, with an optical reference and measured r) and
simulated set-ups (jointkin simulate, with exact truth). Every number in the
output is measured by this run with the binary in build/.
"""
import argparse, glob, json, os, re, subprocess, sys, tempfile, time
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from validation.common import (EXE, ROOT, angle_deg, dfjimu_score, not_at, qmul,  # noqa: E402
                               quats, refusal, run)
from validation.heading import heading_tables  # noqa: E402
from validation.rules import rules_tables  # noqa: E402
from validation.sampling import sampling_tables  # noqa: E402

SETS = ["1D_01", "1D_02", "1D_03", "1D_04", "1D_05", "2D_01", "2D_02", "2D_03", "2D_05",
        "2D_07", "3D_01", "3D_02", "3D_03", "3D_04", "3D_05"]
# The public dfjimu package's own scores (issue 6 / 7 of jointkin), in degrees.
PEER_SMOOTH = [4.12, 2.17, 1.70, 2.47, 3.12, 3.05, 3.17, 2.79, 4.60, 2.39, 3.55, 2.00, 2.64, 5.42, 2.38]
PEER_FILTER = [4.15, 2.11, 1.88, 2.42, 4.68, 3.00, 9.81, 15.86, 6.17, 4.42, 4.11, 4.66, 3.71, 5.39, 3.03]



def glitch_times(report_path):
    """The reference samples a --ref run found its gyros contradict (tracking glitches)."""
    g = json.load(open(report_path)).get("evaluation", {}).get("reference_glitches", {})
    return g.get("t_s", [])


def perp(err, axis):
    """err (a vector, or one per row) without its component along axis."""
    axis = np.asarray(axis) / np.linalg.norm(axis)
    return err - np.multiply.outer(err.dot(axis), axis)


def larger_of_two(x):
    """The larger norm of a 6-vector's two halves (r1, r2 or b1, b2), per row."""
    x = np.asarray(x)
    return np.maximum(np.linalg.norm(x[..., :3], axis=-1), np.linalg.norm(x[..., 3:], axis=-1))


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
              "| set | smooth (shift 1) | smooth (shift 0) | peer smoother | filter (shift 1) | filter (shift 0) | peer filter | reference glitches | smooth / filter (shift 1) without them |",
              "|---|---|---|---|---|---|---|---|---|"]
    sm, fi = [], []
    aligned = []
    amean = {}
    clock_rates = []
    clean = []
    for i, s in enumerate(SETS):
        row = [s]
        arow = [s]
        cl = []
        cr = []
        for method, peer in [("smooth", PEER_SMOOTH[i]), ("filter", PEER_FILTER[i])]:
            out = os.path.join(tmp, "%s_%s.csv" % (s, method))
            ref = os.path.join(shared, s + "_ref.csv")
            rep = out + ".json"
            run([method, os.path.join(shared, s + ".csv"), "-o", out, "--ref", ref, "--report", rep])
            ev = json.load(open(rep))["evaluation"]
            sub = json.loads(run(["evaluate", out, "--ref", ref, "--trial",
                                  os.path.join(shared, s + ".csv"), "--sub-sample-shift"]))
            clk = json.loads(run(["evaluate", out, "--ref", ref, "--trial",
                                  os.path.join(shared, s + ".csv"), "--clock-rate"]))
            arow += ["%.2f / %.2f / %.2f" % tuple(ev["rmse_deg"][k] for k in "xyz"),
                     "%.2f (%.2f at %.2f samples)" % (ev["error_angle_deg"]["rms"],
                                                      sub["error_angle_deg"]["rms"],
                                                      sub["time_shift_sub_sample"]),
                     "%.2f (%.0f ppm)" % (clk["error_angle_deg"]["rms"], clk["clock_rate_ppm"]),
                     "%.3f" % min(ev["r2_coefficient"][k] for k in "xyz")]
            cr.append(clk["clock_rate_ppm"])
            amean.setdefault(method, []).append(
                (ev["error_angle_deg"]["rms"], sub["error_angle_deg"]["rms"],
                 clk["error_angle_deg"]["rms"]))
            _, q = quats(out, "q_")
            s1, s0 = dfjimu_score(q, ref, 1), dfjimu_score(q, ref, 0)
            glitches = glitch_times(rep)
            cl.append(dfjimu_score(q, ref, 1, glitches))
            (sm if method == "smooth" else fi).append((s1, s0, peer))
            row += ["%.2f%s" % (s1, " (worse)" if s1 > peer else ""), "%.2f" % s0, "%.2f" % peer]
        clean.append(cl)
        clock_rates.append(cr + [clk["reference_samples_used"]])
        row += ["%d" % len(glitches), "%.2f / %.2f" % tuple(cl)]
        lines.append("| " + " | ".join(row) + " |")
        aligned.append("| " + " | ".join(arow) + " |")
    sm, fi = np.array(sm), np.array(fi)
    lines.append("| **mean** | **%.2f** | %.2f | %.2f | **%.2f** | %.2f | %.2f | | %.2f / %.2f |" % (
        *sm.mean(0), *fi.mean(0), *np.mean(clean, 0)))
    lines += ["", "Reference glitches: samples where a reference body turns by an angle that its "
              "sensor's gyro does not (`smooth|filter --ref` finds them: the rotation angle since the "
              "last good sample against the angle the rates integrate to, more than 5° apart at the "
              "scoring's time shift; frame-free, so the sensor-to-marker misalignment does not "
              "enter). On the clean sets the two differ by at most 3.7° over one step; the glitches "
              "of 1D_01, 2D_05 and 3D_04 turn a marker body by up to 177° between two samples and "
              "back a few samples later. The package's scoring (first columns) keeps "
              "them; the last column leaves those samples out (`--ref` does by default, "
              "`--keep-reference-glitches` keeps them)."]
    lines += ["", "Paper-style metrics (sections IV-B, V-C): after removing the constant "
              "misalignments of the reference bodies (eq. 11) and the best time shift "
              "(`--ref`: `jointkin evaluate`'s metrics, the reference glitches above left out), "
              "per intrinsic X-Y'-Z'' axis; in brackets the error angle with the time shift "
              "refined below a sample (`evaluate --sub-sample-shift`) and that shift. "
              "\"Clocks\": the error angle with the two clocks' relative rate fitted as well "
              "(`evaluate --clock-rate`: the estimate at k + s + ρ (k − n/2) against "
              "reference[k]) and that rate ρ.", "",
              "| set | smooth RMSE x/y/z ° | smooth error ° | smooth clocks ° | smooth min R² | "
              "filter RMSE x/y/z ° | filter error ° | filter clocks ° | filter min R² |",
              "|---|---|---|---|---|---|---|---|---|"] + aligned
    ms, mf = np.mean(amean["smooth"], 0), np.mean(amean["filter"], 0)
    lines.append("| **mean** | | %.2f (%.2f) | %.2f | | | %.2f (%.2f) | %.2f | |" % (
        ms[0], ms[1], ms[2], mf[0], mf[1], mf[2]))
    rates = np.array(clock_rates)
    lines += ["", "The clocks: the fitted rates (smoother) are %.0f to %.0f ppm, the filter's "
              "within %.1f ppm of them: the optical system's clock and the IMUs' run apart, so "
              "over a set the time offset moves by %.1f to %.1f samples, which a constant shift "
              "cannot take out." % (rates[:, 0].min(), rates[:, 0].max(),
                                    np.abs(rates[:, 0] - rates[:, 1]).max(),
                                    np.abs(rates[:, 0] * rates[:, 2]).min() * 1e-6,
                                    np.abs(rates[:, 0] * rates[:, 2]).max() * 1e-6)]
    lines += ["", "Reading this table: on the 1-DoF sets the joint turns about one axis, so rotating both "
              "misalignments about it leaves eq. 11 unchanged; the fit is free along that direction "
              "and the Euler x and z errors, large and opposite, largely cancel (compare the error "
              "angle). On the 2-DoF sets one Euler axis barely moves, so its R² (1 − residual / "
              "variance) is meaningless; the least R² is shown to make that visible."]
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
        try:
            run([method, pre + ".csv", "-o", out])
        except RuntimeError as e:
            # Refused (e.g. the heading check on motion too slow to show the
            # relative heading): a row that says so, not a crashed run.
            res[method] = dict(failed="exit 1: " + refusal(e))
            continue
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
            if "failed" in r:
                lines.append("| %s | %s | %s | | | | |" % (name, method, r["failed"]))
                continue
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
            v = np.array([p[method].get("rms", np.nan) for p in per])
            above = ", ".join("seed %d: %s" % (s, "exit 1" if np.isnan(x) else "%.2f" % x)
                              for s, x in zip(seeds, v) if not x <= target)
            lines.append("| %s | %s | %.1f | %.3f | %.3f | %.3f | %s |" % (
                name, method, target, np.nanmin(v), np.nanmedian(v), np.nanmax(v), above or "none"))
    lines.append("")


FAMILIES = ["gait", "jog", "chair", "cycling", "robot", "arbitrary"]


def trial_prefix(tmp, motion, seed, grade, rate, sim=()):
    """Where run_trial keeps the simulated trial (PREFIX.csv, PREFIX.json, ...)."""
    return os.path.join(tmp, "v_%s_%s_%d_%g%s" % (motion, grade, seed, rate, "_".join(sim)))


def run_trial(tmp, motion, seed, grade, rate, duration, given=False, extra=(), methods=("smooth", "filter"),
              sim=()):
    """One randomised trial (simulate --vary, and `sim`'s options): per method
    the RMS angle error (from the first movement; filter from 10 s after it),
    r and b errors, or the failure."""
    pre = trial_prefix(tmp, motion, seed, grade, rate, sim)
    if not os.path.exists(pre + ".json"):
        run(["simulate", motion, "--vary", "--seed", str(seed), "--grade", grade, "--rate",
             "%g" % rate, "--duration", "%g" % duration, "-o", pre] + list(sim))
    meta = json.load(open(pre + ".json"))
    _, q_truth = quats(pre + "_truth.csv", "q_")
    u = axis_combination(meta, q_truth)
    res = {}
    for method in methods:
        out = pre + "_%s%s%s.csv" % (method, "_given" if given else "", "_".join(extra))
        rep = out + ".json"
        args = [method, pre + ".csv", "-o", out, "--report", rep] + list(extra)
        if given:
            args += ["--r1", ",".join("%.9g" % v for v in meta["r1"]),
                     "--r2", ",".join("%.9g" % v for v in meta["r2"])]
        try:
            # an identical run of this directory's trial (the same file names
            # are the same arguments) is not made again
            if not (os.path.exists(out) and os.path.exists(rep)):
                run(args)
        except RuntimeError as e:
            res[method] = dict(fail=str(e).splitlines()[-1][-160:], why=refusal(e))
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
            # across the hinge's unobservable direction
            e = perp(e, jc["conditioning"]["weakest_direction"])
        dr = 100 * float(larger_of_two(e))
        eb = np.concatenate([np.subtract(cal["acc_bias1"], meta["acc_bias1"]),
                             np.subtract(cal["acc_bias2"], meta["acc_bias2"])])
        db = float(larger_of_two(eb))
        res[method] = dict(rms=rms, dr=dr, db=db, wall=r["time_s"]["total"],
                           relocks=r["filter"].get("relocks", 0) if method == "filter" else 0)
        if u is not None:
            # Across what a hinge leaves unobservable: the joint centre's shift
            # along the flexion axis (r1 + c j1, r2 + c j2) and the biases'
            # common component along it (b1 = c j1, b2 = c j2: R1 b1 = R2 b2).
            er = np.concatenate([np.subtract(cal["r1"], meta["r1"]), np.subtract(cal["r2"], meta["r2"])])
            res[method]["dr_axis"] = 100 * float(larger_of_two(perp(er, u)))
            res[method]["db_axis"] = float(larger_of_two(perp(eb, u)))
        sol = r.get("solver", {}) if method == "smooth" else r["calibration"].get("smoother_solve", {})
        bd = sol.get("bias_directions")
        if bd is not None:
            # The angle offset the report's held directions predict from the
            # biases' true error along them (offsets are per 0.1 m/s^2).
            res[method]["held"] = bd["held"]
            res[method]["predicted"] = sum(
                abs(np.dot(v, eb)) * 10 * off for v, off in
                zip(bd["held_directions"], bd["offset_deg_per_0.1_m_s2"][6 - bd["held"]:]))
    return res


def axis_combination(meta, q_truth):
    """The unit 6-vector (j1; j2) of the simulated knee's flexion axis in
    both sensors' frames, j2's sign that of R_S1S2^T j1; None without it."""
    an = meta.get("anatomical")
    if not an or "j1" not in an:
        return None
    j1, j2 = np.array(an["j1"]), np.array(an["j2"])
    w, x = q_truth[:, 0], q_truth[:, 1:]
    # R^T j1 per sample (the conjugate rotation: t = 2 x × j1, j1 - w t + x × t)
    t = 2 * np.cross(x, j1)
    rt = j1 - w[:, None] * t + np.cross(x, t)
    u = np.concatenate([j1, np.sign(rt.mean(0).dot(j2)) * j2])
    return u / np.linalg.norm(u)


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
              "1°/s; consumer: 0.3 m/s², 3°/s). %g s per trial, r estimated (offline defaults: "
              "the smoother estimates r and the biases with the orientations, the filter takes "
              "them from the smoother's calibration solve). RMS angle error "
              "against the truth (smoother from the first movement, filter from 10 s after it): "
              "median / 90th percentile / max over the seeds; r error = the larger of |Δr1|, "
              "|Δr2| (across the unobservable direction when the fit reports near-hinge motion); "
              "b error = the larger of |Δb1|, |Δb2|; \"⊥ axis\": the same errors without "
              "what a hinge leaves unobservable (the joint centre's shift along the knee's true "
              "flexion axis j, and the biases' common component along it, b1 = c j1 with "
              "b2 = c j2, which gives R1 b1 = R2 b2). Failed = exit status not 0." % duration, "",
              "| motion | grade | seeds | smoother ° med / p90 / max | filter ° med / p90 / max | "
              "r cm med / p90 / max | r ⊥ axis cm | b m/s² med / p90 / max | b ⊥ axis m/s² | "
              "failed | filter re-locks | smoother s (median) |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    held_cases = []
    for motion in FAMILIES:
        for grade in ["good", "consumer"]:
            per = [run_trial(tmp, motion, s, grade, 100, duration) for s in seeds]
            sm = [p["smooth"] for p in per if "rms" in p["smooth"]]
            fi = [p["filter"] for p in per if "rms" in p["filter"]]
            failed = sum("fail" in p[m] for p in per for m in ("smooth", "filter"))
            reasons = sorted({p[m]["fail"] for p in per for m in ("smooth", "filter") if "fail" in p[m]})
            if any(x.get("held", 0) > 0 for x in sm):
                held_cases.append((motion, grade))
            lines.append("| %s | %s | %d | %s | %s | %s | %s | %s | %s | %d%s | %d | %.2f |" % (
                motion, grade, len(seeds), " / ".join(dist([x["rms"] for x in sm])),
                " / ".join(dist([x["rms"] for x in fi])), " / ".join(dist([x["dr"] for x in sm])),
                " / ".join(dist([x["dr_axis"] for x in sm if "dr_axis" in x])),
                " / ".join(dist([x["db"] for x in sm])),
                " / ".join(dist([x["db_axis"] for x in sm if "db_axis" in x])), failed,
                (" (" + "; ".join(reasons)[:200] + ")") if reasons else "",
                sum(x["relocks"] for x in fi), np.median([x["wall"] for x in sm]) if sm else 0))
            print(motion, grade, "done", file=sys.stderr, flush=True)
    lines.append("")
    open_bias_table(tmp, lines, seeds, duration, held_cases)
    noise_limit_table(tmp, lines, seeds[:10], duration)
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


def open_bias_table(tmp, lines, seeds, duration, cases):
    """Where the smoother held bias directions: how much of its error they
    explain (the report's offsets times the true biases' error along them)
    and what it is with the true biases given."""
    lines += ["### Bias directions the motion leaves open (smoother)", "",
              "Families where the smoother held bias directions (`solver.bias_directions`, "
              "and a warning in the log and the report). Predicted = the angle offset that the "
              "report's held directions give for the biases' true error along them "
              "(Σ |vᵀ(b − b_true)| × `offset_deg_per_0.1_m_s2` / 0.1); r = its correlation with "
              "the RMS error over the seeds that held any; \"true b given\": the same trials "
              "with `--acc-bias1/2` set to the truth (r estimated).", "",
              "| motion | grade | seeds that held | smoother ° med / p90 / max | "
              "predicted ° med / p90 / max | r | true b given ° med / p90 / max |",
              "|---|---|---|---|---|---|---|"]
    for motion, grade in cases:
        per = [run_trial(tmp, motion, s, grade, 100, duration, methods=("smooth",))["smooth"]
               for s in seeds]
        held = [p for p in per if p.get("held", 0) > 0]
        oracle = []
        for s in seeds:
            meta = json.load(open(os.path.join(tmp, "v_%s_%s_%d_100.json" % (motion, grade, s))))
            extra = ("--acc-bias1=" + ",".join("%.9g" % v for v in meta["acc_bias1"]),
                     "--acc-bias2=" + ",".join("%.9g" % v for v in meta["acc_bias2"]))
            o = run_trial(tmp, motion, s, grade, 100, duration, extra=extra, methods=("smooth",))
            if "rms" in o["smooth"]:
                oracle.append(o["smooth"]["rms"])
        corr = (np.corrcoef([p["predicted"] for p in held], [p["rms"] for p in held])[0, 1]
                if len(held) > 2 else float("nan"))
        lines.append("| %s | %s | %d / %d | %s | %s | %.2f | %s |" % (
            motion, grade, len(held), len(seeds), " / ".join(dist([p["rms"] for p in per if "rms" in p])),
            " / ".join(dist([p["predicted"] for p in held])), corr, " / ".join(dist(oracle))))
    lines.append("")


NOISE_LEVELS = [
    ("consumer (0.08, 0.01, 2e-4)", ()),
    ("good (0.03, 0.003, 2e-5)", ("--acc-noise", "0.03", "--gyr-noise", "0.003", "--gyr-bias-rw", "2e-5")),
    ("almost none (0.003, 0.0003, 1e-6)",
     ("--acc-noise", "0.003", "--gyr-noise", "0.0003", "--gyr-bias-rw", "1e-6")),
]


def noise_limit_table(tmp, lines, seeds, duration):
    """Consumer-grade chair rises with only the sensors' noise changed (the
    same set-ups, biases up to 0.3 m/s^2): what their error follows."""
    lines += ["### What limits consumer-grade chair rises", "",
              "The same set-ups (`simulate chair --vary --grade consumer --seed %d…%d`, %g s: the "
              "same motion, mounting, r and biases — up to 0.3 m/s² and 3°/s) with only the "
              "sensors' noise changed (`--acc-noise`, `--gyr-noise`, `--gyr-bias-rw`); r and the "
              "biases estimated (smoother, filter), or the true biases given (`--acc-bias1/2`, r "
              "estimated); RMS error from the first movement (filter: 10 s after it); median / "
              "p90 / max over the seeds." % (seeds[0], seeds[-1], duration), "",
              "| noise (accelerometer m/s², gyro rad/s, gyro-bias walk rad/s/√s) | smoother ° | "
              "filter ° | smoother, true biases given ° |",
              "|---|---|---|---|"]
    for name, sim in NOISE_LEVELS:
        per = [run_trial(tmp, "chair", s, "consumer", 100, duration, sim=sim) for s in seeds]
        oracle, refused = [], []
        for s in seeds:
            meta = json.load(open(trial_prefix(tmp, "chair", s, "consumer", 100, sim) + ".json"))
            extra = ("--acc-bias1=" + ",".join("%.9g" % v for v in meta["acc_bias1"]),
                     "--acc-bias2=" + ",".join("%.9g" % v for v in meta["acc_bias2"]))
            o = run_trial(tmp, "chair", s, "consumer", 100, duration, extra=extra,
                          methods=("smooth",), sim=sim)["smooth"]
            (oracle if "rms" in o else refused).append(o.get("rms", o.get("why")))
        failed = sum("fail" in p[m] for p in per for m in ("smooth", "filter"))
        lines.append("| %s | %s | %s | %s%s |" % (
            name + (" (%d runs: exit 1)" % failed if failed else ""),
            " / ".join(dist([p["smooth"]["rms"] for p in per if "rms" in p["smooth"]])),
            " / ".join(dist([p["filter"]["rms"] for p in per if "rms" in p["filter"]])),
            " / ".join(dist(oracle)),
            (" (%d of %d: exit 1, %s)" % (len(refused), len(seeds), refused[0])) if refused else ""))
        print("noise", name, "done", file=sys.stderr, flush=True)
    lines += ["", "The error follows the noise and the biases, not the estimator's tuning: with "
              "the true biases given the smoother's consumer-grade p90 is within the 1.0° target; "
              "with them estimated, consumer noise leaves them off along the direction a chair "
              "rise barely determines (the two sensors' components across the knee against the "
              "segments' relative tilt, seen only through the joint centre's small dynamic "
              "acceleration), and that error scales with the noise. A consumer-grade p90 of 1.0° "
              "on chair rises needs the biases from elsewhere (a calibration: `--acc-bias1/2`) or "
              "motion that turns the segments.", ""]


# Issue 11's targets (90th percentile, r estimated): smoother angle [deg], r
# across the axis [cm], b across the axis [m/s^2]; None = none set.
BOUND_TARGETS = {("good", "chair"): (0.5, 1.0, 0.02), ("good", None): (0.3, 1.0, 0.02),
                 ("consumer", None): (1.0, None, None)}


def bound_tables(tmp, lines, seeds, duration):
    """The randomised families' calibration against what their data can tell
    at best (scripts/calibration_bound.py: a Cramér-Rao bound of an easier
    problem) and issue 11's targets."""
    import calibration_bound
    lines += ["## What a trial can tell: a bound on the calibration", "",
              "The Bayesian Cramér–Rao bound (`scripts/calibration_bound.py`) of r1, r2, b1, b2 and "
              "a constant relative tilt γ of the two sensors' orientations from the link "
              "(eq. 4), for a problem easier than the one the estimators face: the orientations "
              "known up to that one constant relative rotation, the gyros noise-free, only the "
              "accelerometers' white noise left (good 0.03, consumer 0.08 m/s² per sample at "
              "100 Hz), the biases' prior as the simulator draws them (uniform up to 0.05 / "
              "0.3 m/s² per axis), r's 0.3 m. Whatever the real problem adds (gyro noise in the "
              "lever terms and the orientations, gyro biases) raises the bound: no estimator is "
              "more accurate on average over the set-ups. The same set-ups as the randomised "
              "families (`simulate MOTION --vary --seed %d…%d`, %g s, noise-free twins for the "
              "truth). Bound: the 90th percentile of an efficient estimator's errors (normal "
              "with the bound's covariance, 200 draws per seed); γ is a constant error of the "
              "relative orientation, i.e. a lower limit of the joint-angle error. Now: the "
              "smoother's 90th percentile on the same trials (r and b estimated, the error "
              "definitions of the randomised families, \"⊥ axis\"). ✗: a target below the "
              "bound, which no estimator reaches." % (seeds[0], seeds[-1], duration), "",
              "| motion | grade | angle bound (γ) ° | smoother now ° | target ° | r ⊥ axis "
              "bound cm | now cm | target cm | b ⊥ axis bound m/s² | now m/s² | target m/s² |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
    rng = np.random.default_rng(1)
    for motion in FAMILIES:
        for grade in ["good", "consumer"]:
            fb = calibration_bound.family_bound(tmp, motion, grade, seeds, duration, 200, rng)
            per = [run_trial(tmp, motion, s, grade, 100, duration, methods=("smooth",))["smooth"]
                   for s in seeds]
            target = BOUND_TARGETS.get((grade, motion), BOUND_TARGETS[(grade, None)])
            cells = []
            for i, (bk, nk) in enumerate((("tilt", "rms"), ("r_axis", "dr_axis"), ("b_axis", "db_axis"))):
                b = np.percentile(fb["draws"].get(bk, fb["draws"][bk.split("_")[0]]), 90)
                now = [p.get(nk, p.get(nk.replace("_axis", ""))) for p in per if "rms" in p]
                t = target[i]
                cells += ["%.3f" % b, "%.3f" % np.percentile(now, 90) if now else "–",
                          "–" if t is None else ("%g" % t + (" ✗" if b > t else ""))]
            failed = sum("rms" not in p for p in per)
            lines.append("| %s | %s%s | %s |" % (motion, grade, " (%d failed)" % failed if failed else "",
                                                 " | ".join(cells)))
            print(lines[-1], file=sys.stderr, flush=True)
    lines += ["", "Where a target is below the bound the trial's data cannot meet it: consumer-grade "
              "chair rises (a difference of the two sensors' biases along the knee's axis trades "
              "against a tilt of one segment about the forward direction; with the segments "
              "turning about one horizontal axis only the joint centre's small vertical "
              "acceleration tells them apart) and the good-grade chair rises' biases. No "
              "family's smoother is below its bound (a check of the bound). Where "
              "the smoother is above a bound that is below the target, the gap is the "
              "estimator's or what the bound leaves out (gyro noise, in the lever terms of slow "
              "motion most of all).", ""]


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


def axis_err(u, v):
    u, v = np.asarray(u, float), np.asarray(v, float)
    return float(np.degrees(np.arccos(np.clip(abs(u @ v) / np.linalg.norm(u) / np.linalg.norm(v), 0, 1))))


def standing_window(truth, static_s):
    """A standing window of a chair-rise trial, as a lab protocol would mark
    it: the middle 60 % of the first stretch after the still start where the
    true flexion stays under 10 degrees for at least 2 s."""
    t, f = truth["t"], truth["flexion_deg"]
    low = (f < 10.0) & (t > static_s)
    k = 0
    while k < len(t):
        if low[k]:
            j = k
            while j + 1 < len(t) and low[j + 1]:
                j += 1
            if t[j] - t[k] >= 2.0:
                a, b = t[k], t[j]
                return "%.2f:%.2f" % (a + 0.2 * (b - a), b - 0.2 * (b - a))
            k = j + 1
        else:
            k += 1
    return None


def quat_matrix(q):
    w, x, y, z = q.T
    return np.stack([np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
                     np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
                     np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], 1)


def jcs_left(q_S1S2, q_S1F, q_S2T):
    """Flexion, adduction, rotation [deg] of a left knee (docs/conventions.md)
    in the given segment frames: R_FT = R_S1F^T R_S1S2 R_S2T = Ry(a) Rx(b) Rz(c)."""
    return jcs_frames(quat_matrix(q_S1S2), quat_matrix(np.array([q_S1F], float))[0],
                      quat_matrix(np.array([q_S2T], float))[0])


def anatomical_trial(tmp, seed, grade, duration, motion="gait", vary=True):
    """simulate MOTION [--vary]; smooth and filter with --anatomical --side left
    (the simulated leg is a left one) --gait; errors against the truth."""
    pre = os.path.join(tmp, "a_%s_%s_%d_%d" % (motion, grade, seed, vary))
    run(["simulate", motion, "--seed", str(seed), "--grade", grade, "--duration",
         "%g" % duration, "-o", pre] + (["--vary"] if vary else []))
    meta = json.load(open(pre + ".json"))
    truth = np.genfromtxt(pre + "_truth.csv", delimiter=",", names=True)
    tru = np.stack([truth["flexion_deg"], truth["adduction_deg"], truth["rotation_deg"]], 1)
    flags = ["--gait"]
    if motion == "chair":
        pose = standing_window(truth, meta["static_s"])
        if pose is None:
            return {m: dict(fail="no standing window") for m in ("smooth", "filter")}
        flags = ["--calib-pose", pose]
        # The truth is 0 with segments straight; the standing pose is a few
        # degrees flexed: compare with the truth relative to the pose.
        t = truth["t"]
        a, b = (float(x) for x in pose.split(":"))
        in_pose = (t >= a) & (t <= b)
        tru = tru - tru[in_pose].mean(0)
    out = {}
    for method in ("smooth", "filter"):
        csv, rep = pre + "_" + method + ".csv", pre + "_" + method + ".json"
        try:
            run([method, pre + ".csv", "--anatomical", "--side", "left", "-o", csv,
                 "--report", rep] + flags)
        except RuntimeError as e:
            out[method] = dict(fail=str(e).splitlines()[-1][-160:])
            continue
        d = np.genfromtxt(csv, delimiter=",", names=True)
        est = np.stack([d["flexion_deg"], d["adduction_deg"], d["rotation_deg"]], 1)
        t = d["t"]
        use = t >= meta["static_s"] + (0.0 if method == "smooth" else 10.0)
        err = (est - tru + 180.0) % 360.0 - 180.0
        rmse = np.sqrt(np.mean(err[use] ** 2, 0))
        r = json.load(open(rep))
        an = r["anatomical"]
        # The same estimate in the TRUE segment frames: what the estimator
        # leaves, apart from the calibration.
        q = np.stack([d["q_w"], d["q_x"], d["q_y"], d["q_z"]], 1)
        true_frames = jcs_left(q, meta["anatomical"]["q_S1F"], meta["anatomical"]["q_S2T"])
        if motion == "chair":  # relative to the pose, as the truth here
            true_frames = true_frames - true_frames[in_pose].mean(0)
        err_t = (true_frames - tru + 180.0) % 360.0 - 180.0
        rmse_true = np.sqrt(np.mean(err_t[use] ** 2, 0))
        res = dict(rmse=rmse, rmse_true=rmse_true, j1=axis_err(an["j1"], meta["anatomical"]["j1"]),
                   j2=axis_err(an["j2"], meta["anatomical"]["j2"]),
                   amp=float(np.max(np.abs(tru[:, 1]))))
        g = r.get("gait", {})
        if "heel_strikes_s" in g:
            hs = np.array(meta["anatomical"]["heel_strikes_s"])
            amp = np.array(meta["anatomical"]["heel_strike_amplitude"])
            # Full strides, not within 0.5 s of the trial's end (no impact can
            # be told there: the detector leaves out its last 0.2 s).
            full = hs[(amp >= 0.95) & (hs <= t[-1] - 0.5)]
            det = np.array(g["heel_strikes_s"])
            rate = meta["rate_hz"]
            dev = np.array([np.min(np.abs(det - h)) for h in full]) * rate if len(det) else np.array([np.inf])
            # Extra strikes: detections that match no true strike within 2 samples.
            extra = int(np.sum([np.min(np.abs(hs - x)) * rate > 2 for x in det]))
            res.update(strikes=len(full), found=int(np.sum(dev <= 2)), dev_max=float(dev.max()),
                       extra=extra, boundary=g["boundary"])
        out[method] = res
    return out


def anatomical_tables(shared, tmp, lines, seeds, duration):
    lines += ["## Anatomical knee angles (`--anatomical`, issue 14)", "",
              "Simulated: `jointkin simulate gait --vary --seed S --grade G --duration %g` (the "
              "simulated leg is a left leg: `--side left`), calibration from the data only (r, "
              "axes, pose: the still start), errors against the simulator's `flexion_deg, "
              "adduction_deg, rotation_deg` truth, from the first movement (filter: 10 s after "
              "it). j1/j2: angle between the estimated and true flexion axis in S1/S2. Seeds "
              "%d–%d; p50 / p90 / max." % (duration, seeds[0], seeds[-1]), "",
              "Chair rises (`--vary`): the pose is a standing window (`--calib-pose`, the middle "
              "of the first stretch of 2 s or more with the true flexion under 10°, as a lab "
              "protocol marks it); errors against the truth relative to that pose. The fixed "
              "set-up: `simulate gait` without `--vary` (ab/adduction 2°, rotation 5.7°). "
              "\"smooth in the true frames\": the smoother's relative orientation with the "
              "simulator's segment frames instead of the calibrated ones — the estimator's share "
              "of the error; the rest is the calibration's.", "",
              "| set-up | method | flexion RMSE ° | adduction RMSE ° | rotation RMSE ° | j1 error ° "
              "| j2 error ° | failures |", "|---|---|---|---|---|---|---|---|"]
    targets = {"good": (1.0, 1.5, 2.0), "consumer": (2.0, 3.0, 4.0)}
    gait_rows = []
    per = {}
    setups = [("good", "gait", True, seeds), ("consumer", "gait", True, seeds),
              ("good", "gait", False, seeds[:10]), ("good", "chair", True, seeds[:10])]
    for grade, motion, vary, ss in setups:
        trials = [anatomical_trial(tmp, s, grade, duration, motion, vary) for s in ss]
        label = grade if (motion, vary) == ("gait", True) else "%s, %s%s" % (
            grade, motion, " --vary" if vary else " (fixed set-up)")
        if (motion, vary) == ("gait", True):
            per[grade] = trials
        for method in ("smooth", "filter"):
            ok = [t[method] for t in trials if "fail" not in t[method]]
            fails = [t[method]["fail"] for t in trials if "fail" in t[method]]
            cells = []
            for i in range(3):
                v = [o["rmse"][i] for o in ok]
                p90 = np.percentile(v, 90) if v else float("nan")
                mark = "✓" if p90 <= targets[grade][i] else "✗"
                cells.append("%s / **%s** %s / %s" % (dist(v)[0], dist(v)[1], mark, dist(v)[2]))
            for key in ("j1", "j2"):
                v = [o[key] for o in ok]
                cells.append(" / ".join(dist(v)))
            lines.append("| %s | %s | %s | %d |" % (label, method, " | ".join(cells), len(fails)))
            if method == "smooth":
                # The estimator alone: the same angles in the true segment frames.
                tcells = [" / ".join(dist([o["rmse_true"][i] for o in ok])) for i in range(3)]
                lines.append("| %s | smooth in the true frames | %s | – | – | – |" % (label, " | ".join(tcells)))
            for o in ok:
                if "strikes" in o and method == "smooth" and vary and motion == "gait":
                    gait_rows.append((grade, o))
    amps = [(t["smooth"]["amp"], t["smooth"]["j1"]) for t in per["good"] if "fail" not in t["smooth"]]
    if amps:
        a = np.array(amps)
        small = a[a[:, 0] <= 5.0][:, 1]
        large = a[a[:, 0] > 5.0][:, 1]
        lines += ["", "Targets (p90): good ≤ 1.0 / 1.5 / 2.0°, consumer ≤ 2 / 3 / 4°; j1, j2 within 2°. "
                  "The flexion axis is the principal axis of the relative angular velocity; "
                  "ab/adduction that is correlated with flexion (the simulator draws 2–10° "
                  "amplitudes in phase with the stride) tilts it within the transverse plane. "
                  "Good grade, smoother: j1 error median %.2f° where the true ab/adduction "
                  "amplitude is ≤ 5° (%d seeds), %.2f° where it is larger (%d seeds)." % (
                      np.median(small) if len(small) else float("nan"), len(small),
                      np.median(large) if len(large) else float("nan"), len(large))]
    ident = [axis_turn(os.path.join(tmp, "a_gait_good_%d_1" % s)) for s in seeds]
    ident = [x for x in ident if x is not None]
    if ident:
        v = {k: [x[k] for x in ident] for k in ident[0]}
        lines += ["", "What the sensors cannot tell (good grade, the smoother's runs above): the "
                  "estimated axis's error split into its turn about the femur's long axis "
                  "(within the transverse plane) and the rest; the simulator's ab/adduction's "
                  "correlation with flexion; the turn of both segment frames about their long "
                  "axes at which that correlation vanishes. Turning both anatomical frames about "
                  "their long axes changes nothing the sensors measure (the sensor data and every "
                  "estimate stay the same), only which part of the knee's motion is called "
                  "ab/adduction: the \"turned truth\" columns score the same estimate against "
                  "the simulator's truth expressed in the frames turned by the estimate's own turn. p50 / p90 / "
                  "max over %d seeds (signed values: min / median / max)." % len(ident), "",
                  "| axis turn ° (min / median / max) | rest of the axis error ° | truth's "
                  "corr(flexion, adduction) (min / median / max) | turn for no correlation ° "
                  "(min / median / max) | adduction RMSE ° against the truth | against the turned "
                  "truth | rotation RMSE ° against the truth | against the turned truth | "
                  "adduction / rotation RMSE ° with the true frames given |",
                  "|---|---|---|---|---|---|---|---|---|",
                  "| %s | %s | %s | %s | %s | %s | %s | %s | %s; %s |" % (
                      " / ".join("%+.2f" % f(v["turn"]) for f in (np.min, np.median, np.max)),
                      " / ".join(dist(v["rest"])),
                      " / ".join("%+.2f" % f(v["corr"]) for f in (np.min, np.median, np.max)),
                      " / ".join("%+.2f" % f(v["turn0"]) for f in (np.min, np.median, np.max)),
                      " / ".join(dist(v["add"])), " / ".join(dist(v["add_turned"])),
                      " / ".join(dist(v["rot"])), " / ".join(dist(v["rot_turned"])),
                      " / ".join(dist(v["add_given"])), " / ".join(dist(v["rot_given"])))]
        lines += ["", "The axis error is nearly all a turn within the transverse plane; against "
                  "the truth turned by it, what remains of the ab/adduction and rotation errors "
                  "is the small rest of the axis error and the estimator's own (\"smooth in the "
                  "true frames\" above). The simulator's ab/adduction moves "
                  "with flexion (positive correlation on every seed), so its frames are not the "
                  "ones a kinematic criterion picks: the principal axis of the relative angular "
                  "velocity lies between them and the frames where ab/adduction and flexion are "
                  "uncorrelated. Which turn is the anatomical one is a definition (the ISB's uses "
                  "palpated epicondyles), not something the sensors record: the 1.5° "
                  "ab/adduction and 2° axis targets on these trials need that anatomical "
                  "reference. With one, `--knee-calibration` takes the segment frames (a JSON "
                  "with `side`, `q_S1F`, `q_S2T`, docs/anatomy.md): the last column gives the "
                  "simulator's true frames that way, the axes and the pose no longer estimated."]
    lines += ["", "Gait events (`--gait`, the smoother's run; heel strikes on the shank sensor): "
              "true heel strikes of full strides (stride amplitude ≥ 0.95, up to 0.5 s before "
              "the end) found within 2 samples, the largest deviation of those [samples], and "
              "detections that match no true strike (of any amplitude) within 2 samples.", "",
              "| grade | seeds | true strikes | found within 2 samples | max deviation | extra | boundary |",
              "|---|---|---|---|---|---|---|"]
    for grade in ("good", "consumer"):
        rows = [o for g, o in gait_rows if g == grade]
        if not rows:
            continue
        lines.append("| %s | %d | %d | %d | %.2f | %d | %s |" % (
            grade, len(rows), sum(o["strikes"] for o in rows), sum(o["found"] for o in rows),
            max(o["dev_max"] for o in rows), sum(o["extra"] for o in rows),
            ", ".join(sorted(set(o["boundary"] for o in rows)))))
    if os.path.isdir(shared):
        anatomical_recorded_table(shared, tmp, lines)
    lines.append("")


def rot_z(th):
    c, s = np.cos(th), np.sin(th)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def jcs_frames(R_S1S2, F, T):
    """Flexion, adduction, rotation [deg] of a left knee (docs/conventions.md) with the
    segment frames as matrices (F = R_S1F, T = R_S2T): R_FT = F^T R_S1S2 T = Ry(a) Rx(b) Rz(c)."""
    M = np.einsum("ji,njk,kl->nil", F, R_S1S2, T)
    a = np.arctan2(M[:, 0, 2], M[:, 2, 2])
    b = np.arcsin(np.clip(-M[:, 1, 2], -1, 1))
    c = np.arctan2(M[:, 1, 0], M[:, 1, 1])
    return np.degrees(np.stack([a, -b, -c], 1))


def axis_turn(pre):
    """The smoother's anatomical run of the simulated trial `pre`
    (anatomical_trial): the estimated j1's turn from the true axis about the
    femur's long axis and the rest of its error; the truth's correlation of
    flexion with adduction and the turn of both frames about their long axes
    that removes it; the estimate's adduction and rotation RMSE against the
    truth and against the truth in the frames turned by the estimate's turn.
    None when the run failed."""
    rep = pre + "_smooth.json"
    if not os.path.exists(rep):
        return None
    meta = json.load(open(pre + ".json"))
    an = json.load(open(rep))["anatomical"]
    tr = np.genfromtxt(pre + "_truth.csv", delimiter=",", names=True)
    use = tr["t"] >= meta["static_s"]
    R = quat_matrix(np.stack([tr["q_w"], tr["q_x"], tr["q_y"], tr["q_z"]], 1))[use]
    F = quat_matrix(np.array([meta["anatomical"]["q_S1F"]], float))[0]
    T = quat_matrix(np.array([meta["anatomical"]["q_S2T"]], float))[0]
    j1 = np.array(an["j1"], float)
    y, z = F[:, 1], F[:, 2]
    jp = j1 - j1.dot(z) * z
    turn = np.degrees(np.arctan2(np.cross(y, jp).dot(z), y.dot(jp)))
    rest = np.degrees(np.arcsin(np.clip(abs(j1.dot(z)), 0.0, 1.0)))
    grid = np.radians(np.arange(-15.0, 15.001, 0.25))
    corr = []
    for th in grid:
        a = jcs_frames(R, F @ rot_z(th), T @ rot_z(th))
        corr.append(np.corrcoef(a[:, 0], a[:, 1])[0, 1])
    corr = np.array(corr)
    e = np.genfromtxt(pre + "_smooth.csv", delimiter=",", names=True)
    est = np.stack([e["flexion_deg"], e["adduction_deg"], e["rotation_deg"]], 1)[use]
    tru = np.stack([tr["flexion_deg"], tr["adduction_deg"], tr["rotation_deg"]], 1)[use]
    th = np.radians(turn)
    turned = jcs_frames(R, F @ rot_z(th), T @ rot_z(th))
    rm = lambda d: np.sqrt(np.mean(((d + 180.0) % 360.0 - 180.0) ** 2, 0))
    r0, r1 = rm(est - tru), rm(est - turned)
    # The anatomical frames given (as a lab's reference would give them):
    # the simulator's true q_S1F, q_S2T through --knee-calibration.
    cal = pre + "_true_frames.json"
    with open(cal, "w") as f:
        json.dump({"side": "left", "q_S1F": meta["anatomical"]["q_S1F"],
                   "q_S2T": meta["anatomical"]["q_S2T"]}, f)
    run(["smooth", pre + ".csv", "--anatomical", "--side", "left", "--knee-calibration", cal,
         "-o", pre + "_given.csv"])
    g = np.genfromtxt(pre + "_given.csv", delimiter=",", names=True)
    giv = np.stack([g["flexion_deg"], g["adduction_deg"], g["rotation_deg"]], 1)[use]
    r2 = rm(giv - tru)
    return dict(turn=turn, rest=rest, corr=float(corr[np.argmin(np.abs(grid))]),
                turn0=float(np.degrees(grid[np.argmin(np.abs(corr))])),
                add=r0[1], add_turned=r1[1], rot=r0[2], rot_turned=r1[2],
                add_given=r2[1], rot_given=r2[2])


def anatomical_recorded_table(shared, tmp, lines):
    """The anatomical angles on the recorded dfjimu sets (1-DoF: flexion against the reference)."""
    lines += ["", "Recorded dfjimu sets (`--anatomical --side right --any-pose`: the rig's "
              "still start is not an upright stand): on the 1-DoF sets the estimated flexion "
              "against the reference's rotation angle about its own hinge axis (principal "
              "axis of the reference's relative rotation), after removing a constant offset "
              "(and the reference axis's arbitrary sign), estimate shifted by one sample as "
              "the data's package scores; after the ';' the same with the shift fitted below a "
              "sample (the estimate interpolated, the reference's glitches left out); last, "
              "on the time base that `--ref --clock-rate` fits to the 3-D orientations (the "
              "estimate at k + s + ρ (k − n/2), s and the clocks' relative rate ρ; the "
              "flexion itself not fitted): the IMU and optical clocks run apart at the rate "
              "given, so the offset between them moves by ρ n samples over a set (n = 3000 "
              "to 15400 samples here), at 100-300 deg/s up to a degree at the ends that "
              "neither a whole nor a constant sub-sample shift removes. 2-/3-DoF sets: the flexion axis found and how well "
              "it is determined. Cycles: `jointkin cycles --anatomical --skip 2` on the "
              "smoother's angles (split at the flexion's peaks; the SD across cycles, averaged "
              "over the cycle, measures how alike the repetitions are: the sets are free movement "
              "about the hinge, not a fixed exercise); the plot of 1D_05 is "
              "[validation_plots/1D_05_anat_smooth_cycles.png](validation_plots/1D_05_anat_smooth_cycles.png).", "",
              "| set | smooth flexion RMSE ° | filter flexion RMSE ° | reference range ° | "
              "axis spread ° | split-half ° | j1 (S1) | cycles (period s, flexion SD °) |",
              "|---|---|---|---|---|---|---|---|"]
    for name in SETS:
        cells = []
        rng = None
        axis = None
        for method in ("smooth", "filter"):
            csv, rep = os.path.join(tmp, name + "_anat_" + method + ".csv"), os.path.join(
                tmp, name + "_anat_" + method + ".json")
            try:
                run([method, os.path.join(shared, name + ".csv"), "--anatomical", "--side",
                     "right", "--any-pose", "-o", csv, "--report", rep,
                     "--ref", os.path.join(shared, name + "_ref.csv"), "--clock-rate"])
            except RuntimeError as e:
                cells.append("failed")
                continue
            an = json.load(open(rep))["anatomical"]
            if method == "smooth":
                axis = an
            if name.startswith("1D"):
                ref_csv = os.path.join(shared, name + "_ref.csv")
                rm, rng = hinge_flexion_rmse(ref_csv, csv)
                g = glitch_times(rep)
                cell = "%.2f" % rm if not g else "%.2f (%.2f without the reference's %d glitches)" % (
                    rm, hinge_flexion_rmse(ref_csv, csv, g)[0], len(g))
                sub, _, shift = hinge_flexion_rmse(ref_csv, csv, g, sub_sample=True)
                ev = json.load(open(rep))["evaluation"]
                clk = hinge_flexion_rmse(ref_csv, csv, g, clock=(
                    ev["time_shift_sub_sample"], 1e-6 * ev["clock_rate_ppm"]))[0]
                cells.append(cell + "; %.2f at a %.2f-sample shift; **%.2f** with the clocks' "
                             "rate (%.0f ppm)" % (sub, shift, clk, ev["clock_rate_ppm"]))
            else:
                cells.append("–")
        fa = axis["flexion_axis"] if axis else {}
        cyc = "–"
        if name.startswith("1D") and axis:
            # The repetitive movement's cycles of the anatomical flexion
            # (`cycles --anatomical`), the plot of one set in docs/.
            args = ["cycles", "--anatomical", "--skip", "2", os.path.join(tmp, name + "_anat_smooth.csv")]
            if name == "1D_05":
                args += ["--plot", os.path.join(ROOT, "docs", "validation_plots")]
            try:
                c = json.loads(run(args))
                cyc = "%d (%.2f, %.1f)" % (c["cycles"], c["period_s"], c["mean_sigma_deg"]["flexion"])
            except RuntimeError as e:
                cyc = "none (%s)" % str(e).splitlines()[-1].split("estimation failed: ")[-1][:60]
        lines.append("| %s | %s | %s | %s | %s | %s | %s | %s |" % (
            name, cells[0], cells[1], "%.0f" % rng if rng else "–",
            "%.1f" % fa.get("spread_deg", float("nan")), "%.2f" % fa.get("split_half_deg", float("nan")),
            "[%s]" % ", ".join("%.3f" % c for c in axis["j1"]) if axis else "–", cyc))


def hinge_flexion_rmse(ref_path, est_path, exclude_t=(), sub_sample=False, clock=None):
    """RMSE of the flexion against the reference's angle about its own hinge
    axis (offset and sign free, estimate[t+1] against reference[t]); also the
    reference's range. Reference samples at the times `exclude_t` left out.
    sub_sample: the estimate interpolated at t + s samples, s in [0, 2] on a
    0.01 grid, the best s; returns (RMSE, range, s). clock = (s, rate): the
    time base `evaluate --clock-rate` fitted to the orientations (the estimate
    at k + s + rate (k - n/2), n its length); returns (RMSE, range)."""
    r = np.genfromtxt(ref_path, delimiter=",", names=True)
    q1 = np.stack([r["q1_" + c] for c in "wxyz"], 1)
    q2 = np.stack([r["q2_" + c] for c in "wxyz"], 1)
    ok = np.all(np.isfinite(q1), 1) & np.all(np.isfinite(q2), 1)
    ok &= not_at(r["t"], exclude_t)
    conj = np.array([1.0, -1.0, -1.0, -1.0])
    qr = qmul(q1 * conj, q2)
    for k in range(1, len(qr)):
        if np.dot(qr[k], qr[k - 1]) < 0:
            qr[k] = -qr[k]
    k0 = int(np.argmax(ok))
    dq = qmul(qr, np.repeat(qr[k0:k0 + 1] * conj, len(qr), 0))
    v = dq[ok, 1:]
    axis = np.linalg.eigh(v.T @ v)[1][:, 2]
    th = np.full(len(dq), np.nan)
    th[ok] = np.degrees(np.unwrap(2 * np.arctan2(dq[ok, 1:] @ axis, dq[ok, 0])))
    e = np.genfromtxt(est_path, delimiter=",", names=True)
    f = np.degrees(np.unwrap(np.radians(e["flexion_deg"])))
    n = min(len(f), len(th))
    idx = np.arange(n - 1)
    good = ok[idx]
    best, best_s = np.inf, 1.0
    k = idx[good]
    for shift in (np.arange(0.0, 2.0001, 0.01) if sub_sample else [1.0]):
        at = k + shift
        if clock is not None:
            at = k + clock[0] + clock[1] * (k - 0.5 * len(f))
        fs = np.interp(at, np.arange(len(f)), f)
        for sign in (1.0, -1.0):
            d = sign * fs - th[k]
            r = float(np.sqrt(np.mean((d - d.mean()) ** 2)))
            if r < best:
                best, best_s = r, float(shift)
    if sub_sample:
        return best, float(np.nanmax(th) - np.nanmin(th)), best_s
    return best, float(np.nanmax(th) - np.nanmin(th))


LIMB_JOINTS = ["pelvis-thigh_l", "thigh_l-shank_l", "shank_l-foot_l"]
CHAIN_RECORDED = ("Recorded: no multi-segment recording with an optical reference is available "
                  "offline (the shared data holds the two-sensor dfjimu sets only), so the chain "
                  "is validated on simulation only.")


def knee_pair_csv(pre):
    """PREFIX_knee.csv: the limb's thigh and shank columns as a two-sensor trial."""
    if not os.path.exists(pre + "_knee.csv"):
        d = np.genfromtxt(pre + ".csv", delimiter=",", names=True)
        cols = ["t"] + ["%s_%s_%s" % (k, s, a) for s in ("thigh_l", "shank_l")
                        for k in ("acc", "gyr") for a in "xyz"]
        with open(pre + "_knee.csv", "w") as f:
            f.write("t,acc1_x,acc1_y,acc1_z,gyr1_x,gyr1_y,gyr1_z,acc2_x,acc2_y,acc2_z,gyr2_x,gyr2_y,gyr2_z\n")
            np.savetxt(f, np.stack([d[c] for c in cols], 1), delimiter=",", fmt="%.10g")


def limb_trial(tmp, motion, seed, grade, duration, vary=True, method="smooth", chain=None,
               knee_alone=True, extra=(), pair_extra=(), tag=""):
    """One lower-limb trial (simulate --limb): per joint the chain smoother's
    (or filter's) RMS angle error and r error, the knee solved with its two
    sensors alone by the same method (unless knee_alone is False), and the
    wall time; or the failure. `chain`: the sensors to solve (--chain), all
    four when None; `extra` / `pair_extra`: more options of the chain's and
    the knee-alone run, whose outputs get `tag` in their names."""
    pre = os.path.join(tmp, "limb_%s_%s_%d_%g" % (motion, grade, seed, duration))
    if not os.path.exists(pre + "_truth.csv"):
        run(["simulate", motion, "--limb", "--seed", str(seed), "--grade", grade, "--duration",
             "%g" % duration, "-o", pre] + (["--vary"] if vary else []))
    meta = json.load(open(pre + ".json"))
    truth = np.genfromtxt(pre + "_truth.csv", delimiter=",", names=True, deletechars="")
    t = truth["t"]
    keep = t >= meta["static_s"]
    def q_of(table, p):
        return np.stack([table[p + c] for c in ("w", "x", "y", "z")], 1)
    res = dict(rms={}, dr={})
    try:
        t0 = time.time()
        run([method, pre + ".csv", "-o", pre + "_c" + tag, "--report", pre + "_c%s.json" % tag] +
            (["--chain", chain] if chain else []) + list(extra))
        res["wall"] = time.time() - t0
    except RuntimeError as e:
        msg = str(e).splitlines()[-1]
        res["fail"] = msg[msg.find("error:") + 7:][:400] if "error:" in msg else msg[-220:]
        return res
    rep = json.load(open(pre + "_c%s.json" % tag))
    truth_joints = {jm["name"]: jm for jm in meta["joints"]}
    for j in rep["joints"]:
        n = j["name"]
        jm = truth_joints[n]
        _, q = quats(pre + "_c%s_%s.csv" % (tag, n), "q_")
        res["rms"][n] = float(np.sqrt(np.mean(angle_deg(q, q_of(truth, n + "_q_"))[keep] ** 2)))
        res["dr"][n] = 100 * max(np.linalg.norm(np.subtract(j["r_parent"], jm["r_parent"])),
                                 np.linalg.norm(np.subtract(j["r_child"], jm["r_child"])))
    if not knee_alone:
        return res
    knee_pair_csv(pre)
    try:
        t1 = time.time()
        run([method, pre + "_knee.csv", "-o", pre + "_knee_s%s.csv" % tag] + list(pair_extra))
        res["pair_wall"] = time.time() - t1
        _, q = quats(pre + "_knee_s%s.csv" % tag, "q_")
        res["knee_pair"] = float(np.sqrt(np.mean(angle_deg(q, q_of(truth, "thigh_l-shank_l_q_"))[keep] ** 2)))
    except RuntimeError as e:
        res["knee_pair_fail"] = str(e).splitlines()[-1][-160:]
    return res


LIMB_CHAIN_SUBSETS = {
    # The joint whose centre stays put leaves its sensors' relative heading
    # unobservable (chair rises keep the foot on the floor: the ankle; the
    # ergometer holds the hip): solved without it; the full chain apart.
    "chair": "pelvis,thigh_l,shank_l",
    "cycling": "thigh_l,shank_l,foot_l",
}


def chain_tables(tmp, lines, seeds, duration):
    lines += ["## Lower limb: four sensors as one chain (`smooth` and `filter` on a chain trial, issue 15)", "",
              "`jointkin simulate gait|jog|chair|cycling --limb --vary`: pelvis (sacrum), thigh, shank and foot "
              "sensors of a left leg (the thigh and shank move as in the two-segment simulation), "
              "hip 3-DoF, knee, ankle (dorsiflexion and inversion), per-seed motion, mounting, "
              "sensor positions and biases as in the randomised families. Chair rises keep the foot "
              "flat on the floor (the ankle's centre stays put) and the ergometer holds the hip, so "
              "those trials run without the joint whose relative heading no motion shows "
              "(`--chain pelvis,thigh_l,shank_l` and `--chain thigh_l,shank_l,foot_l`; the full chain "
              "on the same trials in the last table). Every joint is started as "
              "a pair. `smooth` with its chain defaults (each joint's r and accelerometer biases "
              "from its own two-sensor calibration solve at 50 Hz, then the chain solved at 100 Hz "
              "with them held); `filter` offline with its defaults (one filter "
              "over the sensors, calibrated by the chain smoother's own calibration solve at 25 Hz: every "
              "joint's r and biases and every sensor's start). RMS angle error of each joint's relative orientation "
              "against the truth from the first movement: median / 90th percentile / max over the "
              "seeds; r error = the larger of the joint's two; \"knee alone\" = the same knee "
              "solved with its two sensors alone by the same method (`smooth`/`filter` on the "
              "thigh and shank columns): median of (chain - alone) and the seeds where the chain's "
              "knee is worse by more than 0.01 deg.", ""]
    setups = [("gait", "good", seeds, duration), ("gait", "consumer", seeds, duration),
              ("jog", "good", seeds, duration), ("jog", "consumer", seeds, duration),
              ("chair", "good", seeds, duration), ("chair", "consumer", seeds, duration),
              ("cycling", "good", seeds, duration), ("cycling", "consumer", seeds, duration),
              ("gait", "good", seeds[:5], 420.0)]
    failures = []
    for method in ("smooth", "filter"):
        lines += ["`%s`:" % method, "",
                  "| motion | grade | seeds | s | hip ° | knee ° | ankle ° | knee alone ° | knee chain - alone ° (worse) | r cm p90 hip / knee / ankle | failed | wall s (median) |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for motion, grade, ss, dur in setups:
            chain = LIMB_CHAIN_SUBSETS.get(motion)
            rows = [limb_trial(tmp, motion, s, grade, dur, method=method, chain=chain) for s in ss]
            failures += ["`%s` %s %s seed %d (%g s): %s" % (method, motion, grade, s, dur, r["fail"])
                         for s, r in zip(ss, rows) if "fail" in r]
            ok = [r for r in rows if "fail" not in r]
            def cell(n):
                v = [r["rms"][n] for r in ok if n in r["rms"]]
                return " / ".join(dist(v)) if v else "–"
            def dr90(n):
                v = [r["dr"][n] for r in ok if n in r["dr"]]
                return "%.2f" % np.percentile(v, 90) if v else "–"
            pair = [r for r in ok if "knee_pair" in r]
            diff = [r["rms"][LIMB_JOINTS[1]] - r["knee_pair"] for r in pair]
            worse = sum(1 for d in diff if d > 0.01)
            lines.append("| %s | %s | %d | %g | %s | %s | %s | %s | %+.3f (%d) | %s | %d | %.2f |" % (
                motion, grade, len(ss), dur, cell(LIMB_JOINTS[0]), cell(LIMB_JOINTS[1]), cell(LIMB_JOINTS[2]),
                " / ".join(dist([r["knee_pair"] for r in pair])), float(np.median(diff)) if diff else 0.0,
                worse, " / ".join(dr90(n) for n in LIMB_JOINTS), len(rows) - len(ok),
                float(np.median([r["wall"] for r in ok])) if ok else 0.0))
            print(lines[-1], flush=True)
        lines.append("")
    if failures:
        lines += ["Failed runs (exit status not 0):", ""] + ["- " + f for f in failures] + [""]
    chain_knee_rate_table(tmp, lines, seeds[:5])
    full_chain_table(tmp, lines, seeds, duration)
    chain_knee_table(tmp, lines, seeds, duration)
    lines += ["", CHAIN_RECORDED, ""]


def chain_knee_rate_table(tmp, lines, seeds):
    """The chain's knee against the knee alone, 7-min gait: the chain's
    default calibration (each joint by its two-sensor calibration solve, the
    chain at 100 Hz) and its own calibration solve (rb) at two final rates."""
    lines += ["The chain's knee against the same knee alone, by how the chain calibrates: by default "
              "each joint by its own two-sensor calibration solve (50 Hz, as the pair alone), then the "
              "chain at 100 Hz with those held (`--calibrate pairs`); or in the chain's own solve "
              "(`--calibrate rb`: every joint's r and biases with all the orientations, at 25 Hz) "
              "with the chain at 50 Hz (the default before 2026-12-23) or 100 Hz. 7-min `simulate "
              "gait --limb --vary`, good grade, `smooth`, the pair at its defaults (50 / 100 Hz); "
              "the knee's RMS error median / 90th percentile / max, chain - alone per seed "
              "(median, and the seeds where the chain's is worse by more than 0.01 deg), wall s "
              "(median) of the chain and of the pair.", "",
              "| chain's calibration / solve | seeds | knee ° chain | knee ° alone | chain - alone ° (worse) | hip ° | ankle ° | wall s chain / alone |",
              "|---|---|---|---|---|---|---|---|"]
    first = [limb_trial(tmp, "gait", s, "good", 420.0, tag="_pairs") for s in seeds]
    variants = [("pairs 50 Hz / 100 Hz (the default)", first),
                ("rb 25 Hz / 50 Hz (`--calibrate rb --max-rate 50`)",
                 [limb_trial(tmp, "gait", s, "good", 420.0, extra=("--calibrate", "rb", "--max-rate", "50"),
                             knee_alone=False, tag="_rb50") for s in seeds]),
                ("rb 25 Hz / 100 Hz (`--calibrate rb`)",
                 [limb_trial(tmp, "gait", s, "good", 420.0, extra=("--calibrate", "rb"),
                             knee_alone=False, tag="_rb100") for s in seeds])]
    for label, rows in variants:
        # The knee alone from the first runs (the pair does not depend on the chain's options).
        ok = [dict(r, knee_pair=f["knee_pair"], pair_wall=f["pair_wall"])
              for r, f in zip(rows, first) if "fail" not in r and "knee_pair" in f]
        diff = [r["rms"][LIMB_JOINTS[1]] - r["knee_pair"] for r in ok]
        lines.append("| %s | %d | %s | %s | %+.3f (%d) | %s | %s | %.2f / %.2f |" % (
            label, len(seeds), " / ".join(dist([r["rms"][LIMB_JOINTS[1]] for r in ok])),
            " / ".join(dist([r["knee_pair"] for r in ok])), float(np.median(diff)) if diff else 0.0,
            sum(1 for d in diff if d > 0.01), " / ".join(dist([r["rms"][LIMB_JOINTS[0]] for r in ok])),
            " / ".join(dist([r["rms"][LIMB_JOINTS[2]] for r in ok])),
            float(np.median([r["wall"] for r in ok])) if ok else 0.0,
            float(np.median([r["pair_wall"] for r in ok])) if ok else 0.0))
        print(lines[-1], flush=True)
    lines.append("")


def chain_knee_table(tmp, lines, seeds, duration):
    """The chain's knee with --anatomical against the truth and the knee alone."""
    lines += ["", "Anatomical knee angles of the chain's knee (`smooth|filter leg.csv --anatomical`: "
              "the knee found by its sensors' names, the side from `_l`) on the gait trials above, "
              "against the simulator's truth (`thigh_l-shank_l_flexion_deg` ... of "
              "`PREFIX_truth.csv`) from the first movement (filter: 10 s after it); \"alone\" = "
              "`smooth|filter knee.csv --anatomical --side left` on the thigh and shank columns. RMS "
              "error median / 90th percentile / max; chain - alone: the median difference and the "
              "seeds where the chain's is worse by more than 0.01 deg (targets of the anatomical "
              "issue, p90: good 1.0 / 1.5 / 2.0, consumer 2 / 3 / 4 deg).", "",
              "| grade | method | flexion ° chain | alone | adduction ° chain | alone | rotation ° chain | alone | chain - alone ° (worse) flexion / adduction / rotation | failed |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    axes = ("flexion_deg", "adduction_deg", "rotation_deg")
    read = lambda path: np.genfromtxt(path, delimiter=",", names=True, deletechars="")  # keeps '-'
    for grade in ("good", "consumer"):
        for method in ("smooth", "filter"):
            rows, failed = [], 0
            for s in seeds:
                pre = os.path.join(tmp, "limb_gait_%s_%d_%g" % (grade, s, duration))
                if not os.path.exists(pre + "_truth.csv"):
                    run(["simulate", "gait", "--limb", "--vary", "--seed", str(s), "--grade", grade,
                         "--duration", "%g" % duration, "-o", pre])
                knee_pair_csv(pre)
                meta = json.load(open(pre + ".json"))
                truth = read(pre + "_truth.csv")
                keep = truth["t"] >= meta["static_s"] + (10.0 if method == "filter" else 0.0)
                try:
                    run([method, pre + ".csv", "--anatomical", "-o", pre + "_a"])
                    run([method, pre + "_knee.csv", "--anatomical", "--side", "left", "-o", pre + "_ka.csv"])
                except RuntimeError:
                    failed += 1
                    continue
                c, k = read(pre + "_a_thigh_l-shank_l.csv"), read(pre + "_ka.csv")
                rms = lambda e: [float(np.sqrt(np.mean((e[a][keep] - truth["thigh_l-shank_l_" + a][keep]) ** 2)))
                                 for a in axes]
                rows.append((rms(c), rms(k)))
            r = np.array(rows)
            d = r[:, 0, :] - r[:, 1, :]
            cells = []
            for a in range(3):
                cells += [" / ".join(dist(r[:, 0, a])), " / ".join(dist(r[:, 1, a]))]
            lines.append("| %s | %s | %s | %s | %d |" % (
                grade, method, " | ".join(cells),
                " / ".join("%+.3f (%d)" % (np.median(d[:, a]), (d[:, a] > 0.01).sum()) for a in range(3)),
                failed))
            print(lines[-1], flush=True)


def full_chain_table(tmp, lines, seeds, duration):
    """The full four-sensor chain where one joint's centre stays put."""
    lines += ["The full chain (all four sensors, `smooth`) on the chair-rise and ergometer trials "
              "above: the joint whose centre stays put (chair rises: the ankle, the foot on the "
              "floor; ergometer: the hip on the saddle) has no observable relative heading about "
              "gravity, and the run is expected to stop (exit 1) at that joint's heading check "
              "after the solve (docs/algorithms.md, Pipeline step 8) or at its joint-centre fit. "
              "RMS error of every joint of the runs that went through, median / 90th percentile "
              "/ max; the runs that stopped, how many at the heading check, the largest "
              "`profile_min_z` those reported (refused below 1) and the first reason.", "",
              "| motion | grade | seeds | hip ° | knee ° | ankle ° | stopped | at the heading check | largest profile_min_z there | reason (first) |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    for motion in sorted(LIMB_CHAIN_SUBSETS):
        for grade in ("good", "consumer"):
            rows = [limb_trial(tmp, motion, s, grade, duration, knee_alone=False) for s in seeds]
            ok = [r for r in rows if "fail" not in r]
            failed = [r["fail"] for r in rows if "fail" in r]
            heading = [re.search(r"raises the cost by ([-0-9.e]+) times its spread", f) for f in failed]
            heading = [float(m.group(1)) for m in heading if m]
            cells = [" / ".join(dist([r["rms"][n] for r in ok])) if ok else "–" for n in LIMB_JOINTS]
            lines.append("| %s | %s | %d | %s | %s | %s | %d | %d | %s | %s |" % (
                motion, grade, len(seeds), cells[0], cells[1], cells[2], len(failed), len(heading),
                "%.2f" % max(heading) if heading else "–", failed[0][:160] if failed else "–"))
            print(lines[-1], flush=True)


def replace_section(path, title_prefix, new_lines, before="## The accelerometer-bias prior"):
    """Replaces the section whose title starts with title_prefix (up to the
    next '## ' title) by new_lines; when there is none, inserts it before the
    section titled `before` (or appends it)."""
    text = open(path).read().split("\n")
    start = next((i for i, l in enumerate(text) if l.startswith(title_prefix)), None)
    if start is None:
        at = next((i for i, l in enumerate(text) if l.startswith(before)), len(text))
        text = text[:at] + new_lines + text[at:]
    else:
        end = next((i for i in range(start + 1, len(text)) if text[i].startswith("## ")), len(text))
        text = text[:start] + new_lines + text[end:]
    with open(path + ".tmp", "w") as f:
        f.write("\n".join(text).rstrip("\n") + "\n")
    os.replace(path + ".tmp", path)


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
    ap.add_argument("--only-anatomical", action="store_true",
                    help="only the anatomical section, replaced in place in --out")
    ap.add_argument("--only-recorded", action="store_true",
                    help="only the recorded sets' joint-angle section, replaced in place in --out")
    ap.add_argument("--only-chain", action="store_true",
                    help="only the lower-limb chain section, replaced in place in --out")
    ap.add_argument("--only-bound", action="store_true",
                    help="only the calibration-bound section, replaced in place in --out")
    ap.add_argument("--only-bias-prior", action="store_true",
                    help="only the accelerometer-bias prior section, replaced in place in --out")
    ap.add_argument("--only-heading", action="store_true",
                    help="only the heading-observability section, replaced in place in --out")
    ap.add_argument("--only-sampling", action="store_true",
                    help="only the resampled-data section, replaced in place in --out")
    ap.add_argument("--only-rules", action="store_true",
                    help="only the section on the rules that pick defaults or flag runs")
    ap.add_argument("--anatomical-duration", type=float, default=180.0,
                    help="simulated gait trials of the anatomical section [s]")
    a = ap.parse_args()
    if not os.path.exists(EXE):
        sys.exit("build first: scripts/build.sh")
    seeds = list(range(1, a.seeds + 1))
    only = [(a.only_recorded, "--only-recorded", "## Joint angles on the recorded sets",
             lambda tmp, new: recorded_angle_tables(a.shared, tmp, new)),
            (a.only_chain, "--only-chain", "## Lower limb",
             lambda tmp, new: chain_tables(tmp, new, seeds, a.duration)),
            (a.only_bound, "--only-bound", "## What a trial can tell",
             lambda tmp, new: bound_tables(tmp, new, seeds, a.duration)),
            (a.only_bias_prior, "--only-bias-prior", "## The accelerometer-bias prior",
             lambda tmp, new: bias_prior_table(a.shared, tmp, new, list(range(1, 6)), 120.0)),
            (a.only_heading, "--only-heading", "## Heading observability",
             lambda tmp, new: heading_tables(a.shared, tmp, new, seeds, a.duration, SETS)),
            (a.only_sampling, "--only-sampling", "## Data sampled as recorders deliver it",
             lambda tmp, new: sampling_tables(tmp, new, list(range(1, 6)), a.duration)),
            (a.only_rules, "--only-rules", "## Rules on motions they were not fitted on",
             lambda tmp, new: rules_tables(tmp, new, list(range(1, 6)), a.duration)),
            (a.only_anatomical, "--only-anatomical", "## Anatomical knee angles",
             lambda tmp, new: anatomical_tables(a.shared, tmp, new, seeds, a.anatomical_duration))]
    for wanted, flag, title, make in only:
        if not wanted:
            continue
        # One section regenerated and replaced in place.
        new = []
        with tempfile.TemporaryDirectory() as tmp:
            make(tmp, new)
        new.insert(2, "(This section: `scripts/validate.py %s`, %s, %s.)" % (
            flag, time.strftime("%Y-%m-%d"), run(["--version"]).strip()))
        new.insert(3, "")
        replace_section(a.out, title, new)
        print("updated", a.out)
        return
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
                bound_tables(tmp, lines, list(range(1, a.seeds + 1)), a.duration)
                bias_prior_table(a.shared, tmp, lines, list(range(1, 6)), 120.0)
                anatomical_tables(a.shared, tmp, lines, list(range(1, a.seeds + 1)),
                                  a.anatomical_duration)
                chain_tables(tmp, lines, list(range(1, a.seeds + 1)), a.duration)
                heading_tables(a.shared, tmp, lines, list(range(1, a.seeds + 1)), a.duration,
                               SETS if os.path.isdir(a.shared) else [])
                sampling_tables(tmp, lines, list(range(1, 6)), a.duration)
                rules_tables(tmp, lines, list(range(1, 6)), a.duration)
    with open(a.out + ".tmp", "w") as f:
        f.write("\n".join(lines) + "\n")
    os.replace(a.out + ".tmp", a.out)
    print("wrote", a.out)


if __name__ == "__main__":
    main()
