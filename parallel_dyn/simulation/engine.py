"""Constrained forward dynamics: simulate a closed-loop robot under actuator torques.

The equations of motion of the open tree with the loop closures as constraints
(see :mod:`parallel_dyn.model.closures` for K, gamma and the sign of lam)::

    M(q) a + h(q, v) = S^T tau(t) + K(q)^T lam,        K(q) a + gamma(q, v) = 0

are solved for (a, lam) at every evaluation by Pinocchio's KKT solver
``pin.forwardDynamics(model, data, q, v, S^T tau, K, gamma, 0)`` with our own
full-row-rank K and gamma (planar and revolute closures keep full rank, where a
3D point constraint on a planar robot does not).

Integration, per step of length h <= dt:

1. classical fourth-order Runge-Kutta on (q, v), with configurations updated on
   the joints' Lie groups (``pin.integrate``; for non-commutative joint groups
   the stage derivatives are mapped through ``pin.dIntegrate``, Runge-Kutta-
   Munthe-Kaas style, so the order stays 4);
2. a drift check: if the loops opened by more than ``max_drift`` during the step
   the step is too large for the motion, and :class:`SimulationError` names the
   time (Runge-Kutta's own drift is a measure of its local error);
3. projection back onto the constraint manifold (not Baumgarte stabilisation):
   Gauss-Newton on phi(q) = 0 with the minimum-norm correction
   ``dq = -K^+ phi`` until ``|phi|_inf <= position_tol``, then the velocity
   projection ``v <- v - K^+ K v`` onto null(K). Both projections use the
   Euclidean metric of the joint coordinates; the corrections are at the level
   of the integrator's local error, so the metric does not matter to first order.

Two cheaper variants are options of :class:`ClosedLoopSimulator`: ``method='ab4'``
(Adams-Bashforth, one evaluation per step) and ``dynamics='rigid'`` (Pinocchio's
``constraintDynamics`` on 3D points, for point-like closures); see
docs/simulation.md for what each costs and gives.

Torques come from a :class:`TorqueTable` (a torques.csv, interpolated by a
not-a-knot cubic spline, fourth-order accurate like the integrator) or any callable
``tau(t) -> (n_act,)`` wrapped in :class:`TorqueFunction`.

Units are SI: t [s], q [rad or m], v [rad/s or m/s], tau [N*m or N].
"""
from __future__ import annotations

import bisect
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..model.closures import plane_basis
from ..errors import SimulationError, TorqueInputError
from ..fileio import read_time_table
from ..model.robot import ParallelRobot

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
#: Default projection tolerance on the loop residual, max norm [m, rad].
POSITION_TOL = 1e-14
#: Default largest loop opening tolerated in one step before projection [m, rad].
MAX_DRIFT = 1e-6
#: Default largest loop residual accepted in a start state [m, rad]; smaller
#: residuals are projected away before the first step.
START_TOL = 1e-9


