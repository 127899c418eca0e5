"""Verify's default targets per engine (issue 18, part 9).

MuJoCo's loops are soft constraints: a replay of a legged model held them to 5.8e-9 to
1.5e-7 (gepetto/5bar_linkage_iso6d, cassie_like, digit_like) against the 1e-9 target of
our simulator, which projects on the loops every step, so ``verify`` failed by default
on them though both engines followed the plan to 1e-6. MuJoCo now has its own loop
target (tolerances.MUJOCO_LOOP_RESIDUAL_TARGET, why there), ours stays 1e-9.
"""
from __future__ import annotations

import warnings

import pytest

from conftest import thirdparty_param
from parallel_dyn.importers import entries, load_robot
from parallel_dyn.kinematics.motions import resolve_trajectory
from parallel_dyn.studies.verify import VerificationTargets, verify
from parallel_dyn.tolerances import LOOP_RESIDUAL_TARGET, MUJOCO_LOOP_RESIDUAL_TARGET

NAMES = {e.name for e in entries()}


def test_each_engine_has_its_loop_target():
    tg = VerificationTargets()
    assert tg.loop_target("pinocchio") == (LOOP_RESIDUAL_TARGET, "--loop-tolerance")
    assert tg.loop_target("mujoco") == (MUJOCO_LOOP_RESIDUAL_TARGET, "--mujoco-loop-tolerance")
    assert tg.as_dict()["mujoco_loop_residual"] == MUJOCO_LOOP_RESIDUAL_TARGET


@pytest.mark.parametrize("name", [thirdparty_param("gepetto/cassie_like",
                                                   "gepetto/cassie_like" in NAMES,
                                                   "example-parallel-robots is absent")])
def test_a_legged_model_verifies_by_default_in_both_engines(name):
    pytest.importorskip("mujoco")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        robot = load_robot(name)
    report = verify(robot, resolve_trajectory(robot, "auto"), ("non-redundant",), id_samples=3)
    summary = report.summary()
    runs = summary["modes"]["non-redundant"]["engines"]
    assert summary["all_targets_met"], summary["missed_targets"]
    # MuJoCo's loops: above our simulator's target, within its own
    assert LOOP_RESIDUAL_TARGET < runs["mujoco"]["max_loop_residual"] <= MUJOCO_LOOP_RESIDUAL_TARGET
    assert runs["pinocchio"]["max_loop_residual"] <= LOOP_RESIDUAL_TARGET


def test_messages_give_each_coordinate_its_unit():
    """A several-frame task's rotation errors are in rad (they were labelled m), loop
    residuals in m (rad for rotation rows), and each engine against its own loop target."""
    from types import SimpleNamespace
    import numpy as np
    from parallel_dyn.studies.verify import ModeVerification, VerificationReport
    plan = np.zeros((3, 2))
    inverse = SimpleNamespace(motion=SimpleNamespace(x=plan), actuation="a", actuated=("A",))

    def run(err, loop):
        x = plan.copy()
        x[1] = err
        return SimpleNamespace(x=x, max_loop_residual=loop, steps=1, dt=1e-4, us_per_step=1.0,
                               settings={})
    mode = ModeVerification("min-force", inverse, runs={
        "pinocchio": run([0.0, 0.0], 2e-9), "mujoco": run([0.0, 3e-6], 1e-7)})
    report = VerificationReport("r", ("left-foot.x", "left-foot.rz"), {"min-force": mode})
    lines = report.misses()
    assert any("left-foot.rz 3.000e-06 rad" in line for line in lines), lines
    assert any("MuJoCo and our simulator differ by 3.000e-06 rad in left-foot.rz" in line
               for line in lines), lines
    assert any("pinocchio: loop residual 2.000e-09 m (rad for rotation rows) > target 1e-09 "
               "(--loop-tolerance)" in line for line in lines), lines
    assert not any("mujoco: loop residual" in line for line in lines), lines  # 1e-7 <= 1e-6
