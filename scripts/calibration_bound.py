#!/usr/bin/python3
"""What a trial can tell at best: a lower bound on the calibration's errors.

  scripts/calibration_bound.py [--seeds 20] [--duration 180] [--motions chair,cycling,gait]
                               [--grades good,consumer] [--draws 200]

For the randomised set-ups of `jointkin simulate MOTION --vary` (the trials of
validate.py's "Randomised families"), the Bayesian Cramér-Rao (Van Trees)
bound on the errors of the joint-centre vectors r1, r2, the accelerometer
biases b1, b2 and a constant relative tilt gamma between the two sensors'
orientations, from the link of the two sensors' joint-centre specific force
(Weygers et al. 2020, eq. 4):

  y(t) = R1 (f1 - b1 + K1 r1) - (I + [gamma x]) R2 (f2 - b2 + K2 r2),
  K = [dw/dt x] + [w x]^2.

The bound is computed for a problem easier than the one any estimator faces:
the orientations are known up to that one constant relative rotation, the
gyros are noise-free (K exact), and only the accelerometers' white noise
(each sensor's, per sample at the trial's rate) is left. Whatever the real
problem adds (gyro noise in K and in the orientations, gyro biases) can only
raise the bound, so an estimate more accurate than it, averaged over the
set-ups, does not exist.

Priors: the biases as the simulator draws them (uniform per axis up to the
grade's maximum: std max/sqrt 3), r with std 0.3 m per axis (|r| 5-30 cm).

The inputs are `simulate --vary` with the seed's own set-up and the noise
switched off (`--acc-noise 0 --gyr-noise 0 --gyr-bias-rw 0`: the same motion,
mounting, r and biases), so that the true specific forces, rates and
orientations are known; the grade's accelerometer noise enters the bound.

Per trial the report gives the bound's RMS of |gamma| (the angle offset of
the relative orientation, degrees), of b and of r with validate.py's
definitions (the larger of the two sensors'; "across the axis" without the
hinge's unobservable combination); over the seeds median and 90th percentile,
and the 90th percentile of an efficient estimator's errors (drawn from the
bound's normal distribution, `--draws` per trial).
"""
import argparse, json, os, sys, tempfile
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import validate  # noqa: E402  (run, quats, quat_matrix, perp, larger_of_two, axis_combination)

GRADE_BIAS_MAX = {"good": 0.05, "consumer": 0.3}   # simulate --vary: m/s^2 per axis
R_PRIOR_STD = 0.3                                  # m per axis


def skew(v):
    z = np.zeros(len(v))
    return np.stack([np.stack([z, -v[:, 2], v[:, 1]], -1), np.stack([v[:, 2], z, -v[:, 0]], -1),
                     np.stack([-v[:, 1], v[:, 0], z], -1)], -2)


def trial(tmp, motion, seed, grade, duration):
    """The noise-free twin of `simulate MOTION --vary --seed SEED --grade GRADE`
    and the grade's accelerometer noise."""
    pre = os.path.join(tmp, "%s_%s_%d" % (motion, grade, seed))
    if not os.path.exists(pre + ".json"):
        validate.run(["simulate", motion, "--vary", "--seed", str(seed), "--grade", grade,
                      "--duration", "%g" % duration, "--acc-noise", "0", "--gyr-noise", "0",
                      "--gyr-bias-rw", "0", "-o", pre])
    # the grade's accelerometer noise (SensorGrade::named; the twin's own is 0)
    sigma_a = {"good": 0.03, "consumer": 0.08}[grade]
    return pre, sigma_a


def load(pre):
    """The true signals of a noise-free simulation PREFIX: per sensor the
    specific force f and rate w without the biases, dw/dt (second-order
    differences), the orientation R_BS (n x 3 x 3) and r; the metadata."""
    m = json.load(open(pre + ".json"))
    d = np.loadtxt(pre + ".csv", delimiter=",", skiprows=1)
    ref = np.loadtxt(pre + "_ref.csv", delimiter=",", skiprows=1)
    out = {"meta": m, "sensors": []}
    for i, (acc, gyr, q) in enumerate(((slice(1, 4), slice(4, 7), slice(1, 5)),
                                       (slice(7, 10), slice(10, 13), slice(5, 9)))):
        w = d[:, gyr] - m["gyr_bias%d_start" % (i + 1)]
        out["sensors"].append(dict(
            f=d[:, acc] - m["acc_bias%d" % (i + 1)], w=w,
            dw=np.gradient(w, 1.0 / m["rate_hz"], axis=0, edge_order=2),
            # the sensor's orientation from its reference body's: R_BS = R_BR R_SR^T
            R=validate.quat_matrix(ref[:, q]) @ validate.quat_matrix(
                np.atleast_2d(m["q_S%dR%d" % (i + 1, i + 1)]))[0].T,
            r=np.array(m["r%d" % (i + 1)])))
    return out


def rotvec(g):
    """The rotation matrix of the rotation vector g (Rodrigues)."""
    a = np.linalg.norm(g)
    k = skew(np.atleast_2d(g / a if a > 0 else g))[0]
    return np.eye(3) + np.sin(a) * k + (1 - np.cos(a)) * k @ k


