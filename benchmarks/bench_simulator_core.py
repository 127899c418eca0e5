"""The simulator's compiled loop against its Python loop and against MuJoCo, same run.

Usage: python3 benchmarks/bench_simulator_core.py [--steps 1e-4,5e-4] [--repeat 5]
                                                  [--quick] [--json FILE]

Workload: the paper's check, the minimum-force torques of the reference spiral
(1000 samples, 0.5 s) replayed open loop on the 3-RRR from the planned start.

(a) Microseconds per RK4 step at the same step h, the configurations interleaved
    in every repeat, best of --repeat, wall and CPU time (time.process_time):
    - ours, compiled loop (C++, src/simulator.cpp: RK4, KKT, projection, the torque
      spline; nothing recorded);
    - ours, Python loop (ClosedLoopSimulator.step, as bench_simulation.py times it);
    - MuJoCo RK4 stepping a replay from Python (ctrl from the same spline at each step's
      midpoint, then mj_step), and MuJoCo RK4 alone (mj_step(m, d, nstep), ctrl held:
      MuJoCo's step without any Python per step);
    and the largest loop residual max |phi| (our measure, both engines) of the
    recorded replay. Target (issue 10): our step at most MuJoCo's RK4 step, with the
    loop residual at most 1e-12 m. Judged against MuJoCo's step alone (the stricter).
(b) Work-precision: the whole 0.5 s replay, stepping loop only (best of --repeat),
    and the largest end-effector error against the plan at the records (every step's
    end, at the plan's samples). Ours (compiled) at steps that divide the table's
    interval grid; MuJoCo with the Euler, implicitfast and RK4 integrators x steps x
    solver tolerances (opt.tolerance; solref time constant 2h, the stiffest MuJoCo
    accepts), ctrl precomputed per step (the cheapest replay from Python). Target:
    the cheapest of ours within 1e-6 mm of the plan costs less wall time than the
    cheapest MuJoCo configuration within 1e-3 mm.

The load average is printed: the machine has 2 cores shared with other work.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np

from parallel_dyn.dynamics.pipeline import inverse_dynamics
from parallel_dyn.importers import load_robot
from parallel_dyn.simulation.compiled_loop import CompiledLoop
from parallel_dyn.simulation.engine import ClosedLoopSimulator
from parallel_dyn.simulation.torques import TorqueTable
from parallel_dyn.trajectories.base import reference_spiral

OURS_TARGET = 1e-9      # [m]: 1e-6 mm
MUJOCO_TARGET = 1e-6    # [m]: 1e-3 mm
LOOP_TARGET = 1e-12     # [m]


def timed(fn):
    """(wall seconds, CPU seconds) of one call."""
    w, c = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - w, time.process_time() - c


class Best:
    """Best wall and CPU time per configuration over the repeats."""

    def __init__(self):
        self.wall, self.cpu = {}, {}

    def add(self, name, wc):
        self.wall[name] = min(self.wall.get(name, np.inf), wc[0])
        self.cpu[name] = min(self.cpu.get(name, np.inf), wc[1])


def compiled_replay(robot, table, q0, v0, h, T):
    sim = ClosedLoopSimulator(robot, table.joints, compiled=True)
    q, v = sim.check_start(q0, v0)
    loop = CompiledLoop(sim)
    times = np.array([0.0, T])

    def run():
        _, _, st = loop.run(table, q, v, times, h)
        assert st["code"] == 0, st
    return run, int(round(T / h))


def python_replay(robot, table, q0, v0, h, T):
    sim = ClosedLoopSimulator(robot, table.joints, compiled=False)
    q, v = sim.check_start(q0, v0)
    n = int(round(T / h))

    def run():
        qq, vv = q, v
        for k in range(n):
            qq, vv = sim.step(qq, vv, k * h, h, table)
    return run, n


def mujoco_model(robot, q0, v0, h, integrator, tolerance=None):
    import mujoco

    from parallel_dyn.simulation.mujoco_engine import MujocoSimulator
    sim = MujocoSimulator(robot, actuation="redundant", integrator=integrator, dt=h)
    m, d = sim.model, sim.data
    m.opt.timestep = h
    m.eq_solref[:, 0] = 2 * h
    if tolerance is not None:
        m.opt.tolerance = tolerance
    mujoco.mj_resetData(m, d)
    sim.set_state(q0, v0)
    mujoco.mj_forward(m, d)
    start = mujoco.MjData(m)
    mujoco.mj_copyData(start, m, d)
    return sim, start


def mujoco_replay(robot, table, q0, v0, h, T, integrator, *, tolerance=None, held=False,
                  precomputed=False):
    """The timed MuJoCo loop: ctrl from the spline each step (or precomputed, or held:
    one mj_step call for all steps)."""
    import mujoco
    sim, start = mujoco_model(robot, q0, v0, h, integrator, tolerance)
    m, d = sim.model, sim.data
    n = int(round(T / h))
    U = np.array([table((k + 0.5) * h) for k in range(n)])

    def reset():
        mujoco.mj_copyData(d, m, start)

    def run():
        step = mujoco.mj_step
        if held:
            d.ctrl[:] = U[0]
            step(m, d, nstep=n)
        elif precomputed:
            ctrl = d.ctrl
            for k in range(n):
                ctrl[:] = U[k]
                step(m, d)
        else:
            for k in range(n):
                d.ctrl[:] = table((k + 0.5) * h)
                step(m, d)
    return reset, run, n, sim


def mujoco_accuracy(sim, table, res, q0, v0, h, T):
    """(max end-effector error [m], max loop residual [m]) of a recorded MuJoCo replay
    (records at every step's end), or (inf, inf) when MuJoCo gives up."""
    from parallel_dyn.errors import SimulationError
    try:
        run = sim.run(table, q0, v0, t_end=T, dt=h)
    except SimulationError:
        return np.inf, np.inf
    return ee_error(run, res), run.max_loop_residual


def ee_error(run, res):
    """Largest end-effector error [m] of a recorded run against the plan, the analytic
    reference spiral at the record times (the plan between its samples too)."""
    plan = reference_spiral(t=run.t).x
    return float(np.abs(run.x - plan).max())


def ours_accuracy(robot, table, res, q0, v0, h, T):
    """(max EE error [m], max loop residual [m]) of our recorded compiled replay, or
    (inf, inf) when the run fails (drift, divergence)."""
    from parallel_dyn.errors import SimulationError
    sim = ClosedLoopSimulator(robot, table.joints, compiled=True)
    try:
        run = sim.run(table, q0, v0, t_end=T, dt=h)
    except SimulationError:
        return np.inf, np.inf
    return ee_error(run, res), run.max_loop_residual


def part_a(robot, table, res, q0, v0, steps, repeat, T):
    rows = []
    for h in steps:
        runs = {"ours, compiled loop": compiled_replay(robot, table, q0, v0, h, T),
                "ours, Python loop": python_replay(robot, table, q0, v0, h, T)}
        mj = {"MuJoCo RK4, replay from Python": mujoco_replay(robot, table, q0, v0, h, T, "RK4"),
              "MuJoCo RK4 step alone": mujoco_replay(robot, table, q0, v0, h, T, "RK4",
                                                     held=True)}
        best = Best()
        for _ in range(repeat):
            for name, (fn, _) in runs.items():
                best.add(name, timed(fn))
            for name, (reset, fn, _, _) in mj.items():
                reset()
                best.add(name, timed(fn))
        ours_ee, ours_loop = ours_accuracy(robot, table, res, q0, v0, h, T)
        mj_sim = mj["MuJoCo RK4, replay from Python"][3]
        mj_ee, mj_loop = mujoco_accuracy(mj_sim, table, res, q0, v0, h, T)
        n = int(round(T / h))
        for name in list(runs) + list(mj):
            ours = name.startswith("ours")
            rows.append({"h_s": h, "config": name, "steps": n,
                         "us_per_step": 1e6 * best.wall[name] / n,
                         "us_per_step_cpu": 1e6 * best.cpu[name] / n,
                         "max_ee_error_m": ours_ee if ours else mj_ee,
                         "max_loop_residual": ours_loop if ours else mj_loop})
    return rows


def part_b(robot, table, res, q0, v0, repeat, T, quick):
    ours_steps = [5e-4, 1e-3, 1.5e-3, 2e-3, 2.25e-3, 2.5e-3, 5e-3]
    mj_steps = ([1e-4, 2e-4, 5e-4, 1e-3, 1.25e-3, 1.5e-3, 2e-3] if not quick
                else [1e-4, 5e-4, 1e-3, 1.25e-3])
    tolerances = [1e-8, 1e-6, 1e-4] if not quick else [1e-8, 1e-4]
    rows = []
    for h in ours_steps:
        fn, n = compiled_replay(robot, table, q0, v0, h, T)
        ee, loop = ours_accuracy(robot, table, res, q0, v0, h, T)
        if not np.isfinite(ee):
            rows.append({"engine": "ours", "config": "compiled RK4", "h_s": h, "steps": n,
                         "replay_ms": np.nan, "replay_ms_cpu": np.nan, "max_ee_error_m": ee,
                         "max_loop_residual": loop})
            continue
        best = Best()
        for _ in range(repeat):
            best.add("x", timed(fn))
        rows.append({"engine": "ours", "config": "compiled RK4", "h_s": h, "steps": n,
                     "replay_ms": 1e3 * best.wall["x"], "replay_ms_cpu": 1e3 * best.cpu["x"],
                     "max_ee_error_m": ee, "max_loop_residual": loop})
    for integrator in ("Euler", "implicitfast", "RK4"):
        for h in mj_steps:
            for tol in tolerances:
                reset, fn, n, sim = mujoco_replay(robot, table, q0, v0, h, T, integrator,
                                                  tolerance=tol, precomputed=True)
                ee, loop = mujoco_accuracy(sim, table, res, q0, v0, h, T)
                best = Best()
                for _ in range(repeat if ee <= MUJOCO_TARGET else 1):
                    reset()
                    best.add("x", timed(fn))
                rows.append({"engine": "mujoco", "config": f"{integrator}, tol {tol:g}",
                             "h_s": h, "steps": n, "replay_ms": 1e3 * best.wall["x"],
                             "replay_ms_cpu": 1e3 * best.cpu["x"], "max_ee_error_m": ee,
                             "max_loop_residual": loop})
    return rows


def cheapest(rows, engine, target):
    """The configuration of ``engine`` within ``target`` with the least CPU time (steadier
    than wall time on a shared machine; the two agree on a quiet one)."""
    ok = [r for r in rows if r["engine"] == engine and r["max_ee_error_m"] <= target]
    return min(ok, key=lambda r: r["replay_ms_cpu"]) if ok else None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", default="1e-4,5e-4", help="step lengths of part (a) [s]")
    ap.add_argument("--repeat", type=int, default=5, help="timed runs per configuration")
    ap.add_argument("--quick", action="store_true", help="fewer MuJoCo configurations in (b)")
    ap.add_argument("--json", help="write the results to this JSON file")
    args = ap.parse_args(argv)
    steps = [float(s) for s in args.steps.split(",")]

    robot = load_robot("3rrr")
    res = inverse_dynamics(robot, reference_spiral(1000), "min-force")
    table = TorqueTable(res.t, res.tau, res.actuated)
    q0, v0 = res.motion.q[0], res.motion.v[0]
    T = float(res.t[-1])
    a = part_a(robot, table, res, q0, v0, steps, args.repeat, T)
    b = part_b(robot, table, res, q0, v0, args.repeat, T, args.quick)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")

    print(f"# Simulator core: 3-RRR, min-force spiral replay (0.5 s), best of {args.repeat}\n")
    print(f"{platform.processor() or platform.machine()}, Python {platform.python_version()}, "
          f"load average (1 min) at the end: {load:.1f} on {os.cpu_count()} cores\n")
    print("## (a) One RK4 step, same robot, same step, same run\n")
    print("| h [s] | configuration | us/step wall | us/step CPU | max EE error [mm] | "
          "max loop residual [m] |")
    print("|---|---|---|---|---|---|")
    for r in a:
        print(f"| {r['h_s']:g} | {r['config']} | {r['us_per_step']:.1f} | "
              f"{r['us_per_step_cpu']:.1f} | {r['max_ee_error_m'] * 1e3:.2e} | "
              f"{r['max_loop_residual']:.2e} |")
    verdicts = []
    print()
    for h in steps:
        at = {r["config"]: r for r in a if r["h_s"] == h}
        ours = at["ours, compiled loop"]
        for ref in ("MuJoCo RK4 step alone", "MuJoCo RK4, replay from Python"):
            mj = at[ref]
            ratio, ratio_cpu = (ours["us_per_step"] / mj["us_per_step"],
                                ours["us_per_step_cpu"] / mj["us_per_step_cpu"])
            met = ratio_cpu <= 1.0 and ours["max_loop_residual"] <= LOOP_TARGET
            if ref == "MuJoCo RK4 step alone":
                verdicts.append((f"(a) h = {h:g} s: our step <= MuJoCo's RK4 step, loop <= 1e-12 m",
                                 met))
            print(f"- h = {h:g} s: ours / {ref} = {ratio:.2f} wall, {ratio_cpu:.2f} CPU; "
                  f"our loop residual {ours['max_loop_residual']:.1e} m; ours / Python loop "
                  f"= 1/{at['ours, Python loop']['us_per_step_cpu'] / ours['us_per_step_cpu']:.1f}"
                  " CPU")
    print("\n## (b) Work-precision: the 0.5 s replay\n")
    print("| engine | configuration | h [s] | steps | replay wall [ms] | replay CPU [ms] | "
          "max EE error [mm] | max loop residual [m] |")
    print("|---|---|---|---|---|---|---|---|")
    for r in b:
        print(f"| {r['engine']} | {r['config']} | {r['h_s']:g} | {r['steps']} | "
              f"{r['replay_ms']:.2f} | {r['replay_ms_cpu']:.2f} | "
              f"{r['max_ee_error_m'] * 1e3:.2e} | {r['max_loop_residual']:.2e} |")
    ours, mj = cheapest(b, "ours", OURS_TARGET), cheapest(b, "mujoco", MUJOCO_TARGET)
    print()
    if ours:
        print(f"- cheapest of ours within 1e-6 mm: h = {ours['h_s']:g} s, "
              f"{ours['replay_ms']:.2f} ms wall ({ours['replay_ms_cpu']:.2f} CPU), "
              f"error {ours['max_ee_error_m'] * 1e3:.1e} mm")
    if mj:
        print(f"- cheapest MuJoCo within 1e-3 mm: {mj['config']}, h = {mj['h_s']:g} s, "
              f"{mj['replay_ms']:.2f} ms wall ({mj['replay_ms_cpu']:.2f} CPU), "
              f"error {mj['max_ee_error_m'] * 1e3:.1e} mm")
    met_b = bool(ours and (mj is None or (ours["replay_ms"] < mj["replay_ms"]
                                           and ours["replay_ms_cpu"] < mj["replay_ms_cpu"])))
    if ours and mj:
        print(f"- MuJoCo / ours: {mj['replay_ms'] / ours['replay_ms']:.2f} wall, "
              f"{mj['replay_ms_cpu'] / ours['replay_ms_cpu']:.2f} CPU")
    verdicts.append(("(b) ours within 1e-6 mm cheaper (wall and CPU) than MuJoCo within "
                     "1e-3 mm", met_b))
    print("\n## Targets\n")
    for what, ok in verdicts:
        print(f"- {what}: **{'met' if ok else 'not met'}**")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"per_step": a, "work_precision": b, "repeat": args.repeat,
                       "load_average": load, "cheapest_ours": ours, "cheapest_mujoco": mj,
                       "targets": [{"target": w, "met": ok} for w, ok in verdicts]},
                      fh, indent=2, default=float)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
