#!/usr/bin/python3
"""scripts/slurm_array.sh on a real one-node Slurm (tests/slurm/one_node.sh):
a study of 20 wide trials, a chain trial and a trial that cannot run in
nested subject folders, and a study of per-sensor pairs, submitted, waited
for, and their summaries compared with `jointkin batch` on one machine (every
column but the wall time). Then the faults: a task cancelled mid-run and the
trial that fails are failed rows with their reasons while the rest complete
and the summary job still runs; a second submit while the first's jobs run
is refused; a re-submit runs only what is missing or stale; the requests
follow the trials' sizes. The daemons are stopped however the test ends.

  tests/slurm/test_slurm.py --exe build/jointkin      (exit 77: Slurm cannot start here)
"""
import argparse
import csv
import os
import shutil
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
SCRIPT = os.path.join(ROOT, "scripts", "slurm_array.sh")
MOTIONS = ["gait", "jog", "chair", "cycling", "robot"]


def sh(cmd, env=None, check=True, **kw):
    r = subprocess.run(cmd, env=env, capture_output=True, text=True, **kw)
    if check and r.returncode != 0:
        raise AssertionError("%s: exit %d\n%s%s" % (" ".join(cmd), r.returncode, r.stdout, r.stderr))
    return r


def rows(path):
    """summary.csv as {(subject, trial, joint): row without the wall time}."""
    with open(path, newline="") as f:
        out = {}
        for r in csv.DictReader(f):
            r.pop("wall_s")
            out[(r["subject"], r["trial"], r["joint"])] = r
        return out


def same(a, b, what):
    ra, rb = rows(a), rows(b)
    assert ra.keys() == rb.keys(), "%s: rows differ: %s" % (what, sorted(set(ra) ^ set(rb)))
    for k in ra:
        assert ra[k] == rb[k], "%s: row %s differs:\n slurm %s\n local %s" % (what, k, ra[k], rb[k])
    return len(ra)


class Slurm:
    def __init__(self, exe, work):
        self.exe, self.work = exe, work
        # Slurm's own folder without spaces (slurm.conf's values cannot hold them).
        self.dir = tempfile.mkdtemp(prefix="jk_slurm_")
        r = subprocess.run([os.path.join(HERE, "one_node.sh"), "start", self.dir,
                            str(os.getpid())], capture_output=True, text=True)
        if r.returncode == 77:
            print(r.stderr.strip())
            sys.exit(77)
        if r.returncode != 0:
            raise AssertionError("one_node.sh start: exit %d\n%s" % (r.returncode, r.stderr))
        self.env = dict(os.environ, SLURM_CONF=r.stdout.strip(), JOINTKIN=exe,
                        PATH=os.environ.get("PATH", "") + ":/usr/sbin")

    def stop(self):
        subprocess.run([os.path.join(HERE, "one_node.sh"), "stop", self.dir])
        for p in ("slurmd", "slurmctld", "munged"):
            # Stopped: its pid file gone, no process of that name started from this folder.
            assert not os.path.exists(os.path.join(self.dir, p + ".pid")), p
        left = [p for p in sh(["pgrep", "-f", self.dir], check=False).stdout.split()
                if int(p) != os.getpid()]
        assert not self.alive(left), "daemons left running: %s" % left

    @staticmethod
    def alive(pids):
        """The daemons among pids (the watchdog ends within a second of them)."""
        time.sleep(1.5)
        out = []
        for p in pids:
            try:
                with open("/proc/%s/comm" % p) as f:
                    if f.read().strip() in ("slurmctld", "slurmd", "munged", "slurmstepd"):
                        out.append(p)
            except OSError:
                pass
        return out

    def script(self, what, **env):
        return subprocess.run([SCRIPT, what], env=dict(self.env, **env), capture_output=True,
                              text=True)

    def submit(self, **env):
        r = self.script("submit", **env)
        assert r.returncode == 0, "submit: exit %d\n%s" % (r.returncode, r.stderr)
        return r.stderr

    def wait(self, out):
        r = self.script("wait", OUT=out, TIMEOUT="600")
        assert r.returncode == 0, "wait: exit %d\n%s" % (r.returncode, r.stderr)


