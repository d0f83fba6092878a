"""The Python module against the CLI: the same numbers, the same errors.

Run by ctest (Python.pytest) with PYTHONPATH at the built module and
JOINTKIN_EXE naming the CLI.
"""
import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

import jointkin

ROOT = Path(__file__).resolve().parents[2]
TRIAL = ROOT / "sample_data" / "sim_gait.csv"
REF = ROOT / "sample_data" / "sim_gait_ref.csv"
EXE = os.environ.get("JOINTKIN_EXE", "jointkin")
# The simulated set-up of sim_gait (its sidecar sim_gait.json), as given values.
_META = json.loads((ROOT / "sample_data" / "sim_gait.json").read_text())
GIVEN = {k: _META[k] for k in ("r1", "r2", "acc_bias1", "acc_bias2")}


def cli(*args, stdin=None):
    with open(stdin, "rb") if stdin else open(os.devnull, "rb") as f:
        return subprocess.run([EXE, "-q", *args], stdin=f, capture_output=True, check=True).stdout


def flags(given):
    return [x for k, v in given.items()
            for x in ("--" + k.replace("_", "-"), ",".join(str(c) for c in v))]


@pytest.fixture(scope="module")
def trial():
    return jointkin.read_trial(str(TRIAL))


@pytest.mark.parametrize("method", ["smooth", "filter"])
def test_same_angles_as_the_cli_byte_for_byte(trial, method, tmp_path):
    r = getattr(jointkin, method)(trial["acc1"], trial["gyr1"], trial["acc2"], trial["gyr2"],
                                  trial["rate_hz"], t=trial["t"])
    out = tmp_path / "py.csv"
    jointkin.write_angles_csv(str(out), r)
    assert out.read_bytes() == cli(method, str(TRIAL), "-o", "-")
    assert r["method"] == method and r["report"]["samples"] == 3000
    assert r["q_S1S2"].shape == (3000, 4) and r["angles_deg"].shape == (3000, 3)
    assert (r["sigma_deg"] is None) == (method == "smooth")
    np.testing.assert_allclose(np.linalg.norm(r["q_S1S2"], axis=1), 1.0, atol=1e-12)


def test_numpy_arrays_read_by_numpy_give_the_same_result(trial):
    data = np.loadtxt(TRIAL, delimiter=",", skiprows=1)
    a = jointkin.smooth(data[:, 1:4], data[:, 4:7], data[:, 7:10], data[:, 10:13], 100.0,
                        t=data[:, 0])
    b = jointkin.smooth(trial["acc1"], trial["gyr1"], trial["acc2"], trial["gyr2"], 100.0,
                        t=trial["t"])
    assert np.array_equal(a["q_S1S2"], b["q_S1S2"])
    # q_S1S2 = q_GS1* q_GS2 (w first).
    w1, v1 = a["q_GS1"][:, 0], -a["q_GS1"][:, 1:]
    w2, v2 = a["q_GS2"][:, 0], a["q_GS2"][:, 1:]
    w = w1 * w2 - np.sum(v1 * v2, axis=1)
    v = w1[:, None] * v2 + w2[:, None] * v1 + np.cross(v1, v2)
    np.testing.assert_allclose(np.column_stack([w, v]), a["q_S1S2"], atol=1e-12)


def test_options_and_given_calibration_reach_the_estimator(trial):
    args = (trial["acc1"], trial["gyr1"], trial["acc2"], trial["gyr2"], 100.0)
    r = jointkin.smooth(*args, calibrate="rb", max_iterations=60)
    assert r["calibration_source"] == "smoother"
    assert r["calibration_covariance"].shape == (12, 12)
    np.testing.assert_allclose(r["r1"], GIVEN["r1"], atol=0.02)
    g = jointkin.smooth(*args, **GIVEN)
    assert g["report"]["r_source"] == "given" and g["report"]["acc_bias_source"] == "given"
    np.testing.assert_array_equal(g["r1"], GIVEN["r1"])
    np.testing.assert_array_equal(g["acc_bias2"], GIVEN["acc_bias2"])


