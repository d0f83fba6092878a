#!/usr/bin/python3
"""The filter with r and the accelerometer biases given (the simulation's truth):
offline (`jointkin filter TRIAL --r1 .. --acc-bias2 ..`) and online (`filter --online`,
the same on standard input), RMS angle error against the truth over randomised seeds
(`simulate MOTION --vary`, 180 s). docs/validation.md, "The filter with r and the biases
given". --before EXE adds the same runs of another build (e.g. the previous commit's).

usage: scripts/given_calibration.py [--exe build/jointkin] [--before EXE] [--seeds 20]
       [--motions chair,gait,cycling] [--grades good,consumer] [--work DIR]
"""
import argparse, json, os, subprocess, tempfile
from concurrent.futures import ThreadPoolExecutor
import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def rms_error(est_csv, truth, mask):
    e = np.genfromtxt(est_csv, delimiter=',', names=True)
    qe = np.stack([e['q_' + c] for c in 'wxyz'], 1)
    d = np.abs(np.sum(qe[mask] * truth[mask], 1)).clip(0, 1)
    return float(np.sqrt(np.mean((2 * np.degrees(np.arccos(d))) ** 2)))


def trial(args, exes, motion, grade, seed):
    pre = os.path.join(args.work, f'{motion}_{grade}_{seed}')
    if not os.path.exists(pre + '.json'):
        subprocess.run([args.exe, '-q', 'simulate', motion, '--vary', '--seed', str(seed),
                        '--grade', grade, '--duration', '180', '-o', pre], check=True)
    meta = json.load(open(pre + '.json'))
    tr = np.genfromtxt(pre + '_truth.csv', delimiter=',', names=True)
    truth = np.stack([tr['q_' + c] for c in 'wxyz'], 1)
    # From 20 s after the still start: the online start-up buffers 20 s.
    mask = tr['t'] >= meta['static_s'] + 20
    given = []
    for k in ('r1', 'r2', 'acc_bias1', 'acc_bias2'):
        given += ['--' + k.replace('_', '-'), ','.join(repr(x) for x in meta[k])]
    out = {}
    for name, exe in exes:
        for mode in ('offline', 'online'):
            csv = f'{pre}_{name}_{mode}.csv'
            if mode == 'offline':
                r = subprocess.run([exe, '-q', 'filter', pre + '.csv', '-o', csv] + given,
                                   capture_output=True)
            else:
                with open(pre + '.csv', 'rb') as i, open(csv, 'wb') as o:
                    r = subprocess.run([exe, '-q', 'filter', '--online'] + given, stdin=i,
                                       stdout=o, stderr=subprocess.PIPE)
            out[(name, mode)] = rms_error(csv, truth, mask) if r.returncode == 0 else float('nan')
    return (motion, grade), out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--exe', default=os.path.join(ROOT, 'build', 'jointkin'))
    ap.add_argument('--before')
    ap.add_argument('--seeds', type=int, default=20)
    ap.add_argument('--motions', default='chair,gait,cycling')
    ap.add_argument('--grades', default='good,consumer')
    ap.add_argument('--work')
    ap.add_argument('--jobs', type=int, default=2)
    args = ap.parse_args()
    args.work = args.work or tempfile.mkdtemp(prefix='jk_given_')
    os.makedirs(args.work, exist_ok=True)
    exes = ([('before', args.before)] if args.before else []) + [('now', args.exe)]
    jobs = [(m, g, s) for m in args.motions.split(',') for g in args.grades.split(',')
            for s in range(1, args.seeds + 1)]
    with ThreadPoolExecutor(args.jobs) as ex:
        results = list(ex.map(lambda j: trial(args, exes, *j), jobs))
    cols = [(n, m) for n, _ in exes for m in ('offline', 'online')]
    print('| motion | grade | seeds | ' + ' | '.join(f'{n} {m} ° med / p90 / max' for n, m in cols)
          + ' | failed |')
    print('|---|---|---|' + '---|' * len(cols) + '---|')
    for m in args.motions.split(','):
        for g in args.grades.split(','):
            rows = [r for key, r in results if key == (m, g)]
            cells, failed = [], 0
            for c in cols:
                v = np.array([r[c] for r in rows])
                failed += int(np.isnan(v).sum())
                cells.append(f'{np.nanmedian(v):.3f} / {np.nanpercentile(v, 90):.3f} / '
                             f'{np.nanmax(v):.3f}')
            print(f'| {m} | {g} | {len(rows)} | ' + ' | '.join(cells) + f' | {failed} |')


if __name__ == '__main__':
    main()
