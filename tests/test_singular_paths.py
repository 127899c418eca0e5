"""Singularities along a path (issue 9, part 2).

A trajectory that crosses a type II singularity of the actuation set between two
samples used to give torques that depend only on the sample count (0.13, 0.17,
1.29 N*m here; 0.02 N*m with the redundant set) with no warning. Now it is an error
naming the two samples, type I and type II are told apart, and the advice is true
for the set in use.
"""
from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
import warnings

import numpy as np
import pytest

from parallel_dyn.dynamics.pipeline import inverse_dynamics
from parallel_dyn.errors import SingularityError, SingularityWarning
from parallel_dyn.importers.native import load_robot
from parallel_dyn.kinematics.singularity import check_path, measures
from parallel_dyn.kinematics.solvers import solve_task, track
from parallel_dyn.trajectories.base import TaskTrajectory, reference_spiral

from test_bad_input import type_ii_point


@pytest.fixture(scope="module")
def xs(rrr):
    """x of the A1/A2 type II point on y = 0 (bisection on det [K; S], independent of
    the path check)."""
    return type_ii_point(rrr)


def path(n, f, T=0.5, h=1e-6):
    """Samples of a task path f(t) -> (x, y) with central-difference rates [m, s]."""
    t = np.linspace(0.0, T, n)
    x = np.array([f(tt) for tt in t])
    xp, xm = np.array([f(tt + h) for tt in t]), np.array([f(tt - h) for tt in t])
    return TaskTrajectory(t, x, (xp - xm) / (2 * h), (xp - 2 * x + xm) / h**2)


def across(xs, n):
    """A straight quintic path on y = 0 from xs - 3 cm to xs + 3 cm."""
    def f(t):
        u = t / 0.5
        return np.array([xs - 0.03 + 0.06 * (10 * u**3 - 15 * u**4 + 6 * u**5), 0.0])
    return path(n, f)


@pytest.mark.parametrize("n", [10, 50, 1000])
def test_a_crossing_between_samples_is_an_error_naming_both(rrr, xs, n):
    traj = across(xs, n)
    with pytest.raises(SingularityError) as err:
        inverse_dynamics(rrr, traj, "non-redundant")
    e = err.value
    k0, k1 = e.samples
    assert e.kind == "type II" and k1 == k0 + 1 == e.sample
    assert traj.x[k0, 0] < xs < traj.x[k1, 0]  # the singularity lies between them
    msg = str(e)
    assert f"between samples {k0}" in msg and f"and {k1}" in msg and "type II" in msg
    assert "'non_redundant' (A1, A2)" in msg and "type I " not in msg
    # the advice names the redundant set; it is true: there the torques stay small
    assert "actuation set 'redundant' has no singularity" in msg
    res = inverse_dynamics(rrr, traj, "min-norm", actuation="redundant")
    assert np.abs(res.tau).max() < 0.05 and res.singular_samples.size == 0


def test_a_dip_through_the_singularity_and_back_between_two_samples(rrr, xs):
    """x peaks 0.1 mm beyond the singularity between samples 4 and 5: no sample lies
    beyond it, det [K; S] has one sign at all samples; the parabola through three
    samples finds it."""
    traj = path(10, lambda t: np.array([xs - 0.03 + 0.0301 * np.sin(np.pi * t / 0.5), 0.0]))
    motion = track(rrr, traj)
    det = np.array([measures(rrr, q, ["non_redundant"]).det_II["non_redundant"] for q in motion.q])
    assert np.all(np.sign(det) == np.sign(det[0]))
    with pytest.raises(SingularityError, match="dips through zero and back") as err:
        inverse_dynamics(rrr, motion, "non-redundant")
    k0, k1 = err.value.samples
    assert traj.x[k0 + 1, 0] < xs < traj.x[:, 0].max() + 1e-3 and k1 == k0 + 2


def test_warn_mode_flags_the_samples(rrr, xs):
    traj = across(xs, 10)
    with pytest.warns(SingularityWarning, match="between samples 4 .* and 5") as rec:
        res = inverse_dynamics(rrr, traj, "non-redundant", singular="warn")
    assert len(rec) == 1
    assert res.singular_samples.tolist() == [4, 5]
    assert np.all(np.isfinite(res.tau))


def test_type_i_is_told_apart_and_no_actuation_set_is_advised(rrr):
    """A path to the point where chain 1 is stretched (|A1 P| = l1 + l2 = 0.488 m),
    with the redundant set in use: a type I singularity, not a type II one, and no
    advice to change the set (none removes it)."""
    top = 0.289 - 0.488
    traj = path(11, lambda t: np.array([0.0, -0.1 + (top + 0.1) * np.sin(np.pi * t)]))
    with pytest.raises(SingularityError) as err:
        inverse_dynamics(rrr, traj, "min-norm", actuation="redundant")
    e = err.value
    assert e.kind == "type I" and e.sample == 10
    msg = str(e)
    assert "type I singularity at sample 10" in msg and "type II" not in msg
    assert "no actuation set removes it" in msg and "--actuation" not in msg


def test_advice_never_names_the_set_in_use(rrr, xs):
    """With the non-redundant set as the robot's only set there is nothing to advise."""
    only = dataclasses.replace(rrr, actuation_sets={"non_redundant": ("A1", "A2")})
    with pytest.raises(SingularityError) as err:
        inverse_dynamics(only, across(xs, 10), "non-redundant")
    msg = str(err.value)
    assert "no other actuation set of this robot avoids it" in msg and "--actuation" not in msg


def test_no_false_alarm_on_the_library_paths(rrr, fivebar, fivebar_circle):
    motion = track(rrr, reference_spiral(300))
    for s in rrr.actuation_sets:
        assert check_path(rrr, motion, s).size == 0
    assert check_path(fivebar, track(fivebar, fivebar_circle), "non_redundant").size == 0


def test_cli_refuses_a_crossing_and_flags_it_with_allow_singular(rrr, xs, tmp_path):
    traj = across(xs, 100)  # fine enough for the CSV reader's derivative check
    k1 = int(np.argmax(traj.x[:, 0] > xs))
    csv = tmp_path / "traj.csv"
    header, table = traj.to_csv_rows()
    np.savetxt(csv, table, delimiter=",", header=",".join(header), comments="", fmt="%.17g")
    base = [sys.executable, "-m", "parallel_dyn", "inverse-dynamics", "3rrr", "--trajectory",
            str(csv), "--distribution", "non-redundant", "--no-plots", "-o"]
    r = subprocess.run(base + [str(tmp_path / "a")], capture_output=True, text=True, timeout=1800)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert f"between samples {k1 - 1}" in r.stderr and not (tmp_path / "a").exists()
    r = subprocess.run(base + [str(tmp_path / "b"), "--allow-singular"], capture_output=True,
                       text=True, timeout=1800)
    assert r.returncode == 0, r.stderr
    assert "warning:" in r.stderr and "type II" in r.stderr
    summary = json.loads((tmp_path / "b" / "summary.json").read_text())
    assert summary["singular_samples"] == [k1 - 1, k1]
