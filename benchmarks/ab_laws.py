"""A/B timing of the control laws: this tree against a git revision, in one process.

On this noisy VM two runs minutes apart differ by up to 1.5x, so a speed change is measured
by timing both versions in the same process, alternating blocks of calls, and reading the
median of the per-round ratios. The revision's ``robot_control_py`` is exported with
``git archive`` into a temporary folder as ``robot_control_py_base``; both versions get the
laws, gains and states of section 1 (``compute._laws``), and their torques are compared
first (a speed change should not change the output).

    .venv/bin/python benchmarks/ab_laws.py                     # against HEAD
    .venv/bin/python benchmarks/ab_laws.py --base 63542c0 --laws osc,impedance --rounds 60
"""

import argparse
import gc
import importlib
import io
import os
import re
import subprocess
import sys
import tarfile
import tempfile
import time

import numpy as np

from common import ROOT
import compute

BASE_PKG = 'robot_control_py_base'
PKG_DIR = 'src/robot_control_py/robot_control_py'


def export_base(rev, dest):
    """Write ``rev``'s robot_control_py into ``dest/robot_control_py_base``; return dest."""
    tar = subprocess.run(['git', '-C', ROOT, 'archive', '--format=tar', rev, PKG_DIR],
                         capture_output=True, check=True).stdout
    with tarfile.open(fileobj=io.BytesIO(tar)) as tf:
        tf.extractall(dest, filter='data')
    src = os.path.join(dest, PKG_DIR)
    target = os.path.join(dest, BASE_PKG)
    os.rename(src, target)
    pattern = re.compile(r'\brobot_control_py\b(?=[.\s])')
    for folder, _, files in os.walk(target):
        for name in files:
            if name.endswith('.py'):
                path = os.path.join(folder, name)
                with open(path) as fh:
                    text = fh.read()
                with open(path, 'w') as fh:
                    fh.write(pattern.sub(BASE_PKG, text))
    return dest


def _calls(entry, states, start):
    """Bound ``update`` calls of one law: fn(k, state)."""
    law, ref, wrench = entry

    def call(k, s):
        law.update((start[0] + k) * 1e-3, s, ref, wrench)
    return call


def compare_outputs(old, new, states, steps=50):
    """Max |tau_new - tau_old| over ``steps`` cycles from the same start."""
    (lo, ro, wo), (ln, rn, wn) = old, new
    lo.reset(states[0])
    ln.reset(states[0])
    worst = 0.0
    for k in range(1, steps):
        a = lo.update(k * 1e-3, states[k], ro, wo)
        b = ln.update(k * 1e-3, states[k], rn, wn)
        worst = max(worst, float(np.max(np.abs(np.asarray(a) - np.asarray(b)))))
    return worst


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--base', default='HEAD', help='git revision to compare with (HEAD)')
    ap.add_argument('--laws', default='osc,impedance,task_space_id,force,hybrid,'
                    'computed_torque,joint_pid',
                    help='comma-separated prefixes of the section-1 law names')
    ap.add_argument('--rounds', type=int, default=30, help='alternations (default 30)')
    ap.add_argument('--block', type=int, default=200, help='calls per block (default 200)')
    args = ap.parse_args(argv)

    tmp = tempfile.TemporaryDirectory(prefix='ab_laws_')
    sys.path.insert(0, export_base(args.base, tmp.name))
    from robot_control_py.model import load_robot
    load_base = importlib.import_module(f'{BASE_PKG}.model').load_robot
    robot, robot_base = load_robot('panda'), load_base('panda')
    states = compute._states(robot, 256, np.random.default_rng(1))
    new_laws, _ = compute._laws(robot)
    old_laws, _ = compute._laws(robot_base, pkg=BASE_PKG)
    old_by_name = {name: factory for name, _, factory in old_laws}
    wanted = [w.strip() for w in args.laws.split(',') if w.strip()]
    pairs = []
    for name, _, factory in new_laws:
        if name in old_by_name and any(name.startswith(w) for w in wanted):
            old, new = old_by_name[name](), factory()
            diff = compare_outputs(old, new, states)
            for law in (old[0], new[0]):
                law.reset(states[0])
            pairs.append((name, old, new, diff))
    if not pairs:
        print(f'no law of {wanted} exists in both versions')
        return 2
    print(f'{args.base} (base) against the working tree: {len(pairs)} laws, {args.rounds} '
          f'rounds of {args.block} calls each, alternating')
    ratios = {name: [] for name, *_ in pairs}
    medians = {name: ([], []) for name, *_ in pairs}
    clocks = {name: [1] for name, *_ in pairs}
    gc.disable()
    try:
        for r in range(args.rounds):
            for name, old, new, _ in pairs:
                start = clocks[name]
                order = (old, new) if r % 2 == 0 else (new, old)
                got = {}
                for entry in order:
                    ns = compute._time_calls(_calls(entry, states, start),
                                             states[(r * 7) % len(states):] + states,
                                             args.block)
                    start[0] += args.block
                    got[id(entry)] = float(np.median(ns)) * 1e-3
                medians[name][0].append(got[id(old)])
                medians[name][1].append(got[id(new)])
                ratios[name].append(got[id(new)] / got[id(old)])
    finally:
        gc.enable()
    print(f'\n{"law":58s} {"base us":>8s} {"new us":>8s} {"new/base":>9s} '
          f'{"(IQR)":>13s}  max |tau diff|')
    for name, _, _, diff in pairs:
        q25, q50, q75 = np.percentile(ratios[name], (25, 50, 75))
        b, n = (float(np.median(x)) for x in medians[name])
        print(f'{name:58s} {b:8.2f} {n:8.2f} {q50:9.3f} {f"[{q25:.3f}, {q75:.3f}]":>13s}  '
              f'{diff:.1e} N m')
    print(f'\n({time.strftime("%Y-%m-%d %H:%M:%S")}; ratios below 1: the working tree is '
          f'faster)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
