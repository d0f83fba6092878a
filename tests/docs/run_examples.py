#!/usr/bin/env python3
"""Docs.ExamplesRun: every `jointkin ...` command in the shell blocks of
README.md and docs/*.md runs as written, in order, in a scratch folder per
document, on simulated data made first (PROLOGUE); it must exit 0, and the
files it names with -o / --report (or its default output) must exist, the
angle CSVs with the header docs/conventions.md gives. Every Python example
runs (a fragment with the sample trial's arrays), every C++ example with a
main() is built against an install of the build tree and run; what either
prints is compared with the bare block after it.

  tests/docs/run_examples.py [--exe build/jointkin] [--keep] [--update] [DOC...]

--update (scripts/update_docs.py) writes what the Python examples print
into the output blocks after them; the diff is for a reviewer to read.

Commands that cannot run as written are listed in ILLUSTRATIVE with the
reason; placeholders (STUDY_DIR, OUT_DIR, ...) are replaced by what
PLACEHOLDERS names. Everything else in a block runs: a new example is
tested the moment it is written.
"""
import argparse
import contextlib
import io
import os
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

# Substring of the command -> why it is not run.
ILLUSTRATIVE = {
    "some_logger |": "a user's logger streaming into the filter (streams: EstimatorCli and "
                     "ChainStream tests)",
    "MT_..._": "a vendor export's file-name pattern (the reader: Formats.XsensMtManagerExport)",
    "knee_ext_smooth.csv": "a user's own repetitive movement (cycles: CyclesCli tests)",
    "[--plot] [--force]": "the synopsis, with its optional flags in brackets",
    "scripts/slurm_array.sh": "needs a Slurm cluster (the script on a real one-node Slurm: "
                              "Slurm.EndToEnd, tests/slurm)",
}

# C++ fragments (no main()) by a line of theirs -> why they are not built.
ILLUSTRATIVE_CPP = {
    "jointkin::JointAngles a = jointkin::smooth(jointkin::readTrialCsv(\"trial.csv\"));":
        "README's one-line taste of the API; docs/library.md's examples are built",
}

# Placeholders in the docs -> what the scratch folder has (PROLOGUE).
PLACEHOLDERS = {"STUDY_DIR": "study", "OUT_DIR": "out", "STUDY": "study"}

# Data the examples assume, made in each scratch folder first; the file
# names the docs use.
PROLOGUE = [
    # trial.csv, trial_ref.csv: the bundled sample trial and its reference
    ["cp", str(ROOT / "sample_data/sim_gait.csv"), "trial.csv"],
    ["cp", str(ROOT / "sample_data/sim_gait_ref.csv"), "trial_ref.csv"],
    # walk.csv (a left leg), walk_truth.csv
    ["jointkin", "simulate", "gait", "--duration", "60", "-o", "walk"],
    # thigh.csv + shank.csv: one file per sensor, clocks apart
    ["jointkin", "simulate", "gait", "--duration", "60", "--per-sensor", "--imu2-clock", "0.3",
     "-o", "ps"],
    ["mv", "ps_imu1.csv", "thigh.csv"],
    ["mv", "ps_imu2.csv", "shank.csv"],
    # p.csv, t.csv, s.csv: a chain's sensors in files of their own
    ["jointkin", "simulate", "gait", "--limb", "--duration", "60", "--per-sensor", "-o", "lp"],
    ["mv", "lp_pelvis.csv", "p.csv"],
    ["mv", "lp_thigh_l.csv", "t.csv"],
    ["mv", "lp_shank_l.csv", "s.csv"],
    # DOT exports (the format's fixture, twice with the second clock 0.25 s ahead)
    ["cp", str(ROOT / "tests/data/formats/movella_dot.csv"), "thigh_dot.csv"],
    ["cp", str(ROOT / "tests/data/formats/movella_dot.csv"), "shank_dot.csv"],
    # a study: two subjects, wide trials and per-sensor pairs
    ["mkdir", "-p", "study/s01", "study/s02"],
    ["jointkin", "simulate", "gait", "--duration", "40", "--seed", "2", "-o", "study/s01/walk1"],
    ["jointkin", "simulate", "gait", "--duration", "40", "--seed", "3", "--per-sensor", "-o",
     "study/s02/walk1"],
    ["mv", "study/s02/walk1_imu1.csv", "study/s02/walk1_thigh.csv"],
    ["mv", "study/s02/walk1_imu2.csv", "study/s02/walk1_shank.csv"],
]
# (simulate's sidecars in the study are not trials)
PROLOGUE_AFTER = ["study/s01/walk1.json", "study/s01/walk1_ref.csv", "study/s01/walk1_truth.csv",
                  "study/s02/walk1.json", "study/s02/walk1_ref.csv", "study/s02/walk1_truth.csv",
                  "study/s02/walk1.csv"]

