#!/usr/bin/python3
"""Plots of an evaluation (jointkin evaluate --plot DIR, or smooth/filter --ref R --plot DIR),
or of gait cycles (jointkin cycles --gait ... --plot DIR).

  scripts/plot.py NAME_evaluation.csv --out DIR [--name NAME]
  scripts/plot.py NAME_gait.json --out DIR [--name NAME]
  scripts/plot.py ANGLES.csv --out DIR [--name NAME]     (a chain's joint file: smooth CHAIN --plot DIR)

The JSON form reads the JSON of `jointkin cycles --gait` (or `cycles --anatomical`) and writes
NAME.png: the mean +- SD of flexion, adduction and rotation over the normalised cycle (0-100 %).

Reads the per-sample evaluation CSV (t, ref_angle_*_deg, est_angle_*_deg, error_deg) and
writes three PNGs: NAME_angles.png (the three joint angles over time, estimate and aligned
reference), NAME_error.png (the error angle over time) and NAME_correlation.png (estimate
against reference per axis with R^2 and the ordinary least products line, as Fig. 9 of
Weygers et al. 2020).
"""
import argparse
import os
import sys

import numpy as np
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def save(fig, out_dir, name):
    """Writes OUT_DIR/NAME.png and prints its path."""
    fig.tight_layout()
    out = os.path.join(out_dir, name + ".png")
    fig.savefig(out, dpi=110)
    plt.close(fig)
    print(out)
    return 0


def plot_gait(a):
    import json
    with open(a.csv, encoding="utf-8") as f:
        g = json.load(f)
    name = a.name or os.path.basename(a.csv).replace(".json", "")
    mean = np.array(g["mean_cycle_deg"], dtype=float)
    sd = np.array(g["sd_cycle_deg"] if "sd_cycle_deg" in g else g["sigma_cycle_deg"], dtype=float)
    gait = "boundary" in g
    x = np.linspace(0.0, 100.0, len(mean))
    os.makedirs(a.out, exist_ok=True)
    fig, ax = plt.subplots(3, 1, sharex=True, figsize=(7, 8))
    labels = ["flexion (+) / extension", "adduction (+) / abduction", "internal (+) / external rotation"]
    for i in range(3):
        ax[i].fill_between(x, mean[:, i] - sd[:, i], mean[:, i] + sd[:, i], color="tab:blue", alpha=0.25,
                           lw=0, label="± 1 SD")
        ax[i].plot(x, mean[:, i], color="tab:blue", lw=1.5, label="mean")
        ax[i].set_ylabel("%s [deg]" % labels[i], fontsize=8)
        ax[i].grid(alpha=0.3)
    ax[0].legend(loc="upper left", fontsize=8)
    if gait:
        ax[-1].set_xlabel("gait cycle [%%] (from %s)" % g["boundary"])
        fig.suptitle("%s: %d cycles, cadence %.1f steps/min" % (name, g["cycles"], g["cadence_steps_per_min"]))
    else:
        ax[-1].set_xlabel("cycle [%%] (from %s peaks)" % g.get("peak_axis", "?"))
        fig.suptitle("%s: %d cycles of %.2f s" % (name, g["cycles"], g["period_s"]))
    return save(fig, a.out, name)