# ======================================================================================
# torques as a function of time
# ======================================================================================
def _spline_slopes(t: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Slopes of the not-a-knot cubic spline through (t, y); y shape (n, k), n >= 4.

    Tridiagonal system in the knot slopes (the formulation of de Boor, also used
    by SciPy's CubicSpline), solved by the Thomas algorithm.
    """
    n = len(t)
    dx = np.diff(t)
    slope = np.diff(y, axis=0) / dx[:, None]
    sub = np.zeros(n)
    diag = np.zeros(n)
    sup = np.zeros(n)
    rhs = np.zeros_like(y)
    diag[1:-1] = 2.0 * (dx[:-1] + dx[1:])
    sub[1:-1] = dx[1:]
    sup[1:-1] = dx[:-1]
    rhs[1:-1] = 3.0 * (dx[1:, None] * slope[:-1] + dx[:-1, None] * slope[1:])
    d0 = t[2] - t[0]
    diag[0], sup[0] = dx[1], d0
    rhs[0] = ((dx[0] + 2 * d0) * dx[1] * slope[0] + dx[0] ** 2 * slope[1]) / d0
    d1 = t[-1] - t[-3]
    diag[-1], sub[-1] = dx[-2], d1
    rhs[-1] = (dx[-1] ** 2 * slope[-2] + (2 * d1 + dx[-1]) * dx[-2] * slope[-1]) / d1
    # Thomas algorithm (the system is diagonally dominant in the interior)
    c = np.zeros(n)
    d = np.zeros_like(y)
    c[0] = sup[0] / diag[0]
    d[0] = rhs[0] / diag[0]
    for i in range(1, n):
        den = diag[i] - sub[i] * c[i - 1]
        c[i] = sup[i] / den if i < n - 1 else 0.0
        d[i] = (rhs[i] - sub[i] * d[i - 1]) / den
    s = np.zeros_like(y)
    s[-1] = d[-1]
    for i in range(n - 2, -1, -1):
        s[i] = d[i] - c[i] * s[i + 1]
    return s


class TorqueTable:
    """Actuator torques sampled in time, interpolated between the samples.

    Args:
        t: sample times [s], shape (n,), strictly increasing, n >= 2.
        tau: torques [N*m or N], shape (n, n_act), finite.
        joints: actuated joint names, length n_act (the columns of ``tau``).
        interpolation: 'cubic' (not-a-knot spline, needs n >= 4; error O(h^4)) or
            'linear' (error O(h^2)).
    Raises:
        TorqueInputError: shapes, NaN/inf values, or time not strictly increasing.
    """

    def __init__(self, t, tau, joints: Sequence[str], *, interpolation: str = "cubic",
                 source: str = "torque table"):
        t = np.asarray(t, float)
        tau = np.asarray(tau, float)
        if tau.ndim == 1:
            tau = tau[:, None]
        self.joints = tuple(joints)
        self.source = source
        if t.ndim != 1 or tau.shape != (len(t), len(self.joints)):
            raise TorqueInputError(f"{source}: torques of shape {tau.shape} do not match "
                                   f"{len(t)} times and joints {list(self.joints)}")
        if len(t) < 2:
            raise TorqueInputError(f"{source}: {len(t)} sample(s); at least 2 are needed")
        bad = np.argwhere(~np.isfinite(np.column_stack([t, tau])))
        if bad.size:
            k, col = bad[0]
            name = "t" if col == 0 else self.joints[col - 1]
            raise TorqueInputError(f"{source}: sample {k} (t = {t[k]}) has {name} = "
                                   f"{(np.column_stack([t, tau]))[k, col]}; every value must "
                                   "be finite")
        from ..validation import BOUNDS  # plausible magnitudes, before any arithmetic
        big = np.argwhere(np.abs(np.column_stack([t / BOUNDS["time"], tau / BOUNDS["torque"]])) > 1)
        if big.size:
            k, col = big[0]
            name = "t" if col == 0 else self.joints[col - 1]
            raise TorqueInputError(f"{source}: sample {k} has {name} = "
                                   f"{(np.column_stack([t, tau]))[k, col]:.6g}, beyond the plausible "
                                   f"magnitude ({BOUNDS['time']:.0e} s, {BOUNDS['torque']:.0e} N*m)")
        dec = np.nonzero(np.diff(t) <= 0)[0]
        if dec.size:
            k = int(dec[0])
            raise TorqueInputError(f"{source}: time is not strictly increasing at sample "
                                   f"{k + 1} (t = {float(t[k + 1])!r} after {float(t[k])!r})")
        if interpolation not in ("cubic", "linear"):
            raise TorqueInputError(f"unknown interpolation '{interpolation}'; valid: cubic, linear")
        if interpolation == "cubic" and len(t) < 4:
            interpolation = "linear"
        self.t = t
        self.tau = tau
        self.interpolation = interpolation
        dx = np.diff(t)[:, None]
        if interpolation == "cubic":
            s = _spline_slopes(t, tau)
            m = np.diff(tau, axis=0) / dx
            c2 = (3 * m - 2 * s[:-1] - s[1:]) / dx
            c3 = (s[:-1] + s[1:] - 2 * m) / dx ** 2
            self._coef = np.stack([tau[:-1], s[:-1], c2, c3], axis=1)  # (n-1, 4, n_act)
        else:
            m = np.diff(tau, axis=0) / dx
            self._coef = np.stack([tau[:-1], m, 0 * m, 0 * m], axis=1)
        self._knots = t.tolist()
        self._last = 0

    @property
    def t_start(self) -> float:
        """First sample time [s]."""
        return float(self.t[0])

    @property
    def t_end(self) -> float:
        """Last sample time [s]."""
        return float(self.t[-1])

    def __call__(self, t: float) -> np.ndarray:
        """Torques at time t [s], shape (n_act,).

        Raises:
            TorqueInputError: t outside [t_start, t_end] (beyond a 1e-9 relative margin).
        """
        knots = self._knots
        span = knots[-1] - knots[0]
        if t < knots[0] - 1e-9 * span or t > knots[-1] + 1e-9 * span:
            raise TorqueInputError(f"{self.source}: no torques at t = {t!r} s; the table "
                                   f"covers [{knots[0]!r}, {knots[-1]!r}] s")
        i = self._last
        if not (knots[i] <= t < knots[i + 1]):
            i = min(max(bisect.bisect_right(knots, t) - 1, 0), len(knots) - 2)
            self._last = i
        c = self._coef[i]
        x = t - knots[i]
        return c[0] + x * (c[1] + x * (c[2] + x * c[3]))


class TorqueFunction:
    """Actuator torques from a callable ``fn(t) -> (n_act,)`` [N*m or N].

    Every value is checked: a wrong shape or a non-finite torque raises
    :class:`TorqueInputError` naming the time.
    """

    def __init__(self, fn: Callable[[float], Sequence[float]], joints: Sequence[str]):
        self.fn = fn
        self.joints = tuple(joints)
        self.source = getattr(fn, "__name__", "torque function")
        self.t_start = None
        self.t_end = None
        self.t = None

    def __call__(self, t: float) -> np.ndarray:
        tau = np.asarray(self.fn(t), dtype=float).reshape(-1)
        if tau.shape != (len(self.joints),):
            raise TorqueInputError(f"{self.source}({t!r}) returned {tau.size} torques; expected "
                                   f"{len(self.joints)} for joints {list(self.joints)}")
        if not np.all(np.isfinite(tau)):
            raise TorqueInputError(f"{self.source}({t!r}) returned non-finite torques {tau.tolist()}")
        return tau


TorqueInput = TorqueTable | TorqueFunction


def match_actuation(robot: ParallelRobot, columns: Sequence[str], actuation: str | None = None,
                    *, source: str = "torques") -> str:
    """The actuation set whose joints are exactly ``columns`` (any order).

    Args:
        columns: joint names of the torque columns.
        actuation: if given, the set the columns must match.
    Raises:
        TorqueInputError: unknown joints, duplicates, missing or extra joints (named),
            or no actuation set with these joints (the sets are listed).
    """
    cols = list(columns)
    dup = sorted({c for c in cols if cols.count(c) > 1})
    if dup:
        raise TorqueInputError(f"{source}: duplicate column(s) {dup}")
    unknown = [c for c in cols if c not in robot.joint_names]
    if unknown:
        raise TorqueInputError(f"{source}: column(s) {unknown} are not joints of robot "
                               f"'{robot.name}'; its joints: {robot.joint_names}")
    sets = robot.actuation_sets
    if actuation is not None:
        want = robot.actuation(actuation)
        missing = [j for j in want if j not in cols]
        extra = [c for c in cols if c not in want]
        if missing or extra:
            raise TorqueInputError(
                f"{source}: the columns do not match actuation set '{actuation}' {list(want)}"
                + (f"; missing {missing}" if missing else "")
                + (f"; not actuated {extra}" if extra else ""))
        return actuation
    for name, joints in sets.items():
        if set(joints) == set(cols):
            return name
    # the closest set: most joints in common, then fewest extra
    best = max(sets, key=lambda k: (len(set(sets[k]) & set(cols)), -len(set(cols) - set(sets[k])),
                                    -len(set(sets[k]) - set(cols))))
    missing = [j for j in sets[best] if j not in cols]
    never = [c for c in cols if not any(c in v for v in sets.values())]
    listing = "; ".join(f"{k}: {list(v)}" for k, v in sets.items())
    detail = []
    if never:
        detail.append(f"{never} {'is' if len(never) == 1 else 'are'} not actuated in any set")
    if missing:
        detail.append(f"closest set '{best}' also needs {missing}")
    raise TorqueInputError(f"{source}: the torque columns {cols} match no actuation set of robot "
                           f"'{robot.name}' ({'; '.join(detail)}); the sets: {listing}")


def load_torques_csv(path: str | Path, robot: ParallelRobot, actuation: str | None = None, *,
                     interpolation: str = "cubic") -> tuple[TorqueTable, str]:
    """Read a torques.csv (header ``t,<joint>,...`` [s, N*m]) for ``robot``.

    Returns:
        (table, actuation set name). The table's joints are in the actuation set's order.
    Raises:
        TorqueInputError: unreadable file, no ``t`` column, columns that match no
            actuation set, non-numeric or NaN values (line and column named), fewer
            than 2 rows, or time not strictly increasing (line named).
    """
    path = Path(path)
    chosen = {}

    def select(header):
        if "t" not in header:
            raise TorqueInputError(f"torques {path} has no 't' column; header is {header}")
        cols = [h for h in header if h != "t"]
        chosen["set"] = match_actuation(robot, cols, actuation, source=f"torques {path}")
        return ["t"] + list(robot.actuation(chosen["set"]))

    order, table = read_time_table(path, "torques", TorqueInputError, select)
    set_name = chosen["set"]
    return TorqueTable(table[:, 0], table[:, 1:], order[1:], interpolation=interpolation,
                       source=f"torques {path}"), set_name


# ======================================================================================
# results
# ======================================================================================
@dataclass
class SimulationResult:
    """A recorded simulation.

    Attributes:
        engine: 'pinocchio' or 'mujoco'; robot_name; actuated: joint names (n_act);
        t: recorded times [s], shape (n,); q: shape (n, nq); v: shape (n, nv);
        x: end-effector task coordinates, shape (n, n_task) [m, rad];
        loop_residual: max |phi(q)| of our loop closures at each record [m, rad],
        shape (n,); tau: torques applied at the recorded times, shape (n, n_act);
        dt: largest step [s]; steps: steps taken; wall_time_s: integration time [s];
        settings: engine settings (tolerances, integrator, solref...).
    """

    engine: str
    robot_name: str
    actuated: tuple[str, ...]
    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    x: np.ndarray
    loop_residual: np.ndarray
    tau: np.ndarray
    dt: float
    steps: int
    wall_time_s: float
    settings: dict = field(default_factory=dict)

    @property
    def max_loop_residual(self) -> float:
        """Largest loop residual over the run [m, rad]."""
        return float(np.max(self.loop_residual)) if len(self.loop_residual) else 0.0

    @property
    def us_per_step(self) -> float:
        """Mean wall time of one step, recording included [us]."""
        return 1e6 * self.wall_time_s / max(self.steps, 1)


def output_times(t0: float, t_end: float, dt: float, t_out) -> np.ndarray:
    """Recording times: ``t_out`` clipped to [t0, t_end], or every ``dt`` from t0."""
    if t_out is None:
        n = max(int(math.ceil((t_end - t0) / dt - 1e-9)), 1)
        return np.linspace(t0, t_end, n + 1)
    t_out = np.asarray(t_out, float)
    if t_out.ndim != 1 or t_out.size == 0 or np.any(np.diff(t_out) <= 0):
        raise SimulationError("the recording times must be a non-empty, strictly increasing "
                              "sequence")
    t_out = t_out[(t_out >= t0) & (t_out <= t_end + 1e-12 * max(1.0, abs(t_end)))]
    if t_out.size == 0 or t_out[0] > t0:
        t_out = np.concatenate([[t0], t_out])
    return t_out


def substeps(t_a: float, t_b: float, dt: float) -> tuple[int, float]:
    """(number, length) of equal steps of at most ``dt`` that cover [t_a, t_b]."""
    n = max(int(math.ceil((t_b - t_a) / dt * (1 - 1e-9))), 1)
    return n, (t_b - t_a) / n


def resolve_time_span(torques, t0, t_end, dt) -> tuple[float, float, float]:
    """(t0, t_end, dt): defaults from a torque table (its span, its sample interval).

    Raises:
        TorqueInputError: a span that leaves a torque table (t0 before its first
            sample or t_end after its last, beyond the table's 1e-9 relative margin):
            there are no torques to integrate there.
        SimulationError: a missing t_end or dt for a torque function, a bad step or
            t_end not after t0.
    """
    t0 = (torques.t_start if torques.t_start is not None else 0.0) if t0 is None else float(t0)
    if t_end is None:
        if torques.t_end is None:
            raise SimulationError("t_end is required with torques given as a function")
        t_end = torques.t_end
    t_end = float(t_end)
    if torques.t is not None:
        lo, hi = torques.t_start, torques.t_end
        margin = 1e-9 * (hi - lo)  # as TorqueTable.__call__
        if t_end > hi + margin:
            raise TorqueInputError(f"{torques.source}: the torques end at t = {hi!r} s, before "
                                   f"the requested end time {t_end!r} s; give an end time "
                                   f"<= {hi!r} s or torques up to {t_end!r} s")
        if t0 < lo - margin:
            raise TorqueInputError(f"{torques.source}: the torques start at t = {lo!r} s, after "
                                   f"the requested start time {t0!r} s; give torques from "
                                   f"{t0!r} s")
    if dt is None:
        if torques.t is None:
            raise SimulationError("dt is required with torques given as a function")
        dt = float(np.min(np.diff(torques.t)))
    if not (dt > 0 and math.isfinite(dt)):
        raise SimulationError(f"the step must be a positive number of seconds, got {dt!r}")
    if not t_end > t0:
        raise SimulationError(f"t_end = {t_end!r} s must be after t0 = {t0!r} s")
    from ..resources import check_steps  # refused before the work (issue 9)
    check_steps((t_end - t0) / dt, what=f"the simulation ({t_end - t0:.6g} s at dt = {dt:.3g} s)")
    return t0, float(t_end), float(dt)


# ======================================================================================
# our simulator
# ======================================================================================
class LoopEvaluator:
    """phi, K and gamma of a robot's loops, batched for speed (same values as
    :class:`~parallel_dyn.model.closures.LoopConstraints`).

    Point-like closures (planar_point, point, frame) have rows that are constant
    combinations of the two frames' world-aligned Jacobians and classical
    accelerations: all of them are computed with one selector matrix ``Sel``
    (m, 6 * n_frames) per call, ``K = Sel @ [J_f]``, ``gamma = Sel @ [a_f]``.
    Revolute closures use :class:`LoopClosure`'s own methods.
    """

    def __init__(self, robot: ParallelRobot):
        self.robot = robot
        loops = robot.loops
        frames: list[int] = []
        for c in loops.closures:
            for f in (c.frame_a_id, c.frame_b_id):
                if f not in frames:
                    frames.append(f)
        self.frames = frames
        m = loops.rows
        self.m = m
        sel = np.zeros((m, 6 * len(frames)))
        self.generic: list[tuple[object, slice]] = []
        self.rot_rows: list[tuple[object, slice]] = []
        for c, sl in zip(loops.closures, loops.slices):
            ia, ib = 6 * frames.index(c.frame_a_id), 6 * frames.index(c.frame_b_id)
            if c.kind == "planar_point":
                block = plane_basis(c.normal).T
                sel[sl, ia:ia + 3] += block
                sel[sl, ib:ib + 3] -= block
            elif c.kind == "point":
                sel[sl, ia:ia + 3] += np.eye(3)
                sel[sl, ib:ib + 3] -= np.eye(3)
            elif c.kind == "frame":
                sel[sl, ia:ia + 6] += np.eye(6)
                sel[sl, ib:ib + 6] -= np.eye(6)
                self.rot_rows.append((c, sl))
            else:
                self.generic.append((c, sl))
        self.sel = sel
        self.sel_pos = sel.reshape(m, len(frames), 6)[:, :, :3].reshape(m, -1)
        self._J = np.zeros((6 * len(frames), robot.model.nv))
        self._acc = np.zeros(6 * len(frames))

    def residual(self) -> np.ndarray:
        """phi, shape (m,) [m, rad]; needs frame placements in robot.data."""
        data = self.robot.data
        if self.m == 0:
            return np.zeros(0)
        oMf = data.oMf
        phi = self.sel_pos @ np.concatenate([oMf[f].translation for f in self.frames])
        for c, sl in self.rot_rows + self.generic:
            phi[sl] = c.residual(data)
        return phi

    def jacobian(self) -> np.ndarray:
        """K, shape (m, nv); needs joint Jacobians and frame placements."""
        model, data = self.robot.model, self.robot.data
        if self.m == 0:
            return np.zeros((0, model.nv))
        J, jac = self._J, pin.getFrameJacobian
        for i, f in enumerate(self.frames):
            J[6 * i:6 * i + 6] = jac(model, data, f, LWA)
        K = self.sel @ J
        for c, sl in self.generic:
            K[sl] = c.jacobian(model, data)
        return K

    def drift(self) -> np.ndarray:
        """gamma = K_dot v, shape (m,); needs forwardKinematics(q, v, 0) and placements."""
        model, data = self.robot.model, self.robot.data
        if self.m == 0:
            return np.zeros(0)
        acc, cla = self._acc, pin.getFrameClassicalAcceleration
        for i, f in enumerate(self.frames):
            acc[6 * i:6 * i + 6] = cla(model, data, f, LWA).vector
        g = self.sel @ acc
        for c, sl in self.generic:
            g[sl] = c.drift(model, data)
        return g


DYNAMICS = ("kkt", "rigid")
METHODS = ("rk4", "ab4")


def out_of_plane_problems(robot: ParallelRobot, q: np.ndarray) -> list[str]:
    """Planar-point closures that a 3D point constraint would over-constrain at q.

    A planar_point closure is equivalent to a 3D point closure only when the tree
    itself keeps the two frames in one plane: zero out-of-plane offset and a zero
    out-of-plane Jacobian row. Returns one line per closure where this fails.
    """
    model, data = robot.model, robot.data
    pin.computeJointJacobians(model, data, np.asarray(q, float))
    pin.updateFramePlacements(model, data)
    problems = []
    for c in robot.loops.closures:
        if c.kind != "planar_point":
            continue
        n = np.asarray(c.normal, float) / np.linalg.norm(c.normal)
        off = n @ (data.oMf[c.frame_a_id].translation - data.oMf[c.frame_b_id].translation)
        row = n @ (pin.getFrameJacobian(model, data, c.frame_a_id, LWA)[:3]
                   - pin.getFrameJacobian(model, data, c.frame_b_id, LWA)[:3])
        if abs(off) > 1e-9 or np.abs(row).max() > 1e-9:
            problems.append(
                f"planar_point closure '{c.name}': the tree does not keep its two frames in one "
                f"plane (out-of-plane offset {off:.3e} m, Jacobian row norm "
                f"{np.linalg.norm(row):.3e}), so a 3D point constraint would over-constrain it")
    return problems


class _RigidConstraintDynamics:
    """Pinocchio's C++ constrained dynamics (``constraintDynamics``) on 3D point
    constraints, one per point-like closure: the whole evaluation (kinematics,
    constraint Jacobian and drift, KKT) in one call.

    Planar closures become 3D points, whose out-of-plane rows are zero: the system
    is rank deficient and is solved by Pinocchio's proximal iterations
    (``ProximalSettings(accuracy, mu, max_iter)``; mu = 1e-12 converges in 2-3
    iterations, see pinocchio-notes.md). Only point and planar_point closures
    (checked planar) are accepted.
    """

    def __init__(self, robot: ParallelRobot, q_ref: np.ndarray, *, accuracy: float = 1e-13,
                 mu: float = 1e-12, max_iter: int = 20):
        model = robot.model
        bad = [f"closure '{c.name}' is of type {c.kind}" for c in robot.loops.closures
               if c.kind not in ("point", "planar_point")]
        bad += out_of_plane_problems(robot, q_ref)
        if bad:
            raise SimulationError("the 'rigid' dynamics takes point and planar point closures "
                                  "only; use dynamics='kkt': " + "; ".join(bad))
        self.cms = pin.StdVec_RigidConstraintModel()
        for c in robot.loops.closures:
            fa, fb = model.frames[c.frame_a_id], model.frames[c.frame_b_id]
            self.cms.append(pin.RigidConstraintModel(
                pin.ContactType.CONTACT_3D, model, fa.parentJoint, fa.placement,
                fb.parentJoint, fb.placement, LWA))
        self.cds = pin.StdVec_RigidConstraintData()
        for cm in self.cms:
            self.cds.append(cm.createData())
        self.data = model.createData()  # its own: the KKT path resizes robot.data's buffers
        pin.initConstraintDynamics(model, self.data, self.cms, self.cds)
        self.settings = pin.ProximalSettings(accuracy, mu, max_iter)

    def __call__(self, model, q, v, tau_tree):
        return pin.constraintDynamics(model, self.data, q, v, tau_tree, self.cms, self.cds,
                                      self.settings)


class ClosedLoopSimulator:
    """Our constrained simulator (see the module docstring for the scheme).

    Args:
        robot: the robot; actuated: names of the joints the torques drive.
        method: 'rk4' (classical Runge-Kutta, 4 evaluations per step, self-starting)
            or 'ab4' (fourth-order Adams-Bashforth, 1 evaluation per step, started
            and restarted by RK4 whenever the step length changes; for robots whose
            joints all have commutative configuration groups).
        dynamics: 'kkt' (our K and gamma, Pinocchio's ``forwardDynamics`` KKT solve;
            every closure type) or 'rigid' (Pinocchio's ``constraintDynamics`` on 3D
            point constraints, several times cheaper; point-like closures only).
        position_tol: projection tolerance on max |phi| [m, rad].
        max_drift: largest loop opening accepted in one step before projection [m, rad].
        max_newton: projection iterations before giving up.
        max_speed: a joint speed above this is reported as a divergence [rad/s, m/s].
        q_ref: configuration for the planarity check of dynamics='rigid', shape (nq,)
            (default: the first working mode's guess).
    """

    engine = "pinocchio"

    def __init__(self, robot: ParallelRobot, actuated: Sequence[str], *, method: str = "rk4",
                 dynamics: str = "kkt", position_tol: float = POSITION_TOL,
                 max_drift: float = MAX_DRIFT, max_newton: int = 10, max_speed: float = 1e6,
                 q_ref: np.ndarray | None = None):
        if method not in METHODS:
            raise SimulationError(f"unknown method '{method}'; valid methods: {', '.join(METHODS)}")
        if dynamics not in DYNAMICS:
            raise SimulationError(f"unknown dynamics '{dynamics}'; valid: {', '.join(DYNAMICS)}")
        self.robot = robot
        self.model, self.data = robot.model, robot.data
        self.actuated = tuple(actuated)
        self.iv = np.array([robot.v_index(j) for j in self.actuated], dtype=int)
        self.loops = LoopEvaluator(robot)
        self.method = method
        self.dynamics = dynamics
        self.position_tol = position_tol
        self.max_drift = max_drift
        self.max_newton = max_newton
        self.max_speed = max_speed
        self._zero = np.zeros(self.model.nv)
        self._tau_tree = np.zeros(self.model.nv)
        self._abelian = all(self.model.joints[j].nv == 1
                            or self.model.joints[j].shortname() == "JointModelTranslation"
                            for j in range(1, self.model.njoints))
        if method == "ab4" and not self._abelian:
            raise SimulationError("method 'ab4' needs joints with commutative configuration "
                                  "groups (revolute, prismatic, continuous); use 'rk4'")
        self._rigid = None
        if dynamics == "rigid" and self.loops.m:
            self._rigid = _RigidConstraintDynamics(
                robot, robot.working_mode().q_guess if q_ref is None else q_ref)
        nv = self.model.nv
        self._hv = np.zeros((4, nv))  # AB4 history (ring buffers)
        self._ha = np.zeros((4, nv))
        self._count = 0
        self._history_h = 0.0
        coef = np.array([55.0, -59.0, 37.0, -9.0]) / 24.0  # current, previous, ...
        self._ab_weights = np.zeros((4, 4))
        for slot in range(4):
            for lag in range(4):
                self._ab_weights[slot, (slot - lag) % 4] = coef[lag]
        self.evaluations = 0

    @property
    def settings(self) -> dict:
        """The settings, for reports."""
        return {"integrator": f"{self.method} + projection (Gauss-Newton on phi, v onto null(K))",
                "dynamics": self.dynamics, "position_tol": self.position_tol,
                "max_drift": self.max_drift, "max_newton": self.max_newton}

    # -- dynamics ---------------------------------------------------------------------
    def acceleration(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Constrained joint accelerations a, shape (nv,), for torques tau (n_act,).

        Loop forces are left in ``robot.data.lambda_c`` (Pinocchio's sign:
        M a + h = tau + K^T lambda_c); with dynamics='rigid', in the rigid solver's
        own data, as the 3D constraints' forces.
        """
        model, data = self.model, self.data
        self._tau_tree[self.iv] = tau
        self.evaluations += 1
        if self.loops.m == 0:
            return pin.aba(model, data, q, v, self._tau_tree).copy()
        if self._rigid is not None:
            return self._rigid(model, q, v, self._tau_tree).copy()
        pin.forwardKinematics(model, data, q, v, self._zero)
        pin.computeJointJacobians(model, data)
        pin.updateFramePlacements(model, data)
        K = self.loops.jacobian()
        gamma = self.loops.drift()
        return pin.forwardDynamics(model, data, q, v, self._tau_tree, K, gamma, 0.0).copy()

    def _tangent(self, q: np.ndarray, y: np.ndarray, v: np.ndarray) -> np.ndarray:
        """dy/dt for q(t) = integrate(q, y(t)) moving with velocity v (RKMK)."""
        if self._abelian:
            return v
        Jy = pin.dIntegrate(self.model, q, y, pin.ArgumentPosition.ARG1)
        return np.linalg.solve(Jy, v)

    def rk4(self, q: np.ndarray, v: np.ndarray, t: float, h: float, torques,
            a1: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """One classical Runge-Kutta step of length h [s], without projection.

        Args:
            a1: the acceleration at (q, v, t) if already known.
        """
        integ = pin.integrate
        model = self.model
        if a1 is None:
            a1 = self.acceleration(q, v, torques(t))
        y2 = 0.5 * h * v
        v2 = v + 0.5 * h * a1
        q2 = integ(model, q, y2)
        tm = torques(t + 0.5 * h)
        a2 = self.acceleration(q2, v2, tm)
        d2 = self._tangent(q, y2, v2)
        y3 = 0.5 * h * d2
        v3 = v + 0.5 * h * a2
        q3 = integ(model, q, y3)
        a3 = self.acceleration(q3, v3, tm)
        d3 = self._tangent(q, y3, v3)
        y4 = h * d3
        v4 = v + h * a3
        q4 = integ(model, q, y4)
        a4 = self.acceleration(q4, v4, torques(t + h))
        d4 = self._tangent(q, y4, v4)
        q_new = integ(model, q, (h / 6.0) * (v + 2.0 * d2 + 2.0 * d3 + d4))
        v_new = v + (h / 6.0) * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        return q_new, v_new

    def ab4(self, q: np.ndarray, v: np.ndarray, t: float, h: float,
            torques) -> tuple[np.ndarray, np.ndarray]:
        """One fourth-order Adams-Bashforth step (RK4 while fewer than 3 past steps
        of the same length h are known), without projection.

        The past velocities and accelerations sit in ring buffers of 4 rows; the
        weights (55, -59, 37, -9)/24 are applied by one matrix product each.
        """
        a = self.acceleration(q, v, torques(t))
        if self._count and abs(h - self._history_h) > 1e-9 * h:
            self._count = 0
        self._history_h = h
        slot = self._count % 4
        self._hv[slot] = v
        self._ha[slot] = a
        self._count += 1
        if self._count < 4:
            return self.rk4(q, v, t, h, torques, a1=a)
        w = self._ab_weights[slot] * h
        return pin.integrate(self.model, q, w @ self._hv), v + w @ self._ha

    # -- projection -------------------------------------------------------------------
    def project(self, q: np.ndarray, v: np.ndarray, *, t: float = float("nan"),
                max_residual: float = math.inf) -> tuple[np.ndarray, np.ndarray, float]:
        """Project (q, v) onto phi(q) = 0 and K(q) v = 0.

        When the residual is already tiny (below ``1e3 * position_tol``), one
        Gauss-Newton correction is taken: what it leaves is of the order of the
        curvature of phi times the residual squared (1e-22 here), far below
        ``position_tol``, and the velocity is projected with the same K. Larger
        residuals (fast motions, a start state) are iterated to ``position_tol``
        with K re-evaluated and the residual checked at every iteration.

        Args:
            max_residual: a residual above this before projection raises
                :class:`SimulationError` (the step was too large).
        Returns:
            (q, v, residual before projection [m, rad]).
        Raises:
            SimulationError: too large a residual, or Gauss-Newton does not converge.
        """
        model, data, loops = self.model, self.data, self.loops
        if loops.m == 0:
            return q, v, 0.0
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        phi = loops.residual()
        before = float(abs(phi).max())
        if not before <= max_residual:
            raise SimulationError(
                f"the loops opened by {before:.3e} (m or rad) in one step, more than "
                f"max_drift = {max_residual:.1e}: the step is too large for this motion "
                "(reduce dt) or the motion diverges", t=t, engine=self.engine)
        K = loops.jacobian()
        if before > 1e3 * self.position_tol:
            res = before
            for it in range(self.max_newton):
                q = pin.integrate(model, q, -K.T @ np.linalg.solve(K @ K.T, phi))
                pin.computeJointJacobians(model, data, q)
                pin.updateFramePlacements(model, data)
                phi = loops.residual()
                K = loops.jacobian()
                res = float(abs(phi).max())
                if res <= self.position_tol:
                    break
            else:
                raise SimulationError(
                    f"the position projection does not converge (loop residual {res:.3e} "
                    f"after {self.max_newton} Gauss-Newton iterations): the configuration is "
                    "singular or far from the loops", t=t, engine=self.engine)
            return q, v - K.T @ np.linalg.solve(K @ K.T, K @ v), before
        if before > self.position_tol:
            x = np.linalg.solve(K @ K.T, np.column_stack([phi, K @ v]))
            return pin.integrate(model, q, -K.T @ x[:, 0]), v - K.T @ x[:, 1], before
        return q, v - K.T @ np.linalg.solve(K @ K.T, K @ v), before

    # -- start state ------------------------------------------------------------------
    def check_start(self, q0: np.ndarray, v0: np.ndarray, *, t0: float = 0.0,
                    tol: float = START_TOL) -> tuple[np.ndarray, np.ndarray]:
        """Validate a start state and project it exactly onto the loops.

        Raises:
            SimulationError: wrong shapes, non-finite values, loop residual above
                ``tol`` [m, rad], or loop velocity |K v0| above ``tol`` times (1 + |v0|).
        """
        model = self.model
        q0 = np.asarray(q0, float).reshape(-1)
        v0 = np.asarray(v0, float).reshape(-1)
        if q0.shape != (model.nq,) or v0.shape != (model.nv,):
            raise SimulationError(f"the start state has shapes q {q0.shape}, v {v0.shape}; "
                                  f"expected ({model.nq},), ({model.nv},)", t=t0)
        if not (np.all(np.isfinite(q0)) and np.all(np.isfinite(v0))):
            raise SimulationError("the start state has non-finite values", t=t0)
        pin.computeJointJacobians(model, self.data, q0)
        pin.updateFramePlacements(model, self.data)
        phi = self.loops.residual()
        res = float(np.max(np.abs(phi))) if phi.size else 0.0
        if res > tol:
            worst = int(np.argmax(np.abs(phi)))
            name = next(c.name for c, sl in zip(self.robot.loops.closures, self.robot.loops.slices)
                        if sl.start <= worst < sl.stop)
            raise SimulationError(
                f"the start state violates the loop closures: |phi| = {res:.3e} (m or rad) at "
                f"loop '{name}', tolerance {tol:.1e}; start from an assembled configuration "
                "(parallel_dyn.kinematics.solvers.assemble)", t=t0)
        if phi.size:
            kv = float(np.max(np.abs(self.loops.jacobian() @ v0)))
            if kv > tol * (1.0 + float(np.max(np.abs(v0)))):
                raise SimulationError(
                    f"the start velocity opens the loops: |K v0| = {kv:.3e}, tolerance "
                    f"{tol:.1e}; use a velocity in null(K) (velocity_from_task)", t=t0)
        q, v, _ = self.project(q0, v0, t=t0)
        return q, v

    # -- run --------------------------------------------------------------------------
    def step(self, q: np.ndarray, v: np.ndarray, t: float, h: float,
             torques) -> tuple[np.ndarray, np.ndarray]:
        """One step of length h [s] from (q, v) at t: integration, checks, projection.

        Raises:
            SimulationError: non-finite state, loops opened by more than max_drift,
                projection failure or runaway speed, with the time of the step's end.
        """
        if self.method == "ab4":
            q_new, v_new = self.ab4(q, v, t, h, torques)
        else:
            q_new, v_new = self.rk4(q, v, t, h, torques)
        te = t + h
        if not math.isfinite(q_new.sum() + v_new.sum()):
            raise SimulationError("the state became non-finite (NaN or inf): the step is too "
                                  "large or the mechanism is singular", t=te, engine=self.engine)
        q_new, v_new, _ = self.project(q_new, v_new, t=te, max_residual=self.max_drift)
        if float(abs(v_new).max()) > self.max_speed:
            raise SimulationError(f"a joint speed exceeds {self.max_speed:g}: the integration "
                                  "diverges", t=te, engine=self.engine)
        return q_new, v_new

    def run(self, torques: TorqueInput, q0: np.ndarray, v0: np.ndarray, *, t0: float | None = None,
            t_end: float | None = None, dt: float | None = None,
            t_out=None) -> SimulationResult:
        """Integrate from (q0, v0) at t0 to t_end, recording at ``t_out``.

        Args:
            torques: a :class:`TorqueTable` or :class:`TorqueFunction` for ``actuated``.
            q0, v0: closed start state, shapes (nq,), (nv,).
            t0, t_end: time span [s] (default: the torque table's).
            dt: largest step [s] (default: the table's sample interval); steps are
                shortened to land exactly on every recording time.
            t_out: recording times [s] (default: the table's times when dt is not
                given, else every dt from t0, and t_end).
        Raises:
            SimulationError: bad start state, divergence (with its time).
            TorqueInputError: torque columns that are not this simulator's joints.
        """
        check_torques(torques, self.actuated)
        if t_out is None and dt is None and torques.t is not None:
            t_out = torques.t
        t0, t_end, dt = resolve_time_span(torques, t0, t_end, dt)
        times = output_times(t0, t_end, dt, t_out)
        q, v = self.check_start(q0, v0, t0=t0)
        self._count = 0
        rec = _Recorder(self.robot, len(times), len(self.actuated))
        rec.add(0, times[0], q, v, torques(times[0]))
        steps = 0
        wall = time.perf_counter()
        t = times[0]
        for k in range(1, len(times)):
            n, h = substeps(t, times[k], dt)
            for s in range(n):
                q, v = self.step(q, v, t + s * h, h, torques)
            steps += n
            t = times[k]
            rec.add(k, t, q, v, torques(t))
        wall = time.perf_counter() - wall
        return rec.result(self.engine, self.actuated, dt, steps, wall, self.settings)


def check_torques(torques, actuated: Sequence[str]) -> None:
    """Raise TorqueInputError unless the torque input drives exactly ``actuated``, in order."""
    if not isinstance(torques, (TorqueTable, TorqueFunction)):
        raise TorqueInputError("torques must be a TorqueTable or a TorqueFunction, got "
                               f"{type(torques).__name__}")
    if tuple(torques.joints) != tuple(actuated):
        raise TorqueInputError(f"the torques drive {list(torques.joints)} but the simulator "
                               f"actuates {list(actuated)}")


class _Recorder:
    """Fills the arrays of a SimulationResult; loop residual and EE from our model."""

    def __init__(self, robot: ParallelRobot, n: int, n_act: int):
        self.robot = robot
        model = robot.model
        self.t = np.zeros(n)
        self.q = np.zeros((n, model.nq))
        self.v = np.zeros((n, model.nv))
        self.x = np.zeros((n, robot.task.size))
        self.res = np.zeros(n)
        self.tau = np.zeros((n, n_act))

    def add(self, k: int, t: float, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> None:
        robot = self.robot
        pin.framesForwardKinematics(robot.model, robot.data, q)
        phi = robot.loops.residual(robot.data)
        self.t[k], self.q[k], self.v[k], self.tau[k] = t, q, v, tau
        self.x[k] = robot.task.value(robot.data)
        self.res[k] = float(np.max(np.abs(phi))) if phi.size else 0.0

    def result(self, engine, actuated, dt, steps, wall, settings) -> SimulationResult:
        return SimulationResult(engine, self.robot.name, tuple(actuated), self.t, self.q, self.v,
                                self.x, self.res, self.tau, dt, steps, wall, dict(settings))


# ======================================================================================
# one entry point for both engines
# ======================================================================================
ENGINES = ("pinocchio", "mujoco")


def rest_state(robot: ParallelRobot, working_mode: str | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(q0, v0): the working mode's configuration closed by Newton, at rest."""
    from ..kinematics.solvers import assemble
    q0 = assemble(robot, robot.working_mode(working_mode).q_guess)
    return q0, np.zeros(robot.model.nv)


def simulate(robot: ParallelRobot, torques: TorqueInput | Callable, *, q0=None, v0=None,
             actuation: str | None = None, engine: str = "pinocchio", t0: float | None = None,
             t_end: float | None = None, dt: float | None = None, t_out=None,
             **options) -> SimulationResult:
    """Simulate ``robot`` under ``torques`` in one engine.

    Args:
        torques: a TorqueTable, a TorqueFunction, or a callable ``tau(t)`` for the
            actuation set (``actuation`` or the robot's first).
        q0, v0: start state, shapes (nq,), (nv,) (default: the first working mode at rest).
        engine: 'pinocchio' (ours) or 'mujoco' (the exported MJCF model).
        t0, t_end, dt, t_out: see :meth:`ClosedLoopSimulator.run`.
        options: engine settings (ClosedLoopSimulator's keyword arguments, or
            :class:`parallel_dyn.simulation.mujoco_engine.MujocoSimulator`'s).
    Raises:
        SimulationError, TorqueInputError, ExportError (MuJoCo model).
    """
    from ..validation import check_number, require_robot
    require_robot(robot)
    if engine not in ENGINES:
        raise SimulationError(f"unknown engine '{engine}'; valid engines: {', '.join(ENGINES)}")
    for name, value in (("dt", dt), ("t0", t0), ("t_end", t_end)):
        if value is not None:
            check_number(name, value, "time", positive=name == "dt", error=SimulationError)
    if isinstance(torques, (TorqueTable, TorqueFunction)):
        set_name = match_actuation(robot, torques.joints, actuation)
        joints = robot.actuation(set_name)
        if tuple(torques.joints) != tuple(joints):
            raise TorqueInputError(f"order the torque columns as the actuation set: {list(joints)}")
    elif callable(torques):
        set_name = actuation
        joints = robot.actuation(actuation)
        torques = TorqueFunction(torques, joints)
    else:
        raise TorqueInputError(f"torques must be a table or a callable, got {type(torques).__name__}")
    if q0 is None:
        q0, v_rest = rest_state(robot)
        v0 = v_rest if v0 is None else v0
    elif v0 is None:
        v0 = np.zeros(robot.model.nv)
    if engine == "pinocchio":
        sim = ClosedLoopSimulator(robot, joints, **options)
    else:
        from .mujoco_engine import MujocoSimulator
        sim = MujocoSimulator(robot, actuation=set_name, **options)
    return sim.run(torques, q0, v0, t0=t0, t_end=t_end, dt=dt, t_out=t_out)
