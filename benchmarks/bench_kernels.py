"""The compiled kernels against the Python ones and against one pin.rnea call, same run.

Usage: python benchmarks/bench_kernels.py [--samples 1000] [--large 100000] [--repeat 5]
                                          [--json FILE]

Figures (microseconds per sample, best of --repeat, 3-RRR on the reference spiral):
- yardstick: one ``pin.rnea`` call from Python (q, v, a of the spiral's motion);
- each kernel (frame placements + Jacobians, bias accelerations, RNEA + joint
  wrenches and placements), Python reference and compiled on one thread;
- the pipeline of bench_pipeline.py (kinematics, inverse dynamics, min-force,
  joint forces) with the Python kernels, the compiled kernels on one thread and on
  every core; its ratio to the yardstick (issue 10's target: at most 6x, and at most
  8 us per sample on one thread);
- scaling: the compiled pipeline's per-sample cost at --large samples over that at
  --samples (target: at most 1.3x);
- threads: the compiled kernels and the pipeline on --large samples, one thread
  against two, the kernels also into outputs allocated beforehand (the computation
  without fresh-memory page faults); and the chunked run of the CLI
  (``dynamics.chunked.inverse_dynamics_chunked``: chunks of 4096 samples after the
  positions, the singular-path measures included) on one thread and on a pool of
  two (issue 10's target: two threads at least 1.7x faster than one on 1e5 samples);
- last (it changes the process's allocator for good): the pipeline once more after
  ``kernels.retain_freed_memory()`` (glibc keeps freed memory instead of
  page-faulting it in again at the next call).
Single-thread figures also in CPU time (less sensitive to other processes than wall
time; two threads can only be judged in wall time). The load average is printed: on a 2-core machine shared with other work, figures
(two threads above all) are only meaningful when it is below about 1.
Both implementations' pipeline torques are compared (the script fails above 1e-12
relative).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np
import pinocchio as pin

from parallel_dyn import kernels
from parallel_dyn.dynamics.chunked import inverse_dynamics_chunked
from parallel_dyn.dynamics.distribution import build_problem, solve
from parallel_dyn.dynamics.inverse import closed_loop_dynamics
from parallel_dyn.importers import load_robot
from parallel_dyn.kinematics import solvers as kin
from parallel_dyn.trajectories.base import reference_spiral


CPU: dict[str, float] = {}  # CPU time of the last best_of call (all threads of the process)


def best_of(fn, repeat: int) -> tuple[float, object]:
    """Best wall time of ``repeat`` runs (and the best CPU time, in CPU["last"])."""
    best, cpu, out = np.inf, np.inf, None
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        best = min(best, time.perf_counter() - t0)
        cpu = min(cpu, time.process_time() - c0)
    CPU["last"] = cpu
    return best, out


def pipeline(robot, traj):
    act = robot.actuation("redundant")
    mo = kin.track(robot, traj)
    dy = closed_loop_dynamics(robot, mo, act)
    so = solve(build_problem(dy, "min-force", passive_joints=robot.passive_joints))
    return so.tau, dy.joint_wrenches(so.tau)[..., :3]


def with_threads(n: int, fn):
    old = os.environ.get(kernels.THREADS_ENV)
    os.environ[kernels.THREADS_ENV] = str(n)
    try:
        return fn()
    finally:
        if old is None:
            os.environ.pop(kernels.THREADS_ENV)
        else:
            os.environ[kernels.THREADS_ENV] = old


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=1000)
    ap.add_argument("--large", type=int, default=100_000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--json", help="also write the figures to this JSON file")
    args = ap.parse_args()
    compiled = kernels.compiled_or_none()
    if compiled is None:
        raise SystemExit(f"the compiled kernels are unavailable: {kernels.reason}")
    robot = load_robot("3rrr")
    model, n, rep = robot.model, args.samples, args.repeat
    traj = reference_spiral(n)
    motion = kin.track(robot, traj)
    Q, V, A = motion.q, motion.v, motion.a
    fs = robot.frame_sampler.frame_ids
    jids = [robot.joint_id(j) for j in robot.passive_joints]
    us: dict[str, float] = {}

    data = model.createData()
    t, _ = best_of(lambda: [pin.rnea(model, data, q, v, a) for q, v, a in zip(Q, V, A)], rep)
    rnea_us = us["yardstick: one pin.rnea call from Python"] = t / n * 1e6
    cpu_us: dict[str, float] = {"yardstick: one pin.rnea call from Python": CPU["last"] / n * 1e6}

    calls = {"frame placements + Jacobians": lambda k, **kw: k.frame_placements(model, Q, fs, **kw),
             "bias accelerations": lambda k, **kw: k.frame_bias(model, Q, V, fs, **kw),
             "RNEA + joint wrenches": lambda k, **kw: k.rnea(model, Q, V, A, jids, **kw)}
    for name, call in calls.items():
        t, _ = best_of(lambda: call(kernels.python), rep)
        us[f"kernel {name}, Python"] = t / n * 1e6
        cpu_us[f"kernel {name}, Python"] = CPU["last"] / n * 1e6
        t, _ = best_of(lambda: call(compiled, threads=1), rep)
        us[f"kernel {name}, compiled, 1 thread"] = t / n * 1e6
        cpu_us[f"kernel {name}, compiled, 1 thread"] = CPU["last"] / n * 1e6

    results = {}
    for label, impl, threads in (("Python kernels", "python", 1),
                                 ("compiled, 1 thread", "compiled", 1),
                                 (f"compiled, {kernels.default_threads()} threads", "compiled",
                                  kernels.default_threads())):
        old = kernels.use(impl)
        try:
            t, results[label] = with_threads(threads, lambda: best_of(lambda: pipeline(robot, traj), rep))
        finally:
            kernels.use(old)
        us[f"pipeline, {label}"] = t / n * 1e6
        if threads == 1:
            cpu_us[f"pipeline, {label}"] = CPU["last"] / n * 1e6
    tau_py = results["Python kernels"][0]
    agree = max(float(np.abs(r[0] - tau_py).max()) for r in results.values()) / float(np.abs(tau_py).max())
    if agree > 1e-12:
        raise SystemExit(f"the compiled pipeline's torques differ from the Python one's: {agree:.1e}")
    one = us["pipeline, compiled, 1 thread"]

    big = reference_spiral(args.large)
    old = kernels.use("compiled")
    try:
        t_big1, _ = with_threads(1, lambda: best_of(lambda: pipeline(robot, big), max(1, rep // 2)))
        cpu_big1 = CPU["last"]
        t_big2, _ = with_threads(2, lambda: best_of(lambda: pipeline(robot, big), max(1, rep // 2)))
        mo_big = kin.track(robot, big)
    finally:
        kernels.use(old)
    N = args.large
    us[f"pipeline, compiled, 1 thread, {N} samples"] = t_big1 / N * 1e6
    cpu_us[f"pipeline, compiled, 1 thread, {N} samples"] = cpu_big1 / N * 1e6
    us[f"pipeline, compiled, 2 threads, {N} samples"] = t_big2 / N * 1e6

    def kernel_batch(th):
        compiled.frame_placements(model, mo_big.q, fs, threads=th)
        compiled.frame_bias(model, mo_big.q, mo_big.v, fs, threads=th)
        compiled.rnea(model, mo_big.q, mo_big.v, mo_big.a, jids, threads=th)
    t_k1, _ = best_of(lambda: kernel_batch(1), rep)
    t_k2, _ = best_of(lambda: kernel_batch(2), rep)
    us[f"the three kernels, 1 thread, {N} samples"] = t_k1 / N * 1e6
    us[f"the three kernels, 2 threads, {N} samples"] = t_k2 / N * 1e6
    # the same into outputs already allocated and touched: the computation alone, without
    # the page faults of fresh NumPy arrays (which the kernel_batch figures include)
    core = compiled.core_model(model)
    F, nj = len(fs), len(jids)
    out = dict(p=np.zeros((N, F, 3)), R=np.zeros((N, F, 3, 3)), J=np.zeros((N, F, 6, model.nv)),
               acc=np.zeros((N, F, 6)), w=np.zeros((N, F, 3)), b=np.zeros((N, model.nv)),
               f=np.zeros((N, nj, 6)), Rj=np.zeros((N, nj, 3, 3)), pj=np.zeros((N, nj, 3)))
    Qb, Vb, Ab = (np.ascontiguousarray(x) for x in (mo_big.q, mo_big.v, mo_big.a))

    def kernel_compute(th):
        core.frame_placements(Qb, fs, out["p"], out["R"], out["J"], th)
        core.frame_bias(Qb, Vb, fs, out["acc"], out["w"], None, th)
        core.rnea(Qb, Vb, Ab, jids, out["b"], out["f"], out["Rj"], out["pj"], th)
    t_c1, _ = best_of(lambda: kernel_compute(1), rep)
    t_c2, _ = best_of(lambda: kernel_compute(2), rep)
    us[f"the three kernels into allocated outputs, 1 thread, {N} samples"] = t_c1 / N * 1e6
    us[f"the three kernels into allocated outputs, 2 threads, {N} samples"] = t_c2 / N * 1e6

    old = kernels.use("compiled")
    try:
        t_ch1, _ = best_of(lambda: inverse_dynamics_chunked(robot, big, "min-force", threads=1),
                           max(1, rep // 2))
        cpu_us[f"chunked run (CLI path), 1 thread, {N} samples"] = CPU["last"] / N * 1e6
        t_ch2, _ = best_of(lambda: inverse_dynamics_chunked(robot, big, "min-force", threads=2),
                           max(1, rep // 2))
        res1 = inverse_dynamics_chunked(robot, big, "min-force", threads=1)
        res2 = inverse_dynamics_chunked(robot, big, "min-force", threads=2)
        if not np.array_equal(res1.tau, res2.tau):
            raise SystemExit("the chunked run's torques differ between one and two threads")
    finally:
        kernels.use(old)
    us[f"chunked run (CLI path), 1 thread, {N} samples"] = t_ch1 / N * 1e6
    us[f"chunked run (CLI path), 2 threads, {N} samples"] = t_ch2 / N * 1e6

    # last: glibc keeps freed memory from here on (cannot be undone in this process)
    kernels.retain_freed_memory()
    old = kernels.use("compiled")
    try:
        t_ret, _ = with_threads(1, lambda: best_of(lambda: pipeline(robot, traj), rep))
    finally:
        kernels.use(old)
    us["pipeline, compiled, 1 thread, freed memory retained"] = t_ret / n * 1e6
    cpu_us["pipeline, compiled, 1 thread, freed memory retained"] = CPU["last"] / n * 1e6

    one_cpu = cpu_us["pipeline, compiled, 1 thread"]
    ratios = {
        "pipeline 1 thread / pin.rnea (target <= 6)": one / rnea_us,
        "pipeline 1 thread / pin.rnea, in CPU time": one_cpu / cpu_us[
            "yardstick: one pin.rnea call from Python"],
        "pipeline Python kernels / compiled 1 thread": us["pipeline, Python kernels"] / one,
        f"pipeline per sample, {N} / {n} samples, 1 thread (target <= 1.3)": (t_big1 / N * 1e6) / one,
        f"pipeline per sample, {N} / {n} samples, in CPU time": (cpu_big1 / N * 1e6) / one_cpu,
        f"kernels 1 thread / 2 threads on {N} samples": t_k1 / t_k2,
        f"kernels into allocated outputs, 1 / 2 threads on {N} samples": t_c1 / t_c2,
        f"pipeline 1 thread / 2 threads on {N} samples": t_big1 / t_big2,
        f"chunked run 1 thread / 2 threads on {N} samples (target >= 1.7)": t_ch1 / t_ch2,
        "pipeline, freed memory retained / pin.rnea (target <= 6)": (t_ret / n * 1e6) / rnea_us,
    }
    print(f"3-RRR, reference spiral, {n} samples (and {N}), best of {rep}; pin {pin.__version__}, "
          f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"load average (1 min) at the end: {load:.1f} on {os.cpu_count()} cores")
    print("\n| figure | us/sample (wall) | CPU us/sample |\n|---|---|---|")
    for k, v in us.items():
        c = f"{cpu_us[k]:.2f}" if k in cpu_us else ""
        print(f"| {k} | {v:.2f} | {c} |")
    print("\n| ratio | value |\n|---|---|")
    for k, v in ratios.items():
        print(f"| {k} | {v:.2f} |")
    print(f"torques of the three pipelines agree to {agree:.1e} (relative)")
    ret = us["pipeline, compiled, 1 thread, freed memory retained"]
    ret_cpu = cpu_us["pipeline, compiled, 1 thread, freed memory retained"]
    rnea_cpu = cpu_us["yardstick: one pin.rnea call from Python"]
    targets = [  # judged on wall time; the CPU figures tell a loaded machine from a slow run
        ("pipeline at most 8 us/sample on one thread", one <= 8.0,
         f"{one:.2f} us; CPU {one_cpu:.2f}"),
        ("  the same, freed memory retained", ret <= 8.0, f"{ret:.2f} us; CPU {ret_cpu:.2f}"),
        ("pipeline at most 6x one pin.rnea call", one / rnea_us <= 6.0,
         f"{one / rnea_us:.2f}x; CPU {one_cpu / rnea_cpu:.2f}x"),
        ("  the same, freed memory retained", ret / rnea_us <= 6.0,
         f"{ret / rnea_us:.2f}x; CPU {ret_cpu / rnea_cpu:.2f}x"),
        (f"per-sample cost at {N} within 1.3x of {n}", (t_big1 / N * 1e6) / one <= 1.3,
         f"{(t_big1 / N * 1e6) / one:.2f}x"),
        (f"two threads at least 1.7x one on {N} samples (chunked run)", t_ch1 / t_ch2 >= 1.7,
         f"{t_ch1 / t_ch2:.2f}x"),
    ]
    print("\ntargets (issue 10):")
    for what, ok, fig in targets:
        print(f"- {what}: {'met' if ok else 'NOT met'} ({fig})")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"samples": n, "large": N, "us_per_sample": us,
                       "cpu_us_per_sample": cpu_us, "ratios": ratios,
                       "agreement": agree, "load_average": load,
                       "targets": {w: bool(ok) for w, ok, _ in targets}}, fh, indent=2)


if __name__ == "__main__":
    main()
