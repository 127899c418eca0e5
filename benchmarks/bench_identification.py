"""Dynamic identification: the regressor against the inverse-dynamics pipeline, and a
whole identification of a 10,000-sample log (docs/identification.md).

Usage: python benchmarks/bench_identification.py [--samples 10000] [--repeat 3] [--json FILE]

On the 3-RRR (redundant set A1, A2, A3), along a periodic joint motion of --samples
samples (3 harmonics, 10 s):

- ``regressor(robot, motion, "redundant")`` (Pinocchio's joint torque regressor per
  sample, friction columns, the loop projection) against the yardstick
  ``inverse_dynamics(robot, motion, "min-norm", actuation="redundant")`` on the same
  samples, same process, alternating, --repeat times: median and spread (min-max) of
  each, and the ratio of the medians. Target (issue 21): at most 10x.
- ``identify(robot, LOG)`` end to end (read, kinematics of every joint, base
  parameters from random samples, regressor, excitation check, OLS + WLS) on two
  10,000-sample logs: an inverse-dynamics output folder (rates and accelerations given)
  and a positions-only CSV at 1 kHz (filtering at 10 Hz, differentiation, decimation).
  The joint reach cache is emptied before each run. Target: at most 5 s.
- at the door, on the inverse-dynamics folder: ``main(["identify", ...])`` in this
  process (the command's own parsing, identification and files: parameters.csv,
  friction.csv, summary.json, robot/), without and with the two figures, and
  ``parallel-dyn identify --no-plots`` as a new process (``python -m parallel_dyn``:
  imports included), --repeat times each.

Every identification run is followed by the yardstick (the inverse dynamics above) in
the same process, so the load the shared machine was under at that moment is in the
table: ``identify / yardstick`` is the figure that does not depend on it.

Prints a Markdown table and the load average (this machine's two cores are shared:
compare ratios, not absolute times).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout

import parallel_dyn as pd  # noqa: E402
from parallel_dyn.identification import base as base_mod  # noqa: E402
from parallel_dyn.identification.excite import closed_motion, fourier  # noqa: E402
from parallel_dyn.identification.regressor import regressor  # noqa: E402
from parallel_dyn.report.tables import write_csv, write_inverse_dynamics  # noqa: E402

REGRESSOR_TARGET = 10.0
IDENTIFY_TARGET_S = 5.0


def motion_of(robot, n: int):
    joints = robot.actuation("non_redundant")
    q_home, reach = base_mod.cached_joint_reach(robot, joints)
    bound = 0.5 * np.minimum(reach.minus, reach.plus) / 9
    rng = np.random.default_rng(0)
    a, b = (rng.uniform(-1, 1, (len(joints), 3)) * bound[:, None] for _ in range(2))
    t = np.arange(n) * (10.0 / n)
    return closed_motion(robot, t, *fourier(t, reach.home, a, b, 0.5), joints, q_home)


def timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def stats(xs) -> dict:
    return {"median": float(np.median(xs)), "min": float(np.min(xs)), "max": float(np.max(xs))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=10_000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", help="write the figures to this file")
    args = ap.parse_args(argv)
    robot = pd.load_robot("3rrr")
    motion = motion_of(robot, args.samples)
    reg_t, id_t = [], []
    for _ in range(args.repeat):
        reg_t.append(timed(lambda: regressor(robot, motion, "redundant")))
        id_t.append(timed(lambda: pd.inverse_dynamics(robot, motion, "min-norm",
                                                      actuation="redundant")))
    ratio = float(np.median(reg_t) / np.median(id_t))
    res = pd.inverse_dynamics(robot, motion, "min-norm", actuation="redundant")
    ident = {}
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "id"
        write_inverse_dynamics(res, folder, plots=False, robot=robot)
        iq = [robot.model.joints[robot.joint_id(j)].idx_q for j in res.actuated]
        csv = Path(tmp) / "log.csv"
        t = np.arange(args.samples) * 1e-3           # the same motion, logged at 1 kHz
        write_csv(csv, ["t"] + [f"{j}_q" for j in res.actuated] + [f"tau_{j}" for j in res.actuated],
                  np.column_stack([t, motion.q[:, iq], res.tau]))
        yard = lambda: pd.inverse_dynamics(robot, motion, "min-norm",  # noqa: E731
                                           actuation="redundant")
        ratios = {}

        def measure(label, fn):
            times, ys = [], []
            for k in range(args.repeat):
                base_mod._REACH.clear()
                times.append(timed(lambda: fn(k)))
                ys.append(timed(yard))
            ident[label] = stats(times)
            ratios[label] = stats(np.array(times) / np.array(ys))
        for label, src in (("inverse-dynamics folder (rates given)", folder),
                           ("positions-only CSV at 1 kHz (filtered, decimated)", csv)):
            measure(label, lambda k: pd.identify(robot, src))
        from parallel_dyn.cli import main as cli_main
        import contextlib
        import io

        def in_process(k, plots):
            with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
                assert cli_main(["identify", "3rrr", "--data", str(folder), "-o",
                                 str(Path(tmp) / f"cli{k}{plots}")]
                                + ([] if plots else ["--no-plots"])) == 0
        measure("`main(['identify', ..., '--no-plots'])` in this process, folder log",
                lambda k: in_process(k, False))
        measure("`main(['identify', ...])` in this process with the two figures, folder log",
                lambda k: in_process(k, True))
        import subprocess
        env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
        measure("`parallel-dyn identify --no-plots` as a new process (imports included), "
                "folder log",
                lambda k: subprocess.run([sys.executable, "-m", "parallel_dyn", "identify",
                                          "3rrr", "--data", str(folder), "-o",
                                          str(Path(tmp) / f"proc{k}"), "--json",
                                          "--no-plots"],
                                         check=True, env=env, stdout=subprocess.DEVNULL))
    load = os.getloadavg()
    out = {"samples": args.samples, "regressor_s": stats(reg_t), "inverse_dynamics_s": stats(id_t),
           "regressor_over_inverse_dynamics": ratio, "identify_s": ident,
           "identify_over_yardstick": ratios,
           "load_average": list(load)}
    print(f"3-RRR, {args.samples} samples, {args.repeat} repeats (median, min-max) "
          f"[load average {load[0]:.1f} {load[1]:.1f} {load[2]:.1f} on {os.cpu_count()} cores]\n")
    print("| what | time [s] | target |\n|---|---|---|")
    r, i = out["regressor_s"], out["inverse_dynamics_s"]
    print(f"| regressor (redundant set) | {r['median']:.3f} ({r['min']:.3f}-{r['max']:.3f}) | |")
    print(f"| yardstick: inverse_dynamics min-norm | {i['median']:.3f} ({i['min']:.3f}-{i['max']:.3f}) | |")
    print(f"| ratio regressor / inverse dynamics | {ratio:.2f} | <= {REGRESSOR_TARGET:g} "
          f"({'met' if ratio <= REGRESSOR_TARGET else 'MISSED'}) |")
    for label, s in ident.items():
        q = ratios[label]
        print(f"| identify, {label} | {s['median']:.2f} ({s['min']:.2f}-{s['max']:.2f}); "
              f"{q['median']:.2f} ({q['min']:.2f}-{q['max']:.2f}) yardsticks | "
              f"<= {IDENTIFY_TARGET_S:g} s ({'met' if s['median'] <= IDENTIFY_TARGET_S else 'MISSED'}) |")
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