DOCS = ["README.md"] + sorted(str(p.relative_to(ROOT)) for p in (ROOT / "docs").glob("*.md"))


def commands(doc):
    """(line number, command text) of every shell-block command."""
    out, lines = [], (ROOT / doc).read_text().splitlines()
    in_block, pending, start = False, "", 0
    for i, line in enumerate(lines, 1):
        if line.startswith("```"):
            in_block = not in_block and line[3:].strip() in ("sh", "bash", "console")
            continue
        if not in_block:
            continue
        text = line.rstrip()
        if not pending:
            start = i
        if text.endswith("\\"):
            pending += text[:-1] + " "
            continue
        text, pending = pending + text, ""
        if text.strip() and not text.lstrip().startswith("#"):
            out.append((start, text.strip()))
    return out


# What a Python fragment may take as given (README's `acc1, ...`, python.md's
# `use(...)`): the bundled sample trial's arrays.
PY_PREAMBLE = """
import numpy as np
_d = np.loadtxt("sample_data/sim_gait.csv", delimiter=",", skiprows=1)
t, acc1, gyr1, acc2, gyr2 = _d[:, 0], _d[:, 1:4], _d[:, 4:7], _d[:, 7:10], _d[:, 10:13]
def use(*args):
    pass
"""
NUMBER = re.compile(r"-?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")


def fenced_blocks(doc, lang="python"):
    """(line, code, expected output or None): a `lang` block, and the bare
    fenced block right after it (blank lines between) as what it prints."""
    lines = (ROOT / doc).read_text().splitlines()
    out, i = [], 0
    while i < len(lines):
        if lines[i].strip() == "```" + lang:
            start, j = i + 1, i + 1
            while not lines[j].startswith("```"):
                j += 1
            code = "\n".join(lines[start:j])
            k = j + 1
            while k < len(lines) and not lines[k].strip():
                k += 1
            expected = None
            if k < len(lines) and lines[k].strip() == "```":
                e = k + 1
                while not lines[e].startswith("```"):
                    e += 1
                expected = "\n".join(lines[k + 1:e])
                j = e
            out.append((start, code, expected))
            i = j + 1
        else:
            i += 1
    return out


def same_print(expected, got):
    """The same text, each number within one unit of its last printed digit."""
    ew, gw = expected.split(), got.split()
    if len(ew) != len(gw):
        return False
    for a, b in zip(ew, gw):
        na, nb = NUMBER.findall(a), NUMBER.findall(b)
        if NUMBER.sub("#", a) != NUMBER.sub("#", b) or len(na) != len(nb):
            return False
        for x, y in zip(na, nb):
            digits = len(x.split(".")[1]) if "." in x and "e" not in x.lower() else 0
            if abs(float(x) - float(y)) > 1.01 * 10.0 ** -digits:
                return False
    return True


CONSUMER = ROOT / "tests/consumer"
CPP_CMAKE = """cmake_minimum_required(VERSION 3.18)
project(doc_example LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_BUILD_TYPE Release)
find_package(jointkin REQUIRED)
add_executable(example main.cpp)
target_link_libraries(example PRIVATE jointkin::jointkin)
"""


