"""What every part of the validation shares: the binary, running it, reading
its quaternion CSVs and scoring angles."""
import os
import subprocess

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
EXE = os.environ.get("JOINTKIN_EXE", os.path.join(ROOT, "build", "jointkin"))


def refusal(e):
    """The reason of a refused run (run's RuntimeError): the clause after
    'estimation failed: ', e.g. 'the joint centre is not determined by this motion'."""
    return str(e).split("estimation failed: ")[-1].split(":")[0].split(" (")[0]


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


def not_at(t, times):
    """Per sample of t: not one of `times` (a report's times, to the microsecond)."""
    return ~np.isin(np.round(t, 6), np.round(np.asarray(times, float), 6))


def dfjimu_score(est, ref_path, shift, exclude_t=()):
    """RMS angle between estimate[t+shift] and conj(q1) q2 of the reference [deg];
    reference samples at the times `exclude_t` left out."""
    t, q1 = quats(ref_path, "q1_")
    _, q2 = quats(ref_path, "q2_")
    qr = qmul(q1 * np.array([1, -1, -1, -1]), q2)
    keep = not_at(t, exclude_t)
    a = est[shift:]
    b = qr[: len(qr) - shift] if shift else qr
    keep = keep[: len(b)]
    return float(np.sqrt(np.mean(angle_deg(a[keep], b[keep]) ** 2)))