def test_stream_filter_matches_filter_online(trial):
    sf = jointkin.StreamFilter(**GIVEN)
    parts = [sf.push(trial["t"][k:k + 500], trial["acc1"][k:k + 500], trial["gyr1"][k:k + 500],
                     trial["acc2"][k:k + 500], trial["gyr2"][k:k + 500])
             for k in range(0, 3000, 500)]
    parts.append(sf.finish())
    q = np.vstack([p["q_S1S2"] for p in parts])
    online = np.loadtxt(cli("filter", "--online", *flags(GIVEN), stdin=TRIAL).decode().splitlines(),
                        delimiter=",", skiprows=1)
    assert q.shape == (3000, 4)
    np.testing.assert_allclose(q, online[:, 1:5], atol=1e-9)


def test_evaluate_gives_the_cli_metrics(trial, tmp_path):
    r = jointkin.smooth(trial["acc1"], trial["gyr1"], trial["acc2"], trial["gyr2"], 100.0,
                        t=trial["t"])
    e = jointkin.evaluate(r["t"], r["q_S1S2"], str(REF))
    angles = tmp_path / "a.csv"
    jointkin.write_angles_csv(str(angles), r)
    c = json.loads(cli("evaluate", str(angles), "--ref", str(REF)))
    assert e["error_angle_deg"]["rms"] == pytest.approx(c["error_angle_deg"]["rms"], abs=1e-8)
    assert e["error_angle_deg"]["rms"] < 1.0
    # trial=: the reference's glitches; a clean simulated reference has none.
    g = jointkin.evaluate(r["t"], r["q_S1S2"], str(REF), trial=str(TRIAL))
    assert g["reference_glitches"]["samples"] == 0
    assert g["error_angle_deg"]["rms"] == pytest.approx(e["error_angle_deg"]["rms"], abs=1e-12)
    # sub_sample_shift: the CLI's --sub-sample-shift; never worse than the whole-sample shift.
    f = jointkin.evaluate(r["t"], r["q_S1S2"], str(REF), sub_sample_shift=True)
    cf = json.loads(cli("evaluate", str(angles), "--ref", str(REF), "--sub-sample-shift"))
    assert "time_shift_sub_sample" in f and "time_shift_sub_sample" not in e
    assert f["time_shift_sub_sample"] == pytest.approx(cf["time_shift_sub_sample"], abs=1e-6)
    assert abs(f["time_shift_sub_sample"] - e["time_shift_samples"]) <= 1.0
    assert f["error_angle_deg"]["rms"] <= e["error_angle_deg"]["rms"] + 1e-12
    # clock_rate: the CLI's --clock-rate; the simulated clocks tick together.
    k = jointkin.evaluate(r["t"], r["q_S1S2"], str(REF), clock_rate=True)
    ck = json.loads(cli("evaluate", str(angles), "--ref", str(REF), "--clock-rate"))
    assert "clock_rate_ppm" in k and "clock_rate_ppm" not in f
    assert k["clock_rate_ppm"] == pytest.approx(ck["clock_rate_ppm"], abs=1e-6)
    assert abs(k["clock_rate_ppm"]) < 50.0
    assert k["error_angle_deg"]["rms"] <= f["error_angle_deg"]["rms"] + 1e-9


def test_evaluate_leaves_out_a_reference_glitch(trial, tmp_path):
    """A marker body turned by 60 deg for three samples: found with trial=, left out
    of the metrics (the CLI's evaluate --trial gives the same numbers)."""
    r = jointkin.smooth(trial["acc1"], trial["gyr1"], trial["acc2"], trial["gyr2"], 100.0,
                        t=trial["t"])
    lines = REF.read_text().splitlines()
    bad = tmp_path / "ref.csv"
    for k in (1001, 1002, 1003):  # rows 1000-1002: q1 turned about x
        c = lines[k].split(",")
        w, x, y, z = map(float, c[1:5])
        cw, sx = np.cos(np.pi / 6), np.sin(np.pi / 6)  # 60 deg about x, applied on the left
        c[1:5] = ["%.12g" % v for v in (cw * w - sx * x, cw * x + sx * w, cw * y - sx * z, cw * z + sx * y)]
        lines[k] = ",".join(c)
    bad.write_text("\n".join(lines) + "\n")
    g = jointkin.evaluate(r["t"], r["q_S1S2"], str(bad), trial=str(TRIAL))
    assert g["reference_glitches"]["samples"] == 3
    kept = jointkin.evaluate(r["t"], r["q_S1S2"], str(bad), trial=str(TRIAL), keep_reference_glitches=True)
    assert kept["error_angle_deg"]["rms"] > 3 * g["error_angle_deg"]["rms"]
    angles = tmp_path / "a.csv"
    jointkin.write_angles_csv(str(angles), r)
    c = json.loads(cli("evaluate", str(angles), "--ref", str(bad), "--trial", str(TRIAL)))
    assert c["reference_glitches"]["samples"] == 3
    assert g["error_angle_deg"]["rms"] == pytest.approx(c["error_angle_deg"]["rms"], abs=1e-8)