def simulate(exe, prefix, motion, seed, duration=30, extra=()):
    os.makedirs(os.path.dirname(prefix), exist_ok=True)
    sh([exe, "-q", "simulate", motion, "--vary", "--seed", str(seed), "--duration", str(duration),
        "-o", prefix] + list(extra))
    for junk in ("_truth.csv", ".json"):
        if os.path.exists(prefix + junk):
            os.remove(prefix + junk)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--exe", default=os.path.join(ROOT, "build", "jointkin"))
    ap.add_argument("--keep", action="store_true", help="keep the work folder")
    a = ap.parse_args()
    exe = os.path.abspath(a.exe)
    # A space and a comma in every path (sbatch's --export list splits at commas).
    work = tempfile.mkdtemp(prefix="jk slurm,")
    slurm = None
    try:
        slurm = Slurm(exe, work)
        study = os.path.join(work, "study")
        # 20 wide trials in four subjects' session folders, a chain, one that cannot run.
        for s in range(1, 5):
            for k, m in enumerate(MOTIONS):
                simulate(exe, os.path.join(study, "s%02d" % s, "day1", m), m, 10 * s + k)
        simulate(exe, os.path.join(study, "s05", "limb"), "gait", 7, extra=("--limb",))
        # Five minutes: the smoother splits it into windows per thread, so a
        # task that took the node's cores gave other last digits than the
        # local batch's one thread per trial (4 of the 15 dfjimu sets).
        simulate(exe, os.path.join(study, "s05", "five_min"), "gait", 8, duration=300)
        with open(os.path.join(study, "s05", "broken.csv"), "w") as f:
            f.write("t,acc1_x\n0,1\n")
        # Per-sensor pairs.
        pairs = os.path.join(work, "pairs")
        for s in range(1, 4):
            pre = os.path.join(pairs, "p%d" % s, "walk")
            simulate(exe, pre, "gait", 40 + s, extra=("--per-sensor",))
            os.remove(pre + ".csv")

        # Bad requests are refused before anything is listed or submitted.
        r = slurm.script("submit", STUDY=study, OUT=os.path.join(work, "bad"), CPUS="two")
        assert r.returncode == 2 and "CPUS=two: give a whole number" in r.stderr, r.stderr
        assert not os.path.exists(os.path.join(work, "bad"))
        # 1. The whole study under Slurm and on one machine.
        out, local = os.path.join(work, "out"), os.path.join(work, "local")
        t0 = time.time()
        slurm.submit(STUDY=study, OUT=out)
        slurm.wait(out)
        t_slurm = time.time() - t0
        t0 = time.time()
        r = sh([exe, "-q", "batch", study, "-o", local], check=False)
        t_local = time.time() - t0
        assert r.returncode == 1, "local batch: exit %d (one trial cannot run)" % r.returncode
        n = same(os.path.join(out, "summary.csv"), os.path.join(local, "summary.csv"), "study")
        trials = len(sh([exe, "batch", study, "--list"]).stdout.splitlines())
        print("study: %d trials (%d rows) identical; Slurm %.1f s (%.1f trials/min), local batch "
              "%.1f s (%.1f trials/min)" % (trials, n, t_slurm, 60 * trials / t_slurm, t_local,
                                           60 * trials / t_local))
        broken = rows(os.path.join(out, "summary.csv"))[("s05", "broken", "")]
        assert broken["status"].startswith("failed: ") and "not a complete trial" in broken["status"], broken

        pout, plocal = os.path.join(work, "pout"), os.path.join(work, "plocal")
        slurm.submit(STUDY=pairs, OUT=pout, IMU1_TAG="imu1", IMU2_TAG="imu2")
        slurm.wait(pout)
        sh([exe, "-q", "batch", pairs, "-o", plocal, "--imu1-tag", "imu1", "--imu2-tag", "imu2"])
        n = same(os.path.join(pout, "summary.csv"), os.path.join(plocal, "summary.csv"), "pairs")
        print("pairs: %d rows identical" % n)

        # 2. Faults. A long trial (cancelled mid-run), a stale one (its input touched).
        simulate(exe, os.path.join(study, "s06", "long"), "gait", 3, duration=1800)
        stale = os.path.join(study, "s02", "day1", "jog.csv")
        os.utime(stale, None)
        slurm.submit(STUDY=study, OUT=out)
        with open(os.path.join(out, ".slurm", "pending.txt")) as f:
            pending = sorted(os.path.relpath(l.split("\t")[0], study) for l in f)
        assert pending == ["s02/day1/jog.csv", "s05/broken.csv", "s06/long.csv"], pending
        # The long trial's request follows its size (180,000 samples: 2 CPUs, 1536 MB).
        def mb(m):
            return float(m[:-1]) * {"M": 1, "G": 1024, "T": 1024 ** 2}[m[-1]]
        jobs = [j.split() for j in sh(["squeue", "-h", "-o", "%F %C %m %j"],
                                      env=slurm.env).stdout.splitlines()]
        requests = sorted((int(c), mb(m)) for _, c, m, name in jobs if name == "jointkin-trials")
        assert (1, 512) in requests and (2, 1536) in requests, jobs
        job2 = next(j for j, c, m, name in jobs if name == "jointkin-trials" and c == "2")
        # A second submit while these run is refused, naming the jobs.
        r = slurm.script("submit", STUDY=study, OUT=out)
        assert r.returncode == 1 and "still queued or running" in r.stderr, r.stderr
        # Cancel the long trial's task once its trial runs (its log is there).
        log = os.path.join(out, "s06", "long_smooth.log")
        deadline = time.time() + 120
        while not os.path.exists(log):
            assert time.time() < deadline, "the long trial's task never ran"
            time.sleep(0.1)
        time.sleep(1.0)  # well inside its run (~10 s)
        q = sh(["squeue", "-h", "-o", "%i %T", "-j", job2], env=slurm.env).stdout.split()
        assert q[1:2] == ["RUNNING"], q
        sh(["scancel", q[0]], env=slurm.env)
        slurm.wait(out)
        got = rows(os.path.join(out, "summary.csv"))
        assert got[("s06", "long", "")]["status"].startswith("failed: interrupted (signal 15)"), got[("s06", "long", "")]
        assert got[("s02", "jog", "")]["status"] == "ok", got[("s02", "jog", "")]
        assert got[("s05", "broken", "")] == broken
        assert sum(r["status"] == "ok" for r in got.values()) == len(got) - 2, got
        print("faults: the cancelled task and the broken trial are failed rows with their reasons; "
              "%d others ok" % (len(got) - 2))

        # 3. A re-submit runs only the missing: the cancelled trial (and the broken one).
        # Two submits at once: one goes through, the other is refused (the
        # lock, or the first's jobs queued); the requests as overridden.
        both = [subprocess.Popen([SCRIPT, "submit"], env=dict(slurm.env, STUDY=study, OUT=out,
                                                              CPUS="1", MEM_MB="768"),
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
                for _ in range(2)]
        ends = [(p.wait(), p.stderr.read()) for p in both]
        assert sorted(rc for rc, _ in ends) == [0, 1], ends
        refused = [err for rc, err in ends if rc == 1][0]
        assert "another submit" in refused or "still queued or running" in refused, refused
        jobs = [j.split() for j in sh(["squeue", "-h", "-o", "%F %C %m %j"],
                                      env=slurm.env).stdout.splitlines()]
        assert all(c == "1" and m == "768M" for _, c, m, name in jobs if name == "jointkin-trials"), jobs
        with open(os.path.join(out, ".slurm", "pending.txt")) as f:
            pending = sorted(os.path.relpath(l.split("\t")[0], study) for l in f)
        assert pending == ["s05/broken.csv", "s06/long.csv"], pending
        slurm.wait(out)
        shutil.rmtree(local)
        sh([exe, "-q", "batch", study, "-o", local], check=False)
        n = same(os.path.join(out, "summary.csv"), os.path.join(local, "summary.csv"), "re-submit")
        print("re-submit: 2 trials run again; the %d rows identical to the local batch's" % n)
        # Nothing to do: no array, the summary job alone rebuilds the summary.
        msg = slurm.submit(STUDY=pairs, OUT=pout, IMU1_TAG="imu1", IMU2_TAG="imu2")
        assert "0 trial(s) to run" in msg, msg
        slurm.wait(pout)
        same(os.path.join(pout, "summary.csv"), os.path.join(plocal, "summary.csv"), "pairs again")
        print("ok")
        return 0
    finally:
        if slurm is not None:
            slurm.stop()
            if not a.keep:
                shutil.rmtree(slurm.dir, ignore_errors=True)
        if a.keep:
            print("work folder:", work)
        else:
            shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
