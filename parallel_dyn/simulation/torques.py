"""Actuator torques as a function of time: the input of both engines.

- :class:`TorqueTable`: torques sampled in time (a torques.csv), interpolated by a
  not-a-knot cubic spline (fourth-order accurate, like our integrator) or linearly; a
  time given twice is a jump (the value just before it, then just after it), each
  piece between jumps interpolated on its own;
- :class:`TorqueFunction`: any callable ``tau(t) -> (n_act,)``, checked at every call;
- :func:`load_torques_csv`, :func:`match_actuation`: a torques file and the
  actuation set its columns drive;
- :func:`check_torques`: an engine's check that the input drives its joints.

Units are SI: t [s], tau [N*m or N].
"""
from __future__ import annotations

import bisect
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from ..errors import TorqueInputError
from ..fileio import read_time_table
from ..model.robot import ParallelRobot
from ..tolerances import TIME_REL_TOL
from ..validation import BOUNDS  # plausible magnitudes, before any arithmetic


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


def _coefficients(t: np.ndarray, tau: np.ndarray, interpolation: str) -> np.ndarray:
    """Per-interval polynomial coefficients (n-1, 4, n_act) of one piece's interpolant."""
    dx = np.diff(t)[:, None]
    m = np.diff(tau, axis=0) / dx
    if interpolation == "cubic" and len(t) >= 4:
        s = _spline_slopes(t, tau)
        c2 = (3 * m - 2 * s[:-1] - s[1:]) / dx
        c3 = (s[:-1] + s[1:] - 2 * m) / dx ** 2
        return np.stack([tau[:-1], s[:-1], c2, c3], axis=1)
    return np.stack([tau[:-1], m, 0 * m, 0 * m], axis=1)


class TorqueTable:
    """Actuator torques sampled in time, interpolated between the samples.

    Args:
        t: sample times [s], shape (n,), increasing, n >= 2; a time given twice in a
            row is a jump: the first row holds the torques just before it, the second
            those just after it (a bang-bang law's torques). Each piece between jumps is
            interpolated on its own; the table is right-continuous (``__call__``) and
            :meth:`left` gives the value just before a time. The engines step on the
            jumps, the end of a step taking the value just before it.
        tau: torques [N*m or N], shape (n, n_act), finite.
        joints: actuated joint names, length n_act (the columns of ``tau``).
        interpolation: 'cubic' (not-a-knot spline, needs n >= 4 per piece, else
            linear; error O(h^4)) or 'linear' (error O(h^2)).
    Raises:
        TorqueInputError: shapes, NaN/inf values, time decreasing or given three times.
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
        big = np.argwhere(np.abs(np.column_stack([t / BOUNDS["time"], tau / BOUNDS["torque"]])) > 1)
        if big.size:
            k, col = big[0]
            name = "t" if col == 0 else self.joints[col - 1]
            raise TorqueInputError(f"{source}: sample {k} has {name} = "
                                   f"{(np.column_stack([t, tau]))[k, col]:.6g}, beyond the plausible "
                                   f"magnitude ({BOUNDS['time']:.0e} s, {BOUNDS['torque']:.0e} N*m)")
        step = np.diff(t)
        dec = np.nonzero((step < 0) | ((step == 0) & np.r_[False, step[:-1] == 0]))[0]
        if dec.size or (len(t) > 1 and (step[0] == 0 or step[-1] == 0)):
            k = int(dec[0]) if dec.size else (0 if step[0] == 0 else len(t) - 2)
            raise TorqueInputError(f"{source}: time is not increasing at sample {k + 1} (t = "
                                   f"{float(t[k + 1])!r} after {float(t[k])!r}; a time may be "
                                   "given twice, for a jump, but not thrice, nor at either end)")
        if interpolation not in ("cubic", "linear"):
            raise TorqueInputError(f"unknown interpolation '{interpolation}'; valid: cubic, linear")
        if interpolation == "cubic" and len(t) < 4:
            interpolation = "linear"
        self.t = t
        self.tau = tau
        self.interpolation = interpolation
        cut = np.nonzero(step == 0)[0]                 # rows k, k+1 at the same time
        #: jump times [s], shape (j,)
        self.jumps = t[cut]
        #: sample index ranges [start, stop) of the pieces between jumps
        self.pieces = list(zip(np.r_[0, cut + 1].tolist(), np.r_[cut + 1, len(t)].tolist()))
        self._coef = np.zeros((len(t) - 1, 4, tau.shape[1]))
        for a, b in self.pieces:
            self._coef[a:b - 1] = _coefficients(t[a:b], tau[a:b], interpolation)
        for k in cut:                                  # zero-length interval: the value after
            self._coef[k, 0] = tau[k + 1]
        self._knots = t.tolist()
        self._last = 0

    @property
    def times(self) -> np.ndarray:
        """The sample times without repeats [s]."""
        return np.unique(self.t)

    def left(self, t: float) -> np.ndarray:
        """Torques just before time t [s] (the value of the piece ending at t), shape (n_act,)."""
        if not self.jumps.size:
            return self(t)
        k = bisect.bisect_left(self._knots, t) - 1
        if k < 0 or self._knots[k + 1] != t or t not in self.jumps:
            return self(t)
        c = self._coef[k]
        x = t - self._knots[k]
        return c[0] + x * (c[1] + x * (c[2] + x * c[3]))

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
            TorqueInputError: t outside [t_start, t_end] (beyond a relative margin of TIME_REL_TOL).
        """
        knots = self._knots
        span = knots[-1] - knots[0]
        if t < knots[0] - TIME_REL_TOL * span or t > knots[-1] + TIME_REL_TOL * span:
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
        self.times = None
        self.jumps = np.zeros(0)

    def left(self, t: float) -> np.ndarray:
        """The torques at t (a function has no jumps)."""
        return self(t)

    def __call__(self, t: float) -> np.ndarray:
        try:
            value = self.fn(t)
        except Exception as exc:  # the user's function: its error, named, chained
            raise TorqueInputError(f"{self.source}({float(t)!r}) raised {type(exc).__name__}: "
                                   f"{exc}") from exc
        try:
            tau = np.asarray(value, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise TorqueInputError(f"{self.source}({float(t)!r}) returned {value!r:.80}, not numbers "
                                   f"(expected {len(self.joints)} torques [N*m or N])") from None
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

    order, table = read_time_table(path, "torques", TorqueInputError, select, jumps=True)
    set_name = chosen["set"]
    return TorqueTable(table[:, 0], table[:, 1:], order[1:], interpolation=interpolation,
                       source=f"torques {path}"), set_name


def check_torques(torques, actuated: Sequence[str]) -> None:
    """Raise TorqueInputError unless the torque input drives exactly ``actuated``, in order."""
    if not isinstance(torques, (TorqueTable, TorqueFunction)):
        raise TorqueInputError("torques must be a TorqueTable or a TorqueFunction, got "
                               f"{type(torques).__name__}")
    if tuple(torques.joints) != tuple(actuated):
        raise TorqueInputError(f"the torques drive {list(torques.joints)} but the simulator "
                               f"actuates {list(actuated)}")