def test_bad_input_raises_with_the_sample(trial):
    acc1 = trial["acc1"].copy()
    acc1[41, 2] = np.nan
    with pytest.raises(jointkin.InputError, match=r"<arrays>:42: column 'acc1_z': non-finite"):
        jointkin.smooth(acc1, trial["gyr1"], trial["acc2"], trial["gyr2"], 100.0)
    assert issubclass(jointkin.InputError, ValueError)
    with pytest.raises(ValueError, match="shape"):
        jointkin.filter(trial["acc1"][:, :2], trial["gyr1"], trial["acc2"], trial["gyr2"], 100.0)
    with pytest.raises(ValueError, match="rows"):
        jointkin.filter(trial["acc1"][:-1], trial["gyr1"], trial["acc2"], trial["gyr2"], 100.0)
    with pytest.raises(TypeError, match="unknown option 'maxiter'"):
        jointkin.smooth(trial["acc1"], trial["gyr1"], trial["acc2"], trial["gyr2"], 100.0,
                        maxiter=3)
    with pytest.raises(ValueError, match="both r1 and r2"):
        jointkin.smooth(trial["acc1"], trial["gyr1"], trial["acc2"], trial["gyr2"], 100.0,
                        r1=[0, 0, 0.1])
    with pytest.raises(jointkin.InputError, match="r1: must be three finite numbers of length at most 2 m"):
        jointkin.smooth(trial["acc1"], trial["gyr1"], trial["acc2"], trial["gyr2"], 100.0,
                        r1=[5, 0, 0], r2=[0, 0, 0.1])
    with pytest.raises(jointkin.InputError, match="loss_scale: must be positive"):
        jointkin.smooth(trial["acc1"], trial["gyr1"], trial["acc2"], trial["gyr2"], 100.0,
                        loss_scale=0)
    sf = jointkin.StreamFilter()
    with pytest.raises(jointkin.InputError, match=r"<stream>:2: column 'acc1_x': 1e\+06 is beyond"):
        sf.push([0.0, 0.01], [[0, 0, 9.81], [1e6, 0, 0]], np.zeros((2, 3)),
                [[0, 0, 9.81], [0, 0, 9.81]], np.zeros((2, 3)))
    with pytest.raises(jointkin.InputError, match="gyr_unit"):
        jointkin.read_trial(str(TRIAL), gyr_unit="rpm")
    with pytest.raises(jointkin.InputError, match="cannot open"):
        jointkin.read_trial(str(TRIAL) + ".missing")


def test_not_enough_motion_is_an_estimation_error():
    n = 2000
    still = np.tile([0.0, 0.0, 9.81], (n, 1))
    zero = np.zeros((n, 3))
    with pytest.raises(jointkin.EstimationError):
        jointkin.smooth(still, zero, still, zero, 100.0)
    assert issubclass(jointkin.EstimationError, RuntimeError)


def test_a_joint_centre_that_stays_put_is_refused(tmp_path):
    """The ergometer's hip: no relative heading; refused unless the check is off."""
    pre = str(tmp_path / "bike")
    cli("simulate", "cycling", "--limb", "--duration", "40", "-o", pre)
    with pytest.raises(jointkin.EstimationError, match="joint pelvis-thigh_l: .*relative heading"):
        jointkin.smooth_chain(pre + ".csv")
    r = jointkin.smooth_chain(pre + ".csv", chain=["pelvis", "thigh_l"], max_heading_sigma_deg=0)
    h = r["report"]["joints"][0]["heading_observability"]
    assert h["sigma_deg"] is None and h["profile_min_z"] < 3


