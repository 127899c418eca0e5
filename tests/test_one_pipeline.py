"""One pipeline (issue 19, part 4): the run in chunks raises what the run in one piece
raises, from the chunk that meets it, with no second run.

For every error the pipeline raises -- a point out of reach, a type I singularity, a
type II crossing and a sample at a type II singularity (the path check, and with
``singular='warn'`` the distribution's own check), infeasible limits (a set with
redundancy and one without), a ready-made motion off the loops or not finite -- placed
in the first, a middle and the last of three chunks: the same class, message, sample
and time as :func:`inverse_dynamics` (the unchunked run), on one and two threads. Where
several errors are met, the one the run in one piece raises first wins. And the failing
run computes no chunk twice and no chunk's dynamics after the failing one.
"""
from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest

import parallel_dyn.dynamics.run as run_mod
from parallel_dyn.dynamics.chunked import inverse_dynamics_chunked
from parallel_dyn.dynamics.pipeline import inverse_dynamics
from parallel_dyn.errors import (InfeasibleLimitsError, InvalidArgumentError, ParallelDynError,
                                 SingularityError, SingularityWarning, UnreachableError)
from parallel_dyn.kinematics.solvers import track
from parallel_dyn.trajectories.base import TaskTrajectory

from test_bad_input import type_ii_point

N, CHUNK, DT = 60, 20, 0.01  # three chunks: [0, 20), [20, 40), [40, 60)
WHERE = {"first": 3, "middle": 30, "last": 57}
LIM = {j: (-0.01, 0.01) for j in ("A1", "A2", "A3")}  # [N*m]
TOP = 0.289 - 0.488  # y where chain 1 of the 3-RRR is stretched on x = 0 (a type I point)


@pytest.fixture(scope="module")
def xs(rrr):
    return type_ii_point(rrr)


def line(x0, y0, dx, dy) -> TaskTrajectory:
    """N samples on a straight line at constant speed from (x0, y0), step (dx, dy) [m]."""
    i = np.arange(N, dtype=float)
    x = np.column_stack([x0 + dx * i, y0 + dy * i])
    return TaskTrajectory(i * DT, x, np.tile([dx / DT, dy / DT], (N, 1)), np.zeros((N, 2)))


def quiet_path() -> TaskTrajectory:
    """A short line well inside the workspace, away from every singularity."""
    return line(-0.01, -0.01, 3e-4, 2e-4)


def with_value(traj, field: str, k: int, column: int, value: float):
    arr = getattr(traj, field).copy()
    arr[k, column] = value
    return dataclasses.replace(traj, **{field: arr})


def case(rrr, xs, kind: str, k: int):
    """(trajectory, objective, keyword arguments) whose run fails at sample k."""
    if kind == "unreachable":
        return with_value(quiet_path(), "x", k, 1, TOP - 0.05), "min-force", {}
    if kind == "type I":  # straight up to the stretched point at sample k, and back
        i = np.arange(N, dtype=float)
        y = TOP + 2e-5 * (i - k) ** 2
        traj = TaskTrajectory(i * DT, np.column_stack([np.zeros(N), y]),
                              np.column_stack([np.zeros(N), 4e-5 * (i - k) / DT]),
                              np.column_stack([np.zeros(N), np.full(N, 4e-5 / DT**2)]))
        return traj, "min-norm", {"actuation": "redundant"}
    if kind == "type II crossing":  # xs between samples k - 1 and k
        return line(xs - 5e-4 * (k - 0.5), 0.0, 5e-4, 0.0), "non-redundant", {}
    if kind == "type II at a sample (path check)":
        return line(xs - 5e-4 * k, 0.0, 5e-4, 0.0), "non-redundant", {}
    if kind == "type II at a sample (distribution)":  # the path check only warns
        return line(xs - 5e-4 * k, 0.0, 5e-4, 0.0), "non-redundant", {"singular": "warn"}
    if kind == "infeasible limits (redundant)":  # 1.3 N*m at sample k, 2.4e-5 elsewhere
        return with_value(quiet_path(), "x_ddot", k, 0, 100.0), "min-force", {"limits": LIM}
    if kind == "infeasible limits (non-redundant)":
        return with_value(quiet_path(), "x_ddot", k, 1, 100.0), "non-redundant", \
            {"limits": LIM}
    motion = track(rrr, quiet_path())
    if kind == "off the loops (ready-made)":
        return with_value(motion, "q", k, 0, motion.q[k, 0] + 1e-5), "min-force", {}
    if kind == "not finite (ready-made)":
        return with_value(motion, "a", k, 2, np.nan), "min-power", {}
    if kind == "infeasible limits (ready-made)":
        return with_value(motion, "a", k, 0, 1e6), "min-norm", {}
    raise AssertionError(kind)


KINDS = {"unreachable": UnreachableError, "type I": SingularityError,
         "type II crossing": SingularityError,
         "type II at a sample (path check)": SingularityError,
         "type II at a sample (distribution)": SingularityError,
         "infeasible limits (redundant)": InfeasibleLimitsError,
         "infeasible limits (non-redundant)": InfeasibleLimitsError,
         "off the loops (ready-made)": InvalidArgumentError,
         "not finite (ready-made)": InvalidArgumentError,
         "infeasible limits (ready-made)": InfeasibleLimitsError}


