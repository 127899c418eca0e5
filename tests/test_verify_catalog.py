"""Every catalog robot verifies by default in both engines (issue 18, part 9).

``verify`` with its default targets and steps, on a short ``auto`` trajectory: 0.3 s
and a circle of 2 % of the reach (the default is 1 s and 20 %: the same peak
acceleration, 10x less time in MuJoCo). Each robot must meet every target in both
engines; one that does not, and why (docs/simulation.md, "Verify over the catalog"),
is a strict expected failure: it fails the suite once it passes, and any other miss
(our simulator's, or another engine's target) fails it too.
"""
from __future__ import annotations

import warnings

import pytest

from test_catalog import LOADABLE
from parallel_dyn.importers import load_robot
from parallel_dyn.kinematics.motions import resolve_trajectory
from parallel_dyn.studies.verify import verify

#: The short trajectory: the default ``auto``'s peak acceleration in 0.3 s.
SPEC = "auto:duration=0.3,samples=100,size=0.02"


class MujocoMissed(Exception):
    """MuJoCo's replay missed a target (our simulator's met every one)."""


#: Robots whose MuJoCo replay misses a target, with the measured cause.
KNOWN_MISSES = {
    "gepetto/disney_like": "MuJoCo's soft-loop error, O(h^2) (2.7e-3, 7.1e-4, 1.8e-4 rad at "
                           "1e-4, 5e-5, 2.5e-5 s), grown by the open-loop instability of the "
                           "leg (errors x1000 in 0.25 s); our simulator meets 1e-6",
}


def _param(p):
    name = p.values[0] if hasattr(p, "values") else p
    marks = list(getattr(p, "marks", ()))
    if name in KNOWN_MISSES:
        marks.append(pytest.mark.xfail(strict=True, raises=MujocoMissed,
                                       reason=KNOWN_MISSES[name]))
    return pytest.param(name, marks=marks)


@pytest.mark.parametrize("name", [_param(p) for p in LOADABLE])
def test_catalog_robot_verifies_by_default_in_both_engines(name):
    pytest.importorskip("mujoco")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        robot = load_robot(name)
    summary = verify(robot, resolve_trajectory(robot, SPEC), ("non-redundant",),
                     id_samples=3).summary()
    missed = summary["missed_targets"]
    ours = [line for line in missed if ", pinocchio:" in line]
    assert not ours, ours
    mode = summary["modes"]["non-redundant"]
    assert mode["mujoco_inverse_dynamics"]["meets_target"], mode["mujoco_inverse_dynamics"]
    if not summary["all_targets_met"]:
        raise MujocoMissed("; ".join(missed))