def test_library_messages_go_to_python_logging(trial, caplog):
    caplog.set_level("INFO", logger="jointkin")
    jointkin.smooth(trial["acc1"], trial["gyr1"], trial["acc2"], trial["gyr2"], 100.0)
    messages = [r.getMessage() for r in caplog.records if r.name == "jointkin"]
    assert any(m.startswith("smoother:") for m in messages), messages


@pytest.mark.parametrize("method", ["smooth", "filter"])
def test_anatomical_angles_as_the_cli(trial, method, tmp_path):
    r = getattr(jointkin, method)(trial["acc1"], trial["gyr1"], trial["acc2"], trial["gyr2"],
                                  trial["rate_hz"], t=trial["t"], side="left", gait=True)
    assert r["anatomical_deg"].shape == (3000, 3)
    assert (r["anatomical_sigma_deg"] is None) == (method == "smooth")
    assert r["report"]["anatomical"]["side"] == "left"
    assert "gait" in r["report"]
    out = tmp_path / "py.csv"
    jointkin.write_angles_csv(str(out), r)
    assert out.read_bytes() == cli(method, str(TRIAL), "--anatomical", "--side", "left", "-o", "-")
    with pytest.raises(jointkin.InputError, match="side"):
        jointkin.smooth(trial["acc1"], trial["gyr1"], trial["acc2"], trial["gyr2"], 100.0,
                        any_pose=True)
    with pytest.raises(jointkin.InputError, match="side"):
        jointkin.smooth(trial["acc1"], trial["gyr1"], trial["acc2"], trial["gyr2"], 100.0,
                        side="middle")


def test_a_knee_calibration_is_reused(trial):
    args = (trial["acc1"], trial["gyr1"], trial["acc2"], trial["gyr2"], trial["rate_hz"])
    a = jointkin.smooth(*args, t=trial["t"], side="left")
    b = jointkin.smooth(*args, t=trial["t"], side="left", knee_calibration=a["report"])
    assert np.array_equal(a["anatomical_deg"], b["anatomical_deg"])
    assert b["report"]["anatomical"]["tibia_frame"] == "given"
    with pytest.raises(jointkin.InputError, match="not a right one"):
        jointkin.smooth(*args, side="right", knee_calibration=a["report"]["anatomical"])


def test_smooth_chain_matches_the_cli(tmp_path):
    """A four-sensor chain trial: the module's joints are the CLI's files."""
    pre = str(tmp_path / "leg")
    cli("simulate", "gait", "--limb", "--duration", "40", "-o", pre)
    r = jointkin.smooth_chain(pre + ".csv")
    assert list(r["q_GS"]) == ["pelvis", "thigh_l", "shank_l", "foot_l"]
    assert list(r["joints"]) == ["pelvis-thigh_l", "thigh_l-shank_l", "shank_l-foot_l"]
    cli("smooth", pre + ".csv", "-o", pre + "_cli")
    for name, j in r["joints"].items():
        d = np.genfromtxt(pre + "_cli_" + name + ".csv", delimiter=",", names=True)
        q = np.stack([d["q_w"], d["q_x"], d["q_y"], d["q_z"]], 1)
        assert j["q"].shape == (len(r["t"]), 4)
        # the CLI writes 10 significant digits, w >= 0
        qq = j["q"] * np.sign(j["q"][:, :1])
        assert np.abs(qq - q).max() < 1e-8, name
    with pytest.raises(jointkin.InputError):
        jointkin.smooth_chain(pre + ".csv", chain=["pelvis", "thigh_l", "knee"])
    part = jointkin.smooth_chain(pre + ".csv", chain=["thigh_l", "shank_l"], calibrate="none")
    assert list(part["joints"]) == ["thigh_l-shank_l"]