def run_cpp(doc, scratch, build_dir, failures):
    """A C++ block with main(): built against an install of the build tree
    and run in the scratch folder, its output compared with the block after
    it; the consumer's block must be tests/consumer/main.cpp (which
    Package.InstallConsumerDeb builds and runs); fragments without main()
    are listed in ILLUSTRATIVE_CPP."""
    ran = 0
    prefix = scratch / "prefix"
    for line, code, expected in fenced_blocks(doc, "cpp"):
        if code.startswith("// consumer"):
            if code.strip() != (CONSUMER / "main.cpp").read_text().strip():
                failures.append("%s:%d: the consumer differs from tests/consumer/main.cpp" % (doc, line))
            ran += 1
            continue
        if "int main(" not in code:
            if not any(m in code for m in ILLUSTRATIVE_CPP):
                failures.append("%s:%d: a C++ fragment not listed in ILLUSTRATIVE_CPP" % (doc, line))
            continue
        if not prefix.exists():
            p = subprocess.run(["cmake", "--install", str(build_dir), "--prefix", str(prefix)],
                               capture_output=True, text=True)
            if p.returncode:
                failures.append("%s: cmake --install failed: %s" % (doc, p.stderr.strip()))
                return ran
        src = scratch / ("cpp_%d" % line)
        src.mkdir()
        (src / "main.cpp").write_text(code + "\n")
        (src / "CMakeLists.txt").write_text(CPP_CMAKE)
        for argv in (["cmake", "-S", str(src), "-B", str(src / "b"), "-DCMAKE_PREFIX_PATH=" + str(prefix)],
                     ["cmake", "--build", str(src / "b")]):
            p = subprocess.run(argv, capture_output=True, text=True)
            if p.returncode:
                failures.append("%s:%d: the C++ example does not build: %s" % (
                    doc, line, (p.stdout + p.stderr).strip()[-2000:]))
                break
        else:
            p = subprocess.run([str(src / "b" / "example")], cwd=scratch, capture_output=True,
                               text=True, timeout=600)
            ran += 1
            if p.returncode:
                failures.append("%s:%d: the C++ example exited %d: %s" % (
                    doc, line, p.returncode, p.stderr.strip()[-500:]))
            elif expected is not None and not same_print(expected, p.stdout):
                failures.append("%s:%d: the C++ example printed\n%s\nnot, as the doc says,\n%s" % (
                    doc, line, p.stdout.rstrip(), expected))
    return ran


def run_python(doc, scratch, failures, update=False):
    blocks = fenced_blocks(doc)
    if not blocks:
        return 0
    cwd = os.getcwd()
    os.chdir(scratch)
    try:
        ns = {}
        exec(PY_PREAMBLE, ns)
        for line, code, expected in blocks:
            buf = io.StringIO()
            try:
                with contextlib.redirect_stdout(buf):
                    exec(compile(code, "%s:%d" % (doc, line), "exec"), ns)
            except Exception as e:  # the example failed as written
                failures.append("%s:%d: the Python example raised %s: %s" % (
                    doc, line, type(e).__name__, e))
                continue
            if expected is not None and not same_print(expected, buf.getvalue()) and update:
                # the printed block as it prints now, for a reviewer to read in the diff
                path = ROOT / doc
                text = path.read_text()
                old = "```\n" + expected + "\n```"
                if text.count(old) == 1:
                    path.write_text(text.replace(old, "```\n" + buf.getvalue().rstrip() + "\n```"))
                    print("%s:%d: printed output updated" % (doc, line))
                    continue
            if expected is not None and not same_print(expected, buf.getvalue()):
                failures.append("%s:%d: the Python example printed\n%s\nnot, as the doc says,\n%s" % (
                    doc, line, buf.getvalue().rstrip(), expected))
    finally:
        os.chdir(cwd)
    return len(blocks)


def named_outputs(argv):
    """Files a jointkin command says it writes (-o, --report), or its default."""
    names = []
    for flag in ("-o", "--report"):
        if flag in argv:
            v = argv[argv.index(flag) + 1]
            if v != "-":
                # simulate's -o is a prefix
                names.append(v + ".csv" if argv[0] == "simulate" and flag == "-o" else v)
    if len(argv) > 1 and argv[0] in ("smooth", "filter") and "-o" not in argv and \
            "--chain" not in argv and "--tree" not in argv and "--imu" not in argv and \
            "--online" not in argv:
        trial = next((a for a in argv[1:] if a.endswith(".csv")), None)
        if trial and "--imu1" not in argv:
            # a chain writes STEM_METHOD_PARENT-CHILD.csv per joint
            names.append(re.sub(r"\.csv$", "", trial) + "_" + argv[0] + "*.csv")
    return names


