"""Type I and type II singularity measures for any actuation set (paper section 3.3).

With the loop Jacobian K (m, nv), the task Jacobian J_task (n_task, nv) and the
selection S (n_act, nv) of an actuation set:

- type I (inverse-kinematic, "det J_in = 0": a chain is stretched or folded, the
  workspace boundary): the joint rates are not determined by the task rates, i.e.
  ``A_I = [K; J_task]`` loses column rank. It does not depend on the actuation.
- type II (direct-kinematic, "det J_out = 0"): the joint rates are not determined
  by the actuated rates, i.e. ``A_II = [K; S]`` loses column rank; the actuators
  cannot resist some end-effector force. Redundant actuation adds rows to A_II.

For square matrices the determinant is reported (its sign tells the side); in
every case the smallest singular value divided by the largest (the inverse
condition number, in [0, 1], independent of units' scale only up to the mixing
of m and rad in the rows) is the measure that vanishes at the singularity.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from .. import kernels
from .solvers import task_velocity_matrix, update_kinematics
from ..model.robot import ParallelRobot
from ..tolerances import TYPE_I_REGULAR_MIN
from ..validation import configuration, configurations, require_robot
from ..errors import InvalidArgumentError, SingularityError, SingularityWarning


@dataclass(frozen=True)
class SingularityMeasures:
    """Measures at one configuration.

    Attributes:
        type_I: sigma_min/sigma_max of [K; J_task]; det_I: its determinant (square) or NaN;
        type_II: {set name: sigma_min/sigma_max of [K; S]}; det_II: {set: det or NaN};
        conditioning: {set: inverse condition number of the actuated-rate map J_act =
        S G (n_act, dof)}, the kinematic conditioning index.
    """

    type_I: float
    det_I: float
    type_II: dict
    det_II: dict
    conditioning: dict


def _inv_cond(M: np.ndarray) -> float:
    s = np.linalg.svd(M, compute_uv=False)
    return float(s[-1] / s[0]) if s[0] > 0 else 0.0


def _det(M: np.ndarray) -> float:
    return float(np.linalg.det(M)) if M.shape[0] == M.shape[1] else float("nan")


def measures(robot: ParallelRobot, q: np.ndarray, sets=None) -> SingularityMeasures:
    """Type I / type II measures and conditioning at configuration q, shape (nq,).

    Args:
        sets: actuation set names (default: all of the robot's).
    """
    require_robot(robot)
    q = configuration(robot, q)
    sets = list(robot.actuation_sets) if sets is None else list(sets)
    for s in sets:
        robot.actuation(s)  # unknown names: UnknownNameError listing the sets
    update_kinematics(robot, q)
    A = task_velocity_matrix(robot)
    m = robot.loops.rows
    K = A[:m]
    tI = _inv_cond(A)
    rhs = np.vstack([np.zeros((m, robot.dof)), np.eye(robot.dof)])
    G = np.linalg.lstsq(A, rhs, rcond=None)[0]
    t2, d2, cond = {}, {}, {}
    for s in sets:
        S = robot.selection(robot.actuation(s))
        B = np.vstack([K, S])
        t2[s] = _inv_cond(B)
        d2[s] = _det(B)
        cond[s] = _inv_cond(S @ G) if tI > TYPE_I_REGULAR_MIN else 0.0
    return SingularityMeasures(tI, _det(A), t2, d2, cond)


def measures_batch(robot: ParallelRobot, A: np.ndarray, sets) -> dict:
    """:func:`measures` for many configurations at once, from their stacked Jacobians.

    The same quantities as :func:`measures` (batched SVDs, determinants and solves
    instead of one configuration at a time; equal to the rounding of the linear solves).

    Args:
        A: ``[K; J_task]`` of every configuration, shape (n, m + n_task, nv);
        sets: actuation set names.
    Returns:
        {'type_I': (n,), 'det_I': (n,), 'type_II': {set: (n,)}, 'det_II': {set: (n,)},
        'conditioning': {set: (n,)}}.
    """
    A = np.asarray(A, float)
    n, rows, nv = A.shape
    m, dof = robot.loops.rows, robot.dof
    out = {"type_I": np.zeros(n), "det_I": np.full(n, np.nan), "type_II": {}, "det_II": {},
           "conditioning": {}}
    if n == 0:
        for key in ("type_II", "det_II", "conditioning"):
            out[key] = {s: np.zeros(0) for s in sets}
        return out
    tI = _inv_cond_batch(A)
    out["type_I"], out["det_I"] = tI, _det_batch(A)
    rhs = np.zeros((rows, dof))
    rhs[m:] = np.eye(dof)
    if rows == nv:  # lstsq of a square regular system is its solve
        try:
            G = np.linalg.solve(A, np.broadcast_to(rhs, (n, rows, dof)))
        except np.linalg.LinAlgError:
            G = _lstsq_batch(A) @ rhs
    else:
        G = _lstsq_batch(A) @ rhs
    regular = tI > TYPE_I_REGULAR_MIN
    K = A[:, :m]
    for s in sets:
        S = robot.selection(robot.actuation(s))
        B = np.concatenate([K, np.broadcast_to(S, (n,) + S.shape)], axis=1)
        out["type_II"][s] = _inv_cond_batch(B)
        out["det_II"][s] = _det_batch(B)
        out["conditioning"][s] = np.where(regular, _inv_cond_batch(S @ G), 0.0)
    return out


def _lstsq_batch(A: np.ndarray) -> np.ndarray:
    """Pseudo-inverses with np.linalg.lstsq's singular value cut-off (eps max(r, c))."""
    return np.linalg.pinv(A, rcond=np.finfo(float).eps * max(A.shape[1:]))


def along(robot: ParallelRobot, q_traj: np.ndarray, sets=None) -> dict:
    """Measures along a motion, q_traj shape (n, nq).

    Returns:
        {'type_I': (n,), 'type_II': {set: (n,)}, 'conditioning': {set: (n,)}}.
    """
    require_robot(robot)
    q_traj = configurations(robot, q_traj, "q_traj")
    sets = list(robot.actuation_sets) if sets is None else list(sets)
    out = {"type_I": np.zeros(len(q_traj)), "type_II": {s: np.zeros(len(q_traj)) for s in sets},
           "conditioning": {s: np.zeros(len(q_traj)) for s in sets}}
    for k, q in enumerate(q_traj):
        m = measures(robot, q, sets)
        out["type_I"][k] = m.type_I
        for s in sets:
            out["type_II"][s][k] = m.type_II[s]
            out["conditioning"][s][k] = m.conditioning[s]
    return out


# -- along a path: crossings between samples (issue 9) -----------------------------------------

#: Inverse condition number below which a sample is taken as singular.
SINGULAR_TOL = 1e-8
#: What to do when a path crosses or touches a singularity: 'error' (default) or 'warn'.
ON_SINGULAR = ("error", "warn")


#: :func:`path_measures` computes the inverse condition numbers exactly (an SVD per
#: matrix) where their screen 1 / (|M|_F |M^+|_F) is below this, and wherever a finding
#: could quote them; elsewhere the screen stands for them.
PATH_EXACT = 1e-3


@dataclass(frozen=True)
class PathMeasures:
    """Type I and type II measures of one actuation set at every sample of a motion.

    Attributes:
        type_I: inverse condition number of A_I = [K; J_task], shape (n,);
        det_I: det A_I when square (else NaN), shape (n,);
        type_II: inverse condition number of A_II = [K; S], shape (n,);
        det_II: det A_II when square (a non-redundant set; else NaN), shape (n,);
        exact_below: the inverse condition numbers are exact (sigma_min / sigma_max)
        wherever they are below this, and at every sample a finding of
        :func:`find_path_singularities` quotes; elsewhere they may be the screen
        1 / (|M|_F |M^+|_F), a lower bound within a factor min(r, c) of the exact value,
        hence at least ``exact_below / min(r, c)`` (:func:`path_measures`; inf: exact
        everywhere).
    """

    type_I: np.ndarray
    det_I: np.ndarray
    type_II: np.ndarray
    det_II: np.ndarray
    exact_below: float = np.inf


@dataclass(frozen=True)
class PathSingularity:
    """One singularity found along a path.

    Attributes:
        kind: 'type I' or 'type II'; samples: the sample(s) concerned (one sample at a
        singular configuration; the two samples around a crossing); crossing: whether
        the singularity lies between samples (a sign change or a dip through zero);
        measure: the smallest inverse condition number at those samples;
        dip: a crossing there and back between two samples (no sign change at them).
    """

    kind: str
    samples: tuple[int, ...]
    crossing: bool
    measure: float
    dip: bool = False


def _inv_cond_batch(M: np.ndarray) -> np.ndarray:
    return kernels.python.inverse_condition(M)  # (the workspace map's: NumPy's SVD)


def _det_batch(M: np.ndarray) -> np.ndarray:
    if M.shape[1] != M.shape[2]:
        return np.full(len(M), np.nan)
    return np.linalg.det(M)


def path_measures(robot: ParallelRobot, motion, actuated, *,
                  det_I: np.ndarray | None = None,
                  exact_below: float = PATH_EXACT) -> PathMeasures:
    """Type I / type II measures of an actuation set along a tracked motion.

    Every sample is screened in one kernel call (:func:`parallel_dyn.kernels.path_screen`:
    the bound 1 / (|M|_F |M^+|_F) <= sigma_min / sigma_max of A_I and A_II from their LU
    or QR, and the determinants); the exact inverse condition numbers
    (:func:`parallel_dyn.kernels.inverse_condition`: NumPy's SVD on the Python kernels,
    one-sided Jacobi in C++ on the compiled ones) are computed where the bound is below
    ``exact_below``, at the samples around every sign change of det A_II, at the dips of
    :func:`find_path_singularities`, and at the first and last two samples (so that a
    run in chunks quotes exact values across the chunks' ends too). Findings and their
    values are therefore those of an SVD at every sample (tests/test_path_kernels.py).

    Args:
        motion: a :class:`~parallel_dyn.kinematics.solvers.KinematicTrajectory` (its
            stacked ``A = [K; J_task]`` is used when present).
        actuated: actuated joint names of the set.
        det_I: det A_I per sample, shape (n,), when the caller has it (the tracking's
            ``det_A`` of a square A_I: its LU gave it); else computed here.
        exact_below: see :attr:`PathMeasures.exact_below` (at least the tolerance the
            measures are compared with).
    """
    A = getattr(motion, "A", None)
    if A is None:
        fb = robot.frame_sampler.sample_positions(robot.model, robot.data, motion.q)
        A = np.concatenate([robot.loops.jacobian_batch(fb), robot.task.jacobian_batch(fb)], axis=1)
    n, m = len(A), robot.loops.rows
    if A.shape[1] != A.shape[2]:
        det_I = np.full(n, np.nan)
    iv = [robot.v_index(j) for j in actuated]
    type_I, det, type_II, det_II = kernels.path_screen(A, m, iv, det_I=det_I is None)
    exact = np.flatnonzero(type_I < exact_below)
    if exact.size:
        type_I[exact] = kernels.inverse_condition(A[exact])
    need = type_II < exact_below
    need[:2] = need[-2:] = True
    if np.all(np.isfinite(det_II)):
        change = np.sign(det_II[1:]) != np.sign(det_II[:-1])
        need[:-1] |= change
        need[1:] |= change
        for k in _dips(det_II):
            need[k - 1:k + 2] = True
    exact = np.flatnonzero(need)
    if exact.size:
        type_II[exact] = kernels.inverse_condition(
            kernels.python.stack_selection(A[exact], m, iv))
    return PathMeasures(type_I, np.asarray(det if det_I is None else det_I, float), type_II,
                        det_II, float(exact_below))


def _dips(det: np.ndarray) -> list[int]:
    """Middle samples k of triples where the parabola through det[k-1:k+2] changes sign
    inside [k-1, k+1] although the three samples share a sign: the path dips through
    the singularity and back between two samples."""
    if len(det) < 3:
        return []
    a, b, c = det[:-2], det[1:-1], det[2:]
    # p(s) = b + (c - a)/2 s + (a - 2b + c)/2 s^2 on s in [-1, 1]
    curv = (a - 2 * b + c) / 2
    lin = (c - a) / 2
    with np.errstate(divide="ignore", invalid="ignore"):
        s0 = -lin / (2 * curv)
        ok = (np.sign(a) == np.sign(b)) & (np.sign(b) == np.sign(c)) & \
            (np.abs(b) <= np.minimum(np.abs(a), np.abs(c))) & (curv != 0) & \
            (-1 <= s0) & (s0 <= 1)
        ok &= np.sign(b + lin * s0 + curv * s0 * s0) != np.sign(b)
    return (np.flatnonzero(ok) + 1).tolist()


def find_path_singularities(measures_: PathMeasures, *, tol: float = SINGULAR_TOL
                            ) -> list[PathSingularity]:
    """Every type I and type II singularity at or between the samples, first sample first.

    Type I: a sample whose A_I has an inverse condition number below ``tol`` (a sign
    change of det A_I is already an error of the tracking). Type II: a sample below
    ``tol``; for a square A_II (non-redundant set), a sign change of det A_II between
    consecutive samples (a crossing) or a dip of det A_II through zero and back
    between two samples (a parabola through three samples).
    """
    if tol > measures_.exact_below:
        raise InvalidArgumentError(
            f"tol={tol:g} is above the measures' exact_below={measures_.exact_below:g}: "
            "compute them with path_measures(..., exact_below=tol) or more")
    found = []
    for k in np.nonzero(measures_.type_I < tol)[0]:
        found.append(PathSingularity("type I", (int(k),), False, float(measures_.type_I[k])))
    t2, det = measures_.type_II, measures_.det_II
    for k in np.nonzero(t2 < tol)[0]:
        found.append(PathSingularity("type II", (int(k),), False, float(t2[k])))
    if np.all(np.isfinite(det)):
        singular = set(np.nonzero(t2 < tol)[0].tolist())
        for k in np.nonzero(np.sign(det[1:]) != np.sign(det[:-1]))[0]:
            if k not in singular and k + 1 not in singular:
                found.append(PathSingularity("type II", (int(k), int(k) + 1), True,
                                             float(min(t2[k], t2[k + 1]))))
        for k in _dips(det):
            found.append(PathSingularity("type II", (k - 1, k + 1), True,
                                         float(t2[k - 1:k + 2].min()), dip=True))
    return sorted(found, key=lambda f: (f.samples[-1], f.crossing, f.kind))


def _samples_text(t: np.ndarray, samples) -> str:
    if len(samples) == 1:
        return f"at sample {samples[0]} (t = {t[samples[0]]:.6g} s)"
    k0, k1 = samples
    return f"between samples {k0} (t = {t[k0]:.6g} s) and {k1} (t = {t[k1]:.6g} s)"


def singularity_message(robot: ParallelRobot, motion, set_name: str, finding: PathSingularity,
                        alternatives: list[str]) -> str:
    """The message of a path singularity: its kind, where, what it means, and advice that
    holds for the set in use (``alternatives``: other sets free of it on this path)."""
    t = np.asarray(motion.t, float)
    where = _samples_text(t, finding.samples)
    if finding.kind == "type I":
        return (f"the trajectory reaches a type I singularity {where} (inverse condition "
                f"number of [K; J_task] {finding.measure:.2e}): the task coordinates do not "
                "determine the joint motion there (a chain is stretched or folded, on the "
                "boundary of the workspace); no actuation set removes it: keep the path "
                "inside the workspace")
    joints = ", ".join(robot.actuation(set_name))
    what = ("crosses a type II singularity" if finding.crossing else
            "reaches a type II singularity")
    consequence = ("so the actuators lose control of the end effector there and the torques "
                   "near it are unbounded: the values at the samples depend only on how close "
                   "the samples fall to it")
    if finding.dip:
        how = ("det [K; S] dips through zero and back in between (a parabola through the "
               f"three samples), {consequence}")
    elif finding.crossing:
        how = f"det [K; S] changes sign in between, {consequence}"
    else:
        how = (f"inverse condition number of [K; S] {finding.measure:.2e}: no actuator torques "
               "of this set produce a generic motion there")
    if len(alternatives) == 1:
        advice = (f"the actuation set '{alternatives[0]}' has no singularity on this path: "
                  f"choose it (--actuation {alternatives[0]}, or actuation='{alternatives[0]}')")
    elif alternatives:
        advice = ("the actuation sets " + ", ".join(f"'{a}'" for a in alternatives) +
                  " have no singularity on this path: choose one (--actuation NAME, or "
                  "actuation=NAME)")
    else:
        advice = ("no other actuation set of this robot avoids it on this path: change the "
                  "path or the working mode")
    return (f"the trajectory {what} of the actuation set '{set_name}' ({joints}) {where} "
            f"({how}); {advice}")


def check_path(robot: ParallelRobot, motion, set_name: str, *, on_singular: str = "error",
               tol: float = SINGULAR_TOL, measures_of=None) -> np.ndarray:
    """Refuse (or flag) a motion that crosses or reaches a singularity of the set in use.

    Args:
        motion: a tracked motion; set_name: the actuation set in use.
        on_singular: 'error' raises :class:`~parallel_dyn.errors.SingularityError` at the
            first finding; 'warn' issues a :class:`~parallel_dyn.errors.SingularityWarning`
            per finding and returns the samples concerned.
        tol: inverse condition number below which a sample is singular.
        measures_of: ``measures_of(actuated) -> PathMeasures`` of the whole motion
            (default: :func:`path_measures` of ``motion``; a chunked run passes the
            measures it gathered chunk by chunk; ``motion`` then needs only ``t``).
    Returns:
        the sorted indices of the flagged samples, shape (k,) (empty when none).
    Raises:
        SingularityError: on the first singularity (with on_singular='error'); its
        ``kind`` is 'type I' or 'type II', ``sample`` the later sample concerned.
    """
    if on_singular not in ON_SINGULAR:
        raise InvalidArgumentError(f"on_singular must be one of {', '.join(ON_SINGULAR)}, "
                                   f"got {on_singular!r}")
    if measures_of is None:
        def measures_of(actuated):
            return path_measures(robot, motion, actuated, exact_below=max(PATH_EXACT, tol))
    found = find_path_singularities(measures_of(robot.actuation(set_name)), tol=tol)
    if not found:
        return np.zeros(0, dtype=int)
    alternatives = []
    if any(f.kind == "type II" for f in found):
        for other in robot.actuation_sets:
            if other != set_name and not [
                    f for f in find_path_singularities(
                        measures_of(robot.actuation(other)), tol=tol)]:
                alternatives.append(other)
    t = np.asarray(motion.t, float)
    for f in found:
        msg = singularity_message(robot, motion, set_name, f, alternatives)
        if on_singular == "error":
            k = f.samples[-1]
            raise SingularityError(msg, kind=f.kind, measure=f.measure, t=float(t[k]),
                                   sample=k, samples=f.samples)
        warnings.warn(msg + " (computed anyway: the samples are flagged)", SingularityWarning,
                      stacklevel=3)
    return np.array(sorted({k for f in found for k in f.samples}), dtype=int)