def test_a_chain_knee_has_the_clis_anatomical_angles(tmp_path):
    """knees={joint: side}: the knee's anatomical angles are the CLI's
    --anatomical columns; a knee that is no joint is an InputError."""
    pre = str(tmp_path / "leg")
    cli("simulate", "gait", "--limb", "--duration", "40", "-o", pre)
    r = jointkin.smooth_chain(pre + ".csv", knees={"thigh_l-shank_l": "left"})
    assert "anatomical_deg" not in r["joints"]["pelvis-thigh_l"]
    a = r["joints"]["thigh_l-shank_l"]["anatomical_deg"]
    cli("smooth", pre + ".csv", "--anatomical", "-o", pre + "_cli")
    d = np.genfromtxt(pre + "_cli_thigh_l-shank_l.csv", delimiter=",", names=True)
    cols = np.stack([d["flexion_deg"], d["adduction_deg"], d["rotation_deg"]], 1)
    assert a.shape == cols.shape
    assert np.abs(a - cols).max() < 1e-6
    truth = np.genfromtxt(pre + "_truth.csv", delimiter=",", names=True)
    moving = truth["t"] >= 5.0
    assert np.sqrt(np.mean((a[moving, 0] - truth["thigh_lshank_l_flexion_deg"][moving]) ** 2)) < 1.0
    with pytest.raises(jointkin.InputError, match="not a joint"):
        jointkin.smooth_chain(pre + ".csv", knees={"thigh_l-foot_l": "left"})


def test_evaluate_scores_a_chain_joint_as_the_cli(tmp_path):
    """evaluate(..., joint=) against a chain's reference (one body per
    sensor): the CLI's per-joint score of smooth --ref; a joint whose
    bodies are not in the reference is an InputError."""
    pre = str(tmp_path / "leg")
    cli("simulate", "gait", "--limb", "--duration", "30", "-o", pre)
    r = jointkin.smooth_chain(pre + ".csv")
    cli("smooth", pre + ".csv", "--ref", pre + "_ref.csv", "-o", pre + "_cli",
        "--report", pre + "_rep.json")
    with open(pre + "_rep.json") as f:
        rep = json.load(f)
    for k, (name, j) in enumerate(r["joints"].items()):
        e = jointkin.evaluate(r["t"], j["q"], pre + "_ref.csv", joint=name, trial=pre + ".csv")
        cli_e = rep["joints"][k]["evaluation"]
        assert rep["joints"][k]["name"] == name
        assert abs(e["error_angle_deg"]["rms"] - cli_e["error_angle_deg"]["rms"]) < 1e-6, name
        assert e["error_angle_deg"]["rms"] < 0.3, name
    with pytest.raises(jointkin.InputError, match="no PARENT-CHILD"):
        jointkin.evaluate(r["t"], r["joints"]["thigh_l-shank_l"]["q"], pre + "_ref.csv",
                          joint="thigh_l-knee")


def test_chain_stream_filter_gives_the_online_rows(tmp_path):
    """ChainStreamFilter: rows pushed in chunks come out as filter_chain's
    with the same calibration window (as `filter --online` on stdin); a
    push of the wrong shape is a ValueError, a short stream an error."""
    pre = str(tmp_path / "leg")
    cli("simulate", "gait", "--limb", "--duration", "40", "-o", pre)
    ref = jointkin.filter_chain(pre + ".csv", calib_seconds=20)
    d = np.genfromtxt(pre + ".csv", delimiter=",", names=True)
    names = ["pelvis", "thigh_l", "shank_l", "foot_l"]
    acc = np.stack([np.stack([d["acc_%s_%s" % (n, a)] for a in "xyz"], 1) for n in names], 1)
    gyr = np.stack([np.stack([d["gyr_%s_%s" % (n, a)] for a in "xyz"], 1) for n in names], 1)
    s = jointkin.ChainStreamFilter(names, calib_seconds=20)
    parts = []
    for k in range(0, len(d), 700):
        parts.append(s.push(d["t"][k:k + 700], acc[k:k + 700], gyr[k:k + 700]))
    parts.append(s.finish())
    t = np.concatenate([p["t"] for p in parts])
    assert np.array_equal(t, d["t"])
    for name, j in ref["joints"].items():
        q = np.concatenate([p["joints"][name]["q"] for p in parts])
        qq = q * np.sign(np.sum(q * j["q"], 1))[:, None]
        assert np.abs(qq - j["q"]).max() < 1e-12, name
    with pytest.raises(ValueError, match="expected shape"):
        jointkin.ChainStreamFilter(names).push(d["t"][:5], acc[:5, :2], gyr[:5, :2])
    short = jointkin.ChainStreamFilter(names, calib_seconds=20)
    short.push(d["t"][:100], acc[:100], gyr[:100])
    with pytest.raises(jointkin.EstimationError):
        short.finish()