def raised(fn) -> ParallelDynError:
    """The library error fn() raises (SingularityWarnings of singular='warn' ignored)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SingularityWarning)
        with pytest.raises(ParallelDynError) as err:
            fn()
    return err.value


def facts(e: ParallelDynError) -> tuple:
    """What a user reads of an error: its class, message, sample(s) and time."""
    return (type(e), str(e), getattr(e, "sample", None), getattr(e, "samples", None),
            getattr(e, "t", None))


@pytest.mark.parametrize("where", list(WHERE))
@pytest.mark.parametrize("kind", list(KINDS))
def test_a_chunk_raises_what_the_run_in_one_piece_raises(rrr, xs, kind, where):
    k = WHERE[where]
    traj, objective, kw = case(rrr, xs, kind, k)
    whole = raised(lambda: inverse_dynamics(rrr, traj, objective, **kw))
    assert isinstance(whole, KINDS[kind]), (kind, whole)
    # the case fails where it is meant to (the sample named, as the message says it)
    named = whole.samples[-1] if getattr(whole, "samples", ()) else getattr(whole, "sample", k)
    assert named == k, (kind, str(whole))
    assert f"sample {k}" in str(whole) or f"and {k} " in str(whole), str(whole)
    if isinstance(getattr(whole, "t", None), float) and whole.t == whole.t:
        assert whole.t == pytest.approx(k * DT, abs=1e-12)
    for threads in (1, 2):
        chunked = raised(lambda: inverse_dynamics_chunked(rrr, traj, objective, chunk_size=CHUNK,
                                                          threads=threads, **kw))
        assert facts(chunked) == facts(whole), (kind, where, threads)


def test_the_error_of_an_earlier_stage_wins_over_an_earlier_chunk(rrr, xs):
    """Infeasible limits at sample 3 (chunk 0, the dynamics) and a type II crossing at
    sample 57 (chunk 2, the path check): the run in one piece checks the path before its
    dynamics, so the crossing is the error, chunked too; and with a sample off the loops
    at 45 besides (a motion error), that one."""
    traj = with_value(line(xs - 5e-4 * 56.5, 0.0, 5e-4, 0.0), "x_ddot", 3, 0, 100.0)
    assert isinstance(raised(lambda: inverse_dynamics(rrr, traj, "non-redundant", limits=LIM,
                                                      singular="warn")),
                      InfeasibleLimitsError)  # (both errors are there)
    whole = raised(lambda: inverse_dynamics(rrr, traj, "non-redundant", limits=LIM))
    assert isinstance(whole, SingularityError) and whole.samples == (56, 57)
    chunked = raised(lambda: inverse_dynamics_chunked(rrr, traj, "non-redundant", limits=LIM,
                                                      chunk_size=CHUNK))
    assert facts(chunked) == facts(whole)
    ready = track(rrr, quiet_path())
    ready = with_value(with_value(ready, "a", 3, 0, 1e6), "q", 45, 1, ready.q[45, 1] + 1e-5)
    assert isinstance(raised(lambda: inverse_dynamics(rrr, with_value(ready, "q", 45, 1, track(
        rrr, quiet_path()).q[45, 1]), "min-force")), InfeasibleLimitsError)
    whole = raised(lambda: inverse_dynamics(rrr, ready, "min-force"))
    assert isinstance(whole, InvalidArgumentError) and "at sample 45" in str(whole)
    chunked = raised(lambda: inverse_dynamics_chunked(rrr, ready, "min-force",
                                                      chunk_size=CHUNK, threads=2))
    assert facts(chunked) == facts(whole)


@pytest.mark.parametrize("where", list(WHERE))
def test_a_failing_chunked_run_computes_no_chunk_twice(rrr, xs, monkeypatch, where):
    """Counted: the positions once, each chunk's motion once, the dynamics of the chunks
    up to the failing one only (an error of the dynamics), never the whole trajectory."""
    k = WHERE[where]
    traj, objective, kw = case(rrr, xs, "infeasible limits (redundant)", k)
    calls = {"positions": 0, "motion": [], "dynamics": []}
    positions, motion_of, dynamics = run_mod.track_positions, run_mod.track_motion, \
        run_mod.tree_dynamics

    def count_positions(*a, **kw_):
        calls["positions"] += 1
        return positions(*a, **kw_)

    def count_motion(*a, **kw_):
        calls["motion"].append((kw_["start"], kw_["stop"]))
        return motion_of(*a, **kw_)

    def count_dynamics(robot, motion, plan):
        calls["dynamics"].append(len(motion.t))
        return dynamics(robot, motion, plan)
    monkeypatch.setattr(run_mod, "track_positions", count_positions)
    monkeypatch.setattr(run_mod, "track_motion", count_motion)
    monkeypatch.setattr(run_mod, "tree_dynamics", count_dynamics)
    with pytest.raises(InfeasibleLimitsError, match=f"trajectory sample {k} "):
        inverse_dynamics_chunked(rrr, traj, objective, chunk_size=CHUNK, **kw)
    failing = k // CHUNK
    assert calls["positions"] == 1
    assert calls["motion"] == [(s, s + CHUNK) for s in range(0, N, CHUNK)]
    assert calls["dynamics"] == [CHUNK] * (failing + 1)
