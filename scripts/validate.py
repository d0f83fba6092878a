#!/usr/bin/python3
"""Produces docs/validation.md: jointkin against ground truth.

  scripts/validate.py [--shared ../shared/data/dfjimu] [--out docs/validation.md] [--quick]

Recorded sets (dfjimu, with an optical reference and measured r) and
simulated set-ups (jointkin simulate, with exact truth). Every number in the
output is measured by this run with the binary in build/.
"""
import argparse, json, os, subprocess, sys, tempfile, time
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


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--shared", default=os.path.join(ROOT, "..", "shared", "data", "dfjimu"))
    ap.add_argument("--out", default=os.path.join(ROOT, "docs", "validation.md"))
    ap.add_argument("--quick", action="store_true", help="one simulated set-up only")
    a = ap.parse_args()
    if not os.path.exists(EXE):
        sys.exit("build first: scripts/build.sh")
    lines = ["# Validation", "",
             "Produced by `scripts/validate.py` (%s, %s). Regenerate after any change "
             "to the estimators." % (time.strftime("%Y-%m-%d"), run(["--version"]).strip()), ""]
    with tempfile.TemporaryDirectory() as tmp:
        if os.path.isdir(a.shared):
            joint_center_tables(a.shared, tmp, lines)
            recorded_angle_tables(a.shared, tmp, lines)
        else:
            lines += ["(recorded data not found at %s: skipped)" % a.shared, ""]
        simulated_angle_tables(tmp, lines, a.quick)
    with open(a.out + ".tmp", "w") as f:
        f.write("\n".join(lines) + "\n")
    os.replace(a.out + ".tmp", a.out)
    print("wrote", a.out)


if __name__ == "__main__":
    main()
