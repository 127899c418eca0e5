"""Halving a replay's default step while that is what its error is made of.

A replay's end-effector error is the sum of what the step makes (RK4's O(h^4) in our
simulator; in MuJoCo, its soft loops' offset, which scales as its time constant
squared, two steps: O(h^2)) and of what no step removes: the torque table's cubic
interpolation between the samples (O(spacing^4)), grown by the open loop's own
instability over the replay, or a wrong torque. When a replay at the default step
misses its targets, the step is halved and the replay run again, as long as each
halving divides the error by at least :data:`MIN_GAIN` (a discretisation error falls
16x per halving with RK4, 4x with MuJoCo's soft loops; an error that does not fall is
not the step's, and more halvings would only cost time). At most :data:`HALVINGS`
halvings per engine. Every attempt is reported (``step_refinement`` in verify.json),
so a miss says whether the step was the cause.

A step the user gave is never changed.
"""
from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..errors import SimulationError
from ..simulation.torques import TorqueTable

#: Largest number of halvings of a default step.
HALVINGS = 2
#: Least factor by which a halving must reduce the error to be followed by another.
MIN_GAIN = 2.0


def refine_step(run_at: Callable[[float | None], object], base_step: float, plan: np.ndarray,
                meets: Callable[[object], bool], *, first: float | None = None,
                halvings: int = HALVINGS, min_gain: float = MIN_GAIN) -> tuple[object, list[dict]]:
    """Run ``run_at(step)`` at the default step, then halve it while that helps.

    Args:
        run_at: runs the replay at a largest step [s] (``first``: the engine's default
            choice) and returns a SimulationResult; may raise SimulationError when the
            step is too long for the motion (our drift check), which counts as a miss.
        base_step: the default step's length [s], halved from.
        plan: the planned task coordinates at the records, shape (n, n_task).
        meets: whether a result meets every target of its engine.
        first: the argument of the first run (None: the engine's own default).
    Returns:
        (the best result: the last that met the targets or reduced the error, the
        attempts as [{dt_s, max_error, max_loop_residual} or {dt_s, failed}]).
    Raises:
        SimulationError: every attempt failed (the last failure).
    """
    best, best_err, attempts, failure = None, np.inf, [], None
    step, arg = base_step, first
    for _ in range(halvings + 1):
        try:
            run = run_at(arg)
        except SimulationError as exc:
            failure = exc
            attempts.append({"dt_s": step, "failed": str(exc)})
        else:
            err = float(np.abs(run.x - plan).max())
            attempts.append({"dt_s": step, "max_error": err,
                             "max_loop_residual": float(run.max_loop_residual)})
            if err >= best_err:
                break  # no better than the longer step: the rest is not the step's
            gain = best_err / err if err > 0 else np.inf
            best, best_err = run, err
            if meets(run) or gain < min_gain:
                break
        step /= 2.0
        arg = step
    if best is None:
        raise failure
    return best, attempts


def torque_interpolation_error(t: np.ndarray, tau: np.ndarray, joints) -> float:
    """Estimated largest error of the cubic torque table between its samples, relative
    to the peak torque [-] (NaN below 8 samples).

    The table through every other sample, evaluated at the samples it skips, is off
    by e(2h); the table's own error is e(h) = e(2h) / 16 (not-a-knot cubic, O(h^4)).
    No replay can follow the plan closer than this input error, grown by the open loop.

    Args:
        t: sample times [s], shape (n,); tau: torques, shape (n, n_act); joints: names.
    """
    t, tau = np.asarray(t, float), np.asarray(tau, float)
    if len(t) < 8:
        return float("nan")
    coarse = TorqueTable(t[::2], tau[::2], joints)
    skipped = range(1, len(t) - 1, 2)
    err = max(float(np.abs(coarse(t[k]) - tau[k]).max()) for k in skipped)
    peak = float(np.abs(tau).max())
    return err / 16.0 / peak if peak > 0 else 0.0

