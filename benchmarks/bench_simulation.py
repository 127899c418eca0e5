"""Microseconds per simulation step: our simulator vs MuJoCo, same robot, same step.

Usage: python benchmarks/bench_simulation.py [--steps 1e-4,5e-4] [--repeat 3] [--json FILE]

The workload is the paper's check: the minimum-force torques of the reference
spiral (1000 samples, 0.5 s) replayed open loop on the 3-RRR from the planned start.
For every step length h and every engine configuration:

- timed pass: the stepping loop alone (the Python loop's ``ClosedLoopSimulator.step``;
  the compiled loop, the default of RK4/KKT runs, is timed by
  bench_simulator_core.py), nothing recorded, best of --repeat runs
  (each timed by ``parallel_dyn.studies.bench.stages.best_of``, the timer of every benchmark),
  the configurations interleaved so that they share the machine's load. Each step
  includes what a replay needs: the torque interpolation (cubic spline), and for
  MuJoCo the ``ctrl`` write;
- untimed pass: the same replay through ``simulate`` with recording, for the
  largest loop residual max |phi| (our measure, applied to both engines' states)
  and the largest end-effector error against the plan.

Configurations: ours with the RK4 or AB4 integrator and the 'kkt' (our K, gamma) or
'rigid' (Pinocchio's constraintDynamics) dynamics; MuJoCo with its RK4 and Euler
integrators (stiff equality constraints, solref time constant 2h).

Targets (issue 3): a step of ours costs at most 3x a MuJoCo step while holding the
loop 1000x tighter. The report gives both ratios for each pair, and the cost of
the whole 0.5 s replay at each configuration's step, since the engines reach
very different accuracies at the same step.
"""
from __future__ import annotations

import argparse
import json
import platform

import numpy as np

from parallel_dyn.importers import load_robot
from parallel_dyn.simulation.engine import ClosedLoopSimulator
from parallel_dyn.simulation.simulate import simulate
from parallel_dyn.simulation.torques import TorqueTable
from parallel_dyn.studies.bench.stages import best_of
from parallel_dyn.dynamics.pipeline import inverse_dynamics
from parallel_dyn.trajectories.base import reference_spiral

OURS = [("rk4", "kkt"), ("rk4", "rigid"), ("ab4", "kkt"), ("ab4", "rigid")]
MUJOCO = ["RK4", "Euler"]


def ours_loop(robot, table, q0, v0, h, method, dynamics):
    """Timed stepping loop of our simulator; returns seconds."""
    sim = ClosedLoopSimulator(robot, table.joints, method=method, dynamics=dynamics)
    q, v = sim.check_start(q0, v0)
    n = int(round(table.t_end / h))
    sim._count = 0

    def loop():
        qq, vv, t = q, v, 0.0
        for k in range(n):
            qq, vv = sim.step(qq, vv, t, h, table)
            t = (k + 1) * h
    return best_of(loop, 1)[0], n


def mujoco_loop(robot, table, q0, v0, h, integrator):
    """Timed stepping loop of MuJoCo (ctrl from the same spline at mid-step); seconds."""
    import mujoco

    from parallel_dyn.simulation.mujoco_engine import MujocoSimulator
    sim = MujocoSimulator(robot, actuation="redundant", integrator=integrator, dt=h)
    m, d = sim.model, sim.data
    m.opt.timestep = h
    m.eq_solref[:, 0] = 2 * h
    mujoco.mj_resetData(m, d)
    sim.set_state(q0, v0)
    mujoco.mj_forward(m, d)
    n = int(round(table.t_end / h))
    step = mujoco.mj_step

    def loop():
        for k in range(n):
            d.ctrl[:] = table((k + 0.5) * h)
            step(m, d)
    return best_of(loop, 1)[0], n


def accuracy(robot, table, res, engine, h, **options):
    run = simulate(robot, table, q0=res.motion.q[0], v0=res.motion.v[0], engine=engine,
                   actuation="redundant", dt=h, t_out=table.t, **options)
    return float(np.abs(run.x - res.motion.x).max()), run.max_loop_residual


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", default="1e-4,5e-4", help="comma-separated step lengths [s]")
    ap.add_argument("--repeat", type=int, default=3, help="timed runs per configuration (best kept)")
    ap.add_argument("--json", help="write the results to this JSON file")
    args = ap.parse_args(argv)
    steps = [float(s) for s in args.steps.split(",")]

    robot = load_robot("3rrr")
    res = inverse_dynamics(robot, reference_spiral(1000), "min-force")
    table = TorqueTable(res.t, res.tau, res.actuated)
    q0, v0 = res.motion.q[0], res.motion.v[0]
    configs = [("pinocchio", f"{m}/{d}", dict(method=m, dynamics=d)) for m, d in OURS] + \
              [("mujoco", f"MuJoCo {i}", dict(integrator=i)) for i in MUJOCO]
    rows = []
    for h in steps:
        best = {name: np.inf for _, name, _ in configs}
        nsteps = {}
        for _ in range(args.repeat):
            for engine, name, opt in configs:
                if engine == "pinocchio":
                    sec, n = ours_loop(robot, table, q0, v0, h, opt["method"], opt["dynamics"])
                else:
                    sec, n = mujoco_loop(robot, table, q0, v0, h, opt["integrator"])
                best[name] = min(best[name], sec)
                nsteps[name] = n
        for engine, name, opt in configs:
            ee, loop = accuracy(robot, table, res, engine, h, **opt)
            rows.append({"h_s": h, "engine": engine, "config": name, "steps": nsteps[name],
                         "us_per_step": 1e6 * best[name] / nsteps[name],
                         "replay_ms": 1e3 * best[name], "max_ee_error_m": ee,
                         "max_loop_residual": loop})

    print(f"# Simulation step: ours vs MuJoCo (3-RRR, min-force spiral, best of {args.repeat})\n")
    print(f"{platform.processor() or platform.machine()}, Python {platform.python_version()}\n")
    print("| h [s] | engine | us/step | 0.5 s replay [ms] | max EE error [mm] | max loop residual [m] |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['h_s']:g} | {r['config']} | {r['us_per_step']:.1f} | {r['replay_ms']:.1f} | "
              f"{r['max_ee_error_m'] * 1e3:.2e} | {r['max_loop_residual']:.2e} |")
    print("\nRatios at the same step (ours / MuJoCo): cost, and how much tighter ours holds "
          "the loop (MuJoCo residual / ours).\n")
    print("| h [s] | ours | vs | cost ratio | loop tighter by | meets (<=3x, >=1000x) |")
    print("|---|---|---|---|---|---|")
    ratios = []
    for h in steps:
        at = [r for r in rows if r["h_s"] == h]
        for o in (r for r in at if r["engine"] == "pinocchio"):
            for mj in (r for r in at if r["engine"] == "mujoco"):
                cost = o["us_per_step"] / mj["us_per_step"]
                tight = mj["max_loop_residual"] / max(o["max_loop_residual"], 1e-300)
                ok = cost <= 3 and tight >= 1000
                ratios.append({"h_s": h, "ours": o["config"], "mujoco": mj["config"],
                               "cost_ratio": cost, "loop_tighter_by": tight, "meets": ok})
                print(f"| {h:g} | {o['config']} | {mj['config']} | {cost:.2f} | {tight:.1e} | "
                      f"{'yes' if ok else 'no'} |")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"rows": rows, "ratios": ratios, "repeat": args.repeat}, fh, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