def residual(data, theta=np.zeros(15)):
    """The link y(t) (n x 3) with theta = [gamma, db1, db2, dr1, dr2] added to
    the truth: R1 (f1 - b1 + K1 r1) - exp([gamma x]) R2 (f2 - b2 + K2 r2)."""
    F = []
    for i, s in enumerate(data["sensors"]):
        K = skew(s["dw"]) + skew(s["w"]) @ skew(s["w"])
        x = s["f"] - theta[3 + 3 * i:6 + 3 * i] + K @ (s["r"] + theta[9 + 3 * i:12 + 3 * i])
        F.append(np.einsum("nij,nj->ni", s["R"], x))
    return F[0] - F[1] @ rotvec(theta[0:3]).T


def jacobian(data):
    """d y / d theta at the truth (n x 3 x 15)."""
    n = len(data["sensors"][0]["f"])
    A = np.zeros((n, 3, 15))
    for i, s in enumerate(data["sensors"]):
        K = skew(s["dw"]) + skew(s["w"]) @ skew(s["w"])
        sign = 1.0 if i == 0 else -1.0
        A[:, :, 3 + 3 * i:6 + 3 * i] = -sign * s["R"]           # d y / d b_i
        A[:, :, 9 + 3 * i:12 + 3 * i] = sign * s["R"] @ K       # d y / d r_i
        if i == 1:                                              # d y / d gamma = [F2 x]
            A[:, :, 0:3] = skew(np.einsum("nij,nj->ni", s["R"], s["f"] + K @ s["r"]))
    return A


def bound(data, sigma_a, bias_max, r_prior=R_PRIOR_STD):
    """The bound's covariance of theta (15 x 15): the link's information with
    white accelerometer noise (2 sigma_a^2 I per sample) and the priors."""
    A = jacobian(data)
    info = np.einsum("nki,nkj->ij", A, A) / (2 * sigma_a ** 2)
    prior = np.r_[np.zeros(3), np.full(6, 3 / bias_max ** 2), np.full(6, 1 / R_PRIOR_STD ** 2)]
    return np.linalg.inv(info + np.diag(prior))


def metrics(e, u):
    """validate.py's errors of a 15-vector (rows of e): |gamma| in degrees,
    b and r as the larger of the two sensors' (m/s^2, cm), and both across
    the hinge's unobservable combination u (the 6-vector (j1; j2))."""
    out = {"tilt": np.degrees(np.linalg.norm(e[:, 0:3], axis=1))}
    for name, sl, scale in (("b", slice(3, 9), 1.0), ("r", slice(9, 15), 100.0)):
        out[name] = scale * validate.larger_of_two(e[:, sl])
        if u is not None:
            out[name + "_axis"] = scale * validate.larger_of_two(validate.perp(e[:, sl], u))
    return out


def family_bound(tmp, motion, grade, seeds, duration, draws=200, rng=None):
    """Over the seeds of one family: per metric (tilt, b, b_axis, r, r_axis)
    the bound's RMS per trial ("rms") and an efficient estimator's errors
    drawn from it ("draws", pooled), and the link residuals at the truth."""
    rng = rng if rng is not None else np.random.default_rng(1)
    out = {"rms": {}, "draws": {}, "residual": []}
    for seed in seeds:
        pre, sigma_a = trial(tmp, motion, seed, grade, duration)
        data = load(pre)
        C = bound(data, sigma_a, GRADE_BIAS_MAX[grade])
        out["residual"].append(float(np.sqrt(np.mean(np.sum(residual(data) ** 2, 1)))))
        _, q_truth = validate.quats(pre + "_truth.csv", "q_")
        u = validate.axis_combination(data["meta"], q_truth)
        # the metrics are maxima of norms: their RMS under the bound by draws
        e = rng.multivariate_normal(np.zeros(15), C, size=draws)
        for k, v in metrics(e, u).items():
            out["rms"].setdefault(k, []).append(float(np.sqrt(np.mean(v ** 2))))
            out["draws"].setdefault(k, []).extend(v.tolist())
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--duration", type=float, default=180)
    ap.add_argument("--motions", default="chair,cycling,gait")
    ap.add_argument("--grades", default="good,consumer")
    ap.add_argument("--draws", type=int, default=200)
    args = ap.parse_args()
    rng = np.random.default_rng(1)
    print("| motion | grade | seeds | link residual at the truth, RMS m/s² (largest) | tilt bound ° "
          "med / p90 | efficient tilt p90 ° | b bound m/s² med / p90 | b ⊥ axis | efficient b ⊥ "
          "axis p90 | r bound cm med / p90 | r ⊥ axis | efficient r ⊥ axis p90 |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for motion in args.motions.split(","):
            for grade in args.grades.split(","):
                fb = family_bound(tmp, motion, grade, range(1, args.seeds + 1), args.duration,
                                  args.draws, rng)

                def cell(k, p90_only=False):
                    if k not in fb["rms"]:
                        return "–"
                    if p90_only:
                        return "%.3f" % np.percentile(fb["draws"][k], 90)
                    return "%.3f / %.3f" % (np.median(fb["rms"][k]), np.percentile(fb["rms"][k], 90))
                print("| %s | %s | %d | %.4f | %s | %s | %s | %s | %s | %s | %s | %s |" % (
                    motion, grade, args.seeds, max(fb["residual"]), cell("tilt"), cell("tilt", True),
                    cell("b"), cell("b_axis"), cell("b_axis", True), cell("r"), cell("r_axis"),
                    cell("r_axis", True)), flush=True)


if __name__ == "__main__":
    main()