def plot_angles(a, d):
    """An angles CSV of smooth/filter (a chain's joint file): its Euler angles over time, and a
    knee's anatomical angles below them."""
    name = a.name or os.path.basename(a.csv).replace(".csv", "")
    names = d.dtype.names
    euler = [n for n in names if n.startswith("angle_") and n.endswith("_deg")]
    anat = [n for n in ("flexion_deg", "adduction_deg", "rotation_deg") if n in names]
    t = d["t"]
    os.makedirs(a.out, exist_ok=True)
    rows = 2 if anat else 1
    fig, ax = plt.subplots(rows, 1, sharex=True, figsize=(11, 3.4 * rows), squeeze=False)
    for n, c in zip(euler, ("tab:red", "tab:green", "tab:blue")):
        ax[0, 0].plot(t, d[n], color=c, lw=0.8, label=n[len("angle_"):-len("_deg")])
    ax[0, 0].set_ylabel("Euler angles [deg]")
    ax[0, 0].legend(loc="upper right", fontsize=8)
    ax[0, 0].grid(alpha=0.3)
    if anat:
        for n, c in zip(anat, ("tab:purple", "tab:orange", "tab:brown")):
            ax[1, 0].plot(t, d[n], color=c, lw=0.8, label=n[:-len("_deg")])
        ax[1, 0].set_ylabel("knee angles [deg]")
        ax[1, 0].legend(loc="upper right", fontsize=8)
        ax[1, 0].grid(alpha=0.3)
    ax[-1, 0].set_xlabel("t [s]")
    fig.suptitle("%s: joint angles" % name)
    return save(fig, a.out, name)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("csv")
    ap.add_argument("--out", required=True)
    ap.add_argument("--name", default=None)
    a = ap.parse_args()
    with open(a.csv) as f:  # jointkin may hand over its not yet renamed temporary file
        is_json = f.read(1) == "{"
    if a.csv.endswith(".json") or is_json:
        return plot_gait(a)
    d = np.genfromtxt(a.csv, delimiter=",", names=True)
    if d.size < 2:
        sys.exit("plot.py: %s has no samples" % a.csv)
    if "q_w" in d.dtype.names:  # an angles CSV, not an evaluation
        return plot_angles(a, d)
    name = a.name or os.path.basename(a.csv).replace("_evaluation.csv", "")
    axes = [n[len("ref_angle_"):-len("_deg")] for n in d.dtype.names if n.startswith("ref_angle_")]
    t = d["t"]
    os.makedirs(a.out, exist_ok=True)

    fig, ax = plt.subplots(3, 1, sharex=True, figsize=(11, 7))
    for i, k in enumerate(axes):
        ax[i].plot(t, d["ref_angle_%s_deg" % k], color="k", lw=1.0, label="reference (aligned)")
        ax[i].plot(t, d["est_angle_%s_deg" % k], color="tab:green", lw=0.8, label="jointkin")
        ax[i].set_ylabel("%s [deg]" % k)
        ax[i].grid(alpha=0.3)
    ax[0].legend(loc="upper right")
    ax[-1].set_xlabel("t [s]")
    fig.suptitle("%s: joint angles (intrinsic %s)" % (name, "-".join(axes)))
    fig.tight_layout()
    fig.savefig(os.path.join(a.out, name + "_angles.png"), dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(11, 3.2))
    e = d["error_deg"]
    ax.plot(t, e, color="tab:red", lw=0.8)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("error angle [deg]")
    ax.set_title("%s: error angle, RMS %.2f deg, max %.2f deg" % (name, np.sqrt(np.mean(e ** 2)), e.max()))
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(os.path.join(a.out, name + "_error.png"), dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(1, 3, figsize=(13, 4.4))
    for i, k in enumerate(axes):
        x = d["ref_angle_%s_deg" % k]
        y = d["est_angle_%s_deg" % k]
        y = x + (y - x + 180.0) % 360.0 - 180.0  # continuous around the reference
        r2 = 1.0 - np.sum((y - x) ** 2) / max(np.sum((x - x.mean()) ** 2), 1e-12)
        slope = np.sign(np.sum((x - x.mean()) * (y - y.mean()))) * y.std() / max(x.std(), 1e-12)
        icpt = y.mean() - slope * x.mean()
        rmse = np.sqrt(np.mean((y - x) ** 2))
        ax[i].plot(x, y, ".", ms=1.0, alpha=0.3, color="tab:blue")
        lo, hi = min(x.min(), y.min()), max(x.max(), y.max())
        ax[i].plot([lo, hi], [lo, hi], color="0.6", lw=0.8, ls="--", label="identity")
        ax[i].plot([lo, hi], [slope * lo + icpt, slope * hi + icpt], color="k", lw=1.0,
                   label="OLP: y = %.3f x %+.2f" % (slope, icpt))
        ax[i].set_title("%s: R² %.4f, RMSE %.2f deg" % (k, r2, rmse))
        ax[i].set_xlabel("reference [deg]")
        ax[i].set_ylabel("jointkin [deg]")
        ax[i].legend(loc="upper left", fontsize=8)
        ax[i].grid(alpha=0.3)
    fig.suptitle("%s: estimate against reference" % name)
    fig.tight_layout()
    fig.savefig(os.path.join(a.out, name + "_correlation.png"), dpi=110)
    plt.close(fig)
    print("plot.py: wrote %s_{angles,error,correlation}.png in %s" % (name, a.out))


if __name__ == "__main__":
    main()