def run_doc(doc, exe, scratch):
    failures = []
    (scratch / "sample_data").symlink_to(ROOT / "sample_data")
    env = dict(os.environ, JOINTKIN_NO_COLOR="1")
    for cmd in PROLOGUE:
        argv = [exe if a == "jointkin" else a for a in cmd]
        p = subprocess.run(argv, cwd=scratch, capture_output=True, text=True, env=env)
        if p.returncode:
            return ["prologue %s: exit %d: %s" % (" ".join(cmd), p.returncode, p.stderr.strip())]
    for f in PROLOGUE_AFTER:
        (scratch / f).unlink(missing_ok=True)
    ran = 0
    for line, text in commands(doc):
        why = next((r for s, r in ILLUSTRATIVE.items() if s in text), None)
        if why:
            continue
        try:
            tokens = shlex.split(text, comments=True)
        except ValueError as e:
            failures.append("%s:%d: cannot parse %r: %s" % (doc, line, text, e))
            continue
        if not tokens or tokens[0] != "jointkin":
            continue  # set-up lines (scripts/, cmake, PYTHONPATH=...): run by their own tests
        argv = [PLACEHOLDERS.get(t, t) for t in tokens[1:]]
        stdout = None
        if ">" in argv:
            k = argv.index(">")
            stdout, argv = argv[k + 1], argv[:k]
        with open(scratch / stdout, "w") if stdout else open(os.devnull, "w") as so:
            p = subprocess.run([exe] + argv, cwd=scratch, stdout=so, stderr=subprocess.PIPE,
                               text=True, env=env, timeout=600)
        ran += 1
        if p.returncode:
            failures.append("%s:%d: `%s` exited %d: %s" % (doc, line, text, p.returncode,
                                                           p.stderr.strip().splitlines()[-1:]))
            continue
        for name in named_outputs(argv) + ([stdout] if stdout else []):
            found = sorted(scratch.glob(name))
            if not found or any(f.is_file() and f.stat().st_size == 0 for f in found):
                failures.append("%s:%d: `%s` did not write %s" % (doc, line, text, name))
                continue
            for f in found:
                if f.suffix == ".csv" and argv[0] in ("smooth", "filter") and f.name != "summary.csv":
                    head = f.read_text().split("\n", 1)[0]
                    # a chain's orientations file: t, then NAME_q_w, ... per sensor
                    want = (r"t,\w+_q_w,\w+_q_x,\w+_q_y,\w+_q_z" if f.stem.endswith("_orientations")
                            else r"t,q_w,q_x,q_y,q_z,")
                    if not re.match(want, head):
                        failures.append("%s:%d: %s starts %r, not the angles header" % (
                            doc, line, f.name, head))
    return failures, ran


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--exe", default=os.environ.get("JOINTKIN_EXE", str(ROOT / "build/jointkin")))
    ap.add_argument("--build-dir", help="the build tree the C++ examples install from "
                    "(default: the folder of --exe)")
    ap.add_argument("--keep", action="store_true", help="keep the scratch folders")
    ap.add_argument("--update", action="store_true",
                    help="write what the Python examples print into the docs' output blocks")
    ap.add_argument("docs", nargs="*", default=DOCS)
    a = ap.parse_args()
    exe = os.path.abspath(a.exe)
    # the module beside the CLI (build/python), unless PYTHONPATH names one
    sys.path.insert(0, os.environ.get("JOINTKIN_PYTHONPATH", str(Path(exe).parent / "python")))
    base = Path(tempfile.mkdtemp(prefix="jointkin_docs_"))
    failures, total = [], 0
    try:
        for doc in a.docs:
            if not commands(doc) and not fenced_blocks(doc) and not fenced_blocks(doc, "cpp"):
                continue
            scratch = base / doc.replace("/", "_")
            scratch.mkdir()
            res = run_doc(doc, exe, scratch)
            if isinstance(res, list):
                failures += res
                continue
            f, ran = res
            ran += run_python(doc, scratch, f, a.update)
            ran += run_cpp(doc, scratch, Path(a.build_dir or Path(exe).parent), f)
            failures += f
            total += ran
            print("%s: %d commands, Python and C++ examples run, %d failed" % (doc, ran, len(f)),
                  flush=True)
    finally:
        if a.keep:
            print("scratch:", base)
        else:
            shutil.rmtree(base, ignore_errors=True)
    for f in failures:
        print("FAIL", f)
    print("%d commands, Python and C++ examples run, %d failures; %d listed as illustrative" % (
        total, len(failures), len(ILLUSTRATIVE) + len(ILLUSTRATIVE_CPP)))
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