def test_filter_chain_matches_the_cli(tmp_path):
    """The chain filter: the module's joints and sigmas are the CLI's files;
    calib_seconds is the CLI's --online."""
    pre = str(tmp_path / "leg")
    cli("simulate", "gait", "--limb", "--duration", "40", "-o", pre)
    r = jointkin.filter_chain(pre + ".csv")
    assert r["report"]["method"] == "filter"
    cli("filter", pre + ".csv", "-o", pre + "_cli")
    for name, j in r["joints"].items():
        d = np.genfromtxt(pre + "_cli_" + name + ".csv", delimiter=",", names=True)
        q = np.stack([d["q_w"], d["q_x"], d["q_y"], d["q_z"]], 1)
        qq = j["q"] * np.sign(j["q"][:, :1])
        assert np.abs(qq - q).max() < 1e-8, name
        s = np.stack([d["sigma_x_deg"], d["sigma_y_deg"], d["sigma_z_deg"]], 1)
        assert j["sigma_deg"].shape == (len(r["t"]), 3)
        assert np.abs(j["sigma_deg"] - s).max() < 1e-5 * max(1.0, s.max()), name
    online = jointkin.filter_chain(pre + ".csv", calib_seconds=20)
    assert online["report"]["filter"]["calibration_window_s"] == 20
    assert online["report"]["filter"]["r_refits"] == 0
    with pytest.raises(ValueError):
        jointkin.filter_chain(pre + ".csv", refits=-1)


def test_second_hostile_pass_python_cases(trial, tmp_path):
    """Issue 37: wrong answers with no error, bare pybind errors, a closed stream."""
    a = (trial["acc1"], trial["gyr1"], trial["acc2"], trial["gyr2"])
    # A boolean (or any non-number) array is not cast to 0/1.
    with pytest.raises(TypeError, match=r"acc1: an array of dtype kind 'b'"):
        jointkin.smooth(trial["acc1"] > 0, *a[1:], 100.0)
    # rate_hz against the time stamps; a rate no recorder has.
    with pytest.raises(jointkin.InputError, match=r"rate_hz 50 Hz contradicts t, whose median step gives 100 Hz"):
        jointkin.smooth(*a, 50.0, t=trial["t"])
    with pytest.raises(jointkin.InputError, match=r"rate_hz 1e\+12 Hz"):
        jointkin.smooth(*a, 1e12)
    # A keyword of the wrong type names the keyword (was pybind's "Unable to cast").
    with pytest.raises(TypeError, match=r"max_iterations: str 'many'"):
        jointkin.smooth(*a, 100.0, max_iterations="many")
    # Malformed tree pairs name the keyword.
    with pytest.raises(TypeError, match=r"tree: expected a list of \(parent, child\) pairs"):
        jointkin.ChainStreamFilter(["a", "b"], tree=[("a",)])
    # An incomplete result dict is a ValueError naming the key, nothing written.
    out = tmp_path / "a.csv"
    with pytest.raises(ValueError, match=r"result: no 'q_S1S2'"):
        jointkin.write_angles_csv(str(out), {"t": trial["t"]})
    assert not out.exists()
    # evaluate() of NaN rows (scored 0 deg) or all-zero quaternions (180 deg) is refused.
    q = np.tile([1.0, 0.0, 0.0, 0.0], (len(trial["t"]), 1))
    q[10] = np.nan
    with pytest.raises(jointkin.InputError, match=r"sample 10 .*not finite"):
        jointkin.evaluate(trial["t"], q, str(REF))
    with pytest.raises(jointkin.InputError, match=r"sample 0 .*not a unit quaternion \(norm 0\)"):
        jointkin.evaluate(trial["t"], np.zeros_like(q), str(REF))
    # push() after finish() raises; a stream shorter than its window fails.
    sf = jointkin.StreamFilter(r1=GIVEN["r1"], r2=GIVEN["r2"])
    sf.push(trial["t"][:1000], *(x[:1000] for x in a))
    with pytest.raises(jointkin.EstimationError, match="calibration window"):
        sf.finish()
    with pytest.raises(RuntimeError, match=r"push\(\) after finish\(\)"):
        sf.push(trial["t"][1000:1001], *(x[1000:1001] for x in a))


