"""Verify's default-step refinement and the torque table's interpolation estimate
(issue 18, part 9), and MuJoCo's torque at every RK4 stage."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from parallel_dyn.errors import SimulationError
from parallel_dyn.studies.step_refinement import refine_step, torque_interpolation_error

PLAN = np.zeros((3, 1))


def _runs(law):
    """run_at(step) whose error is law(step) (or raises where law gives None)."""
    calls = []

    def run_at(step):
        h = 0.01 if step is None else step
        calls.append(h)
        err = law(h)
        if err is None:
            raise SimulationError("too long a step", t=0.5)
        return SimpleNamespace(x=PLAN + err, max_loop_residual=0.0)
    return run_at, calls


def meets(run):
    return float(np.abs(run.x).max()) <= 1e-6


def test_a_discretisation_error_is_refined_until_it_holds():
    run_at, calls = _runs(lambda h: 1e-5 * (h / 0.01) ** 4)  # RK4-like: /16 per halving
    run, attempts = refine_step(run_at, 0.01, PLAN, meets)
    assert calls == [0.01, 0.005] and meets(run)
    assert [a["dt_s"] for a in attempts] == [0.01, 0.005]


def test_an_error_that_does_not_fall_stops_the_refinement():
    run_at, calls = _runs(lambda h: 3e-6 * (1 + h))  # the torque table's: no step removes it
    run, attempts = refine_step(run_at, 0.01, PLAN, meets)
    assert calls == [0.01, 0.005]  # one halving shows it, no more
    assert not meets(run) and attempts[1]["max_error"] < attempts[0]["max_error"]
    run_at, calls = _runs(lambda h: 3e-6 / h)  # worse with a shorter step: the first is kept
    run, _ = refine_step(run_at, 0.01, PLAN, meets)
    assert calls == [0.01, 0.005] and float(run.x.max()) == pytest.approx(3e-4)


def test_a_divergent_default_step_is_halved_and_all_failures_raise():
    run_at, calls = _runs(lambda h: None if h > 0.004 else 1e-7)
    run, attempts = refine_step(run_at, 0.01, PLAN, meets)
    assert calls == [0.01, 0.005, 0.0025] and meets(run)
    assert "too long a step" in attempts[0]["failed"]
    run_at, _ = _runs(lambda h: None)
    with pytest.raises(SimulationError, match="too long a step"):
        refine_step(run_at, 0.01, PLAN, meets)
    run_at, calls = _runs(lambda h: 1e-5)
    refine_step(run_at, 0.01, PLAN, meets, halvings=0)  # a benchmark's single replay
    assert calls == [0.01]


def test_torque_interpolation_estimate_is_zero_for_a_cubic_and_falls_as_h4():
    t = np.linspace(0.0, 1.0, 41)
    cubic = np.column_stack([1 + t - 2 * t**2 + t**3])
    assert torque_interpolation_error(t, cubic, ["A"]) < 1e-13
    est = []
    for n in (41, 81, 161):
        t = np.linspace(0.0, 1.0, n)
        tau = np.column_stack([np.sin(2 * np.pi * t) + 2.0])
        e = torque_interpolation_error(t, tau, ["A"])
        fine = np.linspace(0.0, 1.0, 20001)  # the table's true error, for comparison
        from parallel_dyn.simulation.torques import TorqueTable
        table = TorqueTable(t, tau, ["A"])
        true = max(abs(table(x)[0] - (np.sin(2 * np.pi * x) + 2.0)) for x in fine) / 3.0
        assert true / 3 <= e <= 3 * true, (n, e, true)
        est.append(e)
    assert est[0] / est[1] > 10 and est[1] / est[2] > 10  # O(h^4) or faster


def test_mujoco_takes_the_torque_at_every_rk4_stage_and_restores_the_callback():
    mujoco = pytest.importorskip("mujoco")
    from parallel_dyn.importers import load_robot
    from parallel_dyn.simulation.mujoco_engine import MujocoSimulator
    from parallel_dyn.simulation.simulate import rest_state
    from parallel_dyn.simulation.torques import TorqueFunction
    robot = load_robot("5bar")
    q0, v0 = rest_state(robot)
    seen = []
    sim = MujocoSimulator(robot, dt=1e-3)
    sim.run(TorqueFunction(lambda t: (seen.append(t), np.zeros(2))[1], sim.actuated),
            q0, v0, t0=0.0, t_end=3e-3)
    stages = np.array(seen)
    for k in range(3):  # each step's four stages: t, t + h/2 (twice), t + h
        for s in (0.0, 0.5e-3, 1e-3):
            assert np.isclose(stages, k * 1e-3 + s, atol=1e-12).any(), (k, s, seen)
    assert np.isclose(stages, 0.5e-3, atol=1e-12).sum() >= 2
    assert mujoco.get_mjcb_control() is None
    with pytest.raises(Exception, match="boom"):
        def bad(t):
            if t > 1e-3:
                raise ValueError("boom")
            return np.zeros(2)
        sim.run(TorqueFunction(bad, sim.actuated), q0, v0, t0=0.0, t_end=3e-3)
    assert mujoco.get_mjcb_control() is None
    held = MujocoSimulator(robot, dt=1e-3, torque_sampling="midpoint")
    assert "midpoint" in held.settings["torque_sampling"]
    with pytest.raises(SimulationError, match="torque_sampling"):
        MujocoSimulator(robot, integrator="Euler", torque_sampling="stages")


def test_a_divergent_default_step_of_a_real_replay_is_halved():
    """The 3-RRR on a 20-sample spiral: our default step (the 0.026 s sample interval)
    trips the drift check; verify halves it and the replay then runs."""
    import parallel_dyn as pd
    rrr = pd.load_robot("3rrr")
    report = pd.verify(rrr, pd.reference_spiral(20), "min-norm", engines=("pinocchio",),
                       id_samples=0)
    attempts = report.summary()["modes"]["min-norm"]["engines"]["pinocchio"]["step_refinement"]
    assert "failed" in attempts[0] and "max_error" in attempts[-1], attempts
    assert attempts[-1]["dt_s"] == pytest.approx(attempts[0]["dt_s"] / 2 ** (len(attempts) - 1))


def test_two_mujoco_replays_in_two_threads_equal_lone_ones():
    """The stage callback is process-wide: concurrent runs take turns, not each other's torques."""
    pytest.importorskip("mujoco")
    import threading
    from parallel_dyn.importers import load_robot
    from parallel_dyn.simulation.mujoco_engine import MujocoSimulator
    from parallel_dyn.simulation.simulate import rest_state
    from parallel_dyn.simulation.torques import TorqueFunction
    robot = load_robot("5bar")
    q0, v0 = rest_state(robot)
    sims = [MujocoSimulator(robot, dt=1e-3) for _ in range(2)]
    inputs = [TorqueFunction(lambda t, a=a: np.array([a * np.sin(40 * t), -a * t]), sims[0].actuated)
              for a in (0.3, -0.5)]
    alone = [s.run(f, q0, v0, t0=0.0, t_end=0.05).q for s, f in zip(sims, inputs)]
    out = [None, None]

    def work(i):
        out[i] = sims[i].run(inputs[i], q0, v0, t0=0.0, t_end=0.05).q
    threads = [threading.Thread(target=work, args=(i,)) for i in range(2)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    for a, b in zip(alone, out):
        assert np.array_equal(a, b)
    assert not np.allclose(alone[0], alone[1])