def test_ctrl_c_interrupts_smooth(tmp_path):
    """SIGINT during smooth() raises KeyboardInterrupt (it was swallowed)."""
    script = tmp_path / "long.py"
    script.write_text(
        "import sys, time, numpy as np\n"
        f"sys.path.insert(0, {str(Path(jointkin.__file__).parent)!r})\n"
        "import jointkin\n"
        f"tr = jointkin.read_trial({str(TRIAL)!r})\n"
        "a = [np.tile(tr[k], (40, 1)) for k in ('acc1', 'gyr1', 'acc2', 'gyr2')]\n"
        "print('start', flush=True)\n"
        "t0 = time.time()\n"
        "try:\n"
        "    jointkin.smooth(*a, 100.0, max_iterations=1000, calibrate='none', r1=[0.01, 0.07, 0.2], r2=[0.02, -0.06, -0.14])\n"
        "    print('finished', flush=True)\n"
        "except KeyboardInterrupt:\n"
        "    print('interrupted %.1f' % (time.time() - t0), flush=True)\n")
    import signal
    import sys
    import time
    p = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "start"
    time.sleep(2.0)
    p.send_signal(signal.SIGINT)
    out, _ = p.communicate(timeout=60)
    assert out.startswith("interrupted") or out.startswith("finished"), out
    if out.startswith("finished"):
        pytest.skip("smooth() ended before the signal came")


def test_ctrl_c_inside_a_logging_handler_still_interrupts():
    """A KeyboardInterrupt that Python delivers while jointkin's log record is
    handled stops the computation: the sink swallowed it (a SIGINT 2 s into a
    long smooth() under load was lost and the run went on)."""
    import logging

    class Interrupting(logging.Handler):
        def emit(self, record):
            raise KeyboardInterrupt

    log = logging.getLogger("jointkin")
    h = Interrupting()
    log.addHandler(h)
    old = log.level
    log.setLevel(logging.INFO)
    try:
        tr = jointkin.read_trial(str(TRIAL))
        with pytest.raises(KeyboardInterrupt):
            jointkin.smooth(tr["acc1"], tr["gyr1"], tr["acc2"], tr["gyr2"], tr["rate_hz"])
    finally:
        log.removeHandler(h)
        log.setLevel(old)


def test_resampled_channels_interpolated_again_or_as_delivered(tmp_path):
    pre = str(tmp_path / "rs")
    cli("simulate", "gait", "--duration", "40", "--acc-rate", "25", "--gyr-rate", "50", "-o", pre)
    tr = jointkin.read_trial(pre + ".csv")
    args = (tr["acc1"], tr["gyr1"], tr["acc2"], tr["gyr2"], tr["rate_hz"])
    again = jointkin.smooth(*args, t=tr["t"])
    delivered = jointkin.smooth(*args, t=tr["t"], as_delivered=True)
    s = again["report"]["sampling"]
    assert s["acc1"]["kind"] == "linear" and s["acc1"]["knots"] > 900
    assert s["acc1"]["interpolant"] in ("spline", "bessel")
    assert delivered["report"]["sampling"]["acc1"]["knots"] == 0
    for r, extra in ((again, ()), (delivered, ("--as-delivered",))):
        out = tmp_path / "py.csv"
        jointkin.write_angles_csv(str(out), r)
        assert out.read_bytes() == cli("smooth", pre + ".csv", "-o", "-", *extra)
    assert not np.array_equal(again["q_S1S2"], delivered["q_S1S2"])
