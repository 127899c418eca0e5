"""A recorded log: actuated joint positions and motor torques, turned into a closed motion.

Accepted sources (docs/identification.md "The log"):

- a CSV file: ``t`` [s] (uniform rate), ``<joint>_q`` for the actuated joints
  [rad or m] (optionally ``<joint>_v``, ``<joint>_a`` [/s, /s^2], and any other joint's
  ``_q``/``_v``/``_a``, read and not used), ``tau_<joint>`` for the motors [N*m or N]:
  the columns ``simulate``'s simulation.csv has; any other column is an error (except
  in a file named simulation.csv, which holds more);
- an ``inverse-dynamics`` output folder: its joints.csv and torques.csv
  (:mod:`parallel_dyn.report.tables`), same times;
- a ``simulate`` output folder: its simulation.csv.

The motion: when the log gives every joint's q, v, a and they close the loops (an
inverse-dynamics folder), they are used as they are; otherwise the positions of a
non-redundant subset of the measured actuated joints drive the closed-loop kinematics
(:func:`parallel_dyn.kinematics.motions.joint_space_motion`), which gives every other
joint. Their rates and accelerations are the log's when it has
them (``derivatives='auto'`` or ``'log'``), else the positions are low-pass filtered
without phase (Butterworth, ``scipy.signal.butter`` + ``filtfilt``, cut-off
``cutoff_hz``) and differentiated (fourth-order central differences); the torques are then filtered
by the same filter, the ends (four cut-off periods each) dropped, and every
``decimate``-th sample kept.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import AssemblyError, IdentificationError, InvalidArgumentError, SingularityError
from ..fileio import read_time_table
from ..kinematics.closed_motion import check_closed_motion
from ..kinematics.solvers import KinematicTrajectory, solve_actuated
from ..model.robot import ParallelRobot
from ..tolerances import LOG_POSITION_TOL, LOG_TIME_UNIFORMITY
from ..validation import check_choice, require_robot

#: Default cut-off of the zero-phase low-pass filter [Hz].
DEFAULT_CUTOFF_HZ = 10.0
#: Order of the Butterworth filter (applied twice by filtfilt).
FILTER_ORDER = 4
#: Padding of filtfilt and samples dropped at each end, in cut-off periods.
PAD_PERIODS = 6
TRIM_PERIODS = 4
#: Fewest samples a log must keep after filtering and decimation.
MIN_SAMPLES = 20


@dataclass
class Log:
    """A log ready for identification.

    Attributes:
        source: where it was read; actuated: the motors (n_act); driving: the
        non-redundant subset whose positions drive the kinematics;
        tau: motor torques [N*m or N], shape (n, n_act); motion: every joint's q, v, a;
        settings: how it was processed (derivatives, cutoff_hz, decimate, rate_hz,
        samples read).
    """

    source: str
    actuated: tuple[str, ...]
    driving: tuple[str, ...]
    tau: np.ndarray
    motion: KinematicTrajectory
    settings: dict = field(default_factory=dict)

    @property
    def t(self) -> np.ndarray:
        return self.motion.t


def _fail(source, message: str):
    raise IdentificationError(f"log {source}: {message}")


def read_columns(path: str | Path) -> tuple[str, dict]:
    """The log's columns {name: values (n,)} from a CSV or an output folder."""
    path = Path(path)

    def table(p, keep=None):
        def select(header):
            if not header or header[0] != "t":
                _fail(p, f"the first column must be 't' [s], got {header[:1]}")
            return [h for h in header if keep is None or keep(h)]
        cols, tab = read_time_table(p, "log", IdentificationError, select)
        return dict(zip(cols, tab.T))

    if path.is_dir():
        if (path / "joints.csv").is_file() and (path / "torques.csv").is_file():
            joints, torques = table(path / "joints.csv"), table(path / "torques.csv")
            if len(joints["t"]) != len(torques["t"]) or \
                    np.any(np.abs(joints["t"] - torques["t"]) > 1e-12 * (1 + np.abs(joints["t"]))):
                _fail(path, "joints.csv and torques.csv do not have the same times")
            cols = dict(joints)
            cols.update({f"tau_{k}": v for k, v in torques.items() if k != "t"})
            return str(path), cols
        if (path / "simulation.csv").is_file():
            return str(path), table(path / "simulation.csv")
        _fail(path, "is a folder without joints.csv + torques.csv (inverse-dynamics) or "
                    "simulation.csv (simulate); give one of those or a log CSV")
    if not path.is_file():
        _fail(path, "does not exist")
    return str(path), table(path)


def _check_columns(robot: ParallelRobot, source, cols: dict, strict: bool) -> None:
    names = set(robot.joint_names)
    unknown = []
    for c in cols:
        if c == "t":
            continue
        if c.startswith("tau_") and c[4:] in names:
            continue
        base, _, kind = c.rpartition("_")
        if base in names and (kind in ("q", "v", "a") or kind[:1] in "qva" and kind[1:].isdigit()):
            continue
        unknown.append(c)
    if unknown and strict:
        _fail(source, f"unknown column(s) {unknown}: a log has t, <joint>_q (optionally "
                      "<joint>_v, <joint>_a) and tau_<joint>, with joints of robot "
                      f"'{robot.name}': {sorted(names)}")


def _actuated_set(robot: ParallelRobot, source, cols: dict, actuation: str | None):
    measured = tuple(c[4:] for c in cols if c.startswith("tau_"))
    if actuation is not None:
        joints = robot.actuation(actuation)
        missing = [f"tau_{j}" for j in joints if f"tau_{j}" not in cols]
        if missing:
            _fail(source, f"missing torque column(s) {missing} of actuation set '{actuation}'")
        return joints
    for name, joints in robot.actuation_sets.items():
        if set(joints) == set(measured):
            return joints
    _fail(source, f"its torque columns {[f'tau_{j}' for j in measured]} are no actuation set "
                  f"of robot '{robot.name}'; sets: " +
          "; ".join(f"{k}: {', '.join('tau_' + j for j in v)}" for k, v in
                    robot.actuation_sets.items()))


def _driving_set(robot: ParallelRobot, source, cols: dict, actuated) -> tuple[str, ...]:
    have = [j for j in actuated if f"{j}_q" in cols]
    for name in (robot.actuation_name("non_redundant"), *robot.actuation_sets):
        joints = robot.actuation_sets[name]
        if len(joints) == robot.dof and all(j in have for j in joints):
            return joints
    _fail(source, f"missing position columns: the kinematics needs the positions of a "
                  f"non-redundant actuated set ({', '.join(j + '_q' for j in actuated)}); "
                  f"the log has {[j + '_q' for j in have]}")


def _check_time(source, t: np.ndarray) -> float:
    dt = np.diff(t)
    if np.any(dt <= 0):
        k = int(np.nonzero(dt <= 0)[0][0])
        _fail(source, f"time is not increasing at row {k + 2} (t = {t[k + 1]:.9g} after {t[k]:.9g})")
    mean = (t[-1] - t[0]) / (len(t) - 1)
    dev = np.abs(dt - mean).max() / mean
    if dev > LOG_TIME_UNIFORMITY:
        k = int(np.argmax(np.abs(dt - mean)))
        _fail(source, f"uneven time steps (step {dt[k]:.6g} s at row {k + 2}, mean {mean:.6g} s: "
                      f"{dev:.1e} relative, more than {LOG_TIME_UNIFORMITY:g}); filtering and "
                      "differentiation need a fixed rate: resample the log")
    return mean


def derivative(x: np.ndarray, dt: float) -> np.ndarray:
    """d/dt along axis 0 by the fourth-order central difference
    ``(-x[k+2] + 8 x[k+1] - 8 x[k-1] + x[k-2]) / (12 dt)`` (error ``(w dt)^4 / 30`` of a
    sinusoid of angular frequency w, against ``(w dt)^2 / 6`` for the second-order one);
    np.gradient's second-order formulas at the two samples of each end (which the
    filtered path drops anyway)."""
    out = np.gradient(x, dt, axis=0, edge_order=2)
    if len(x) >= 5:
        out[2:-2] = (-x[4:] + 8 * x[3:-1] - 8 * x[1:-3] + x[:-4]) / (12 * dt)
    return out


def lowpass(x: np.ndarray, rate_hz: float, cutoff_hz: float) -> np.ndarray:
    """Zero-phase Butterworth low-pass along axis 0 (``filtfilt``), shape of x."""
    from scipy.signal import butter, filtfilt  # deferred: slow to import, on the CLI start-up path
    b, a = butter(FILTER_ORDER, cutoff_hz / (0.5 * rate_hz))
    # padded (odd extension) by several time constants, so the ends' transient is small
    pad = min(len(x) - 1, int(np.ceil(PAD_PERIODS * rate_hz / cutoff_hz)))
    return filtfilt(b, a, x, axis=0, padlen=pad)


def read_log(robot: ParallelRobot, source: str | Path, *, actuation: str | None = None,
             derivatives: str = "auto", cutoff_hz: float | None = None,
             decimate: int | None = None, working_mode: str | None = None,
             strict: bool | None = None) -> Log:
    """Read a log and reconstruct every joint's motion (module docstring).

    Args:
        source: a CSV file or an inverse-dynamics / simulate output folder.
        actuation: the actuation set of the torque columns (default: the set with
            exactly the log's ``tau_`` columns).
        derivatives: 'auto' (the log's rates and accelerations of the driving joints
            when it has both, else filtered differentiation), 'log' (required) or
            'filter' (always filter, ignoring the log's derivatives).
        cutoff_hz: the filter's cut-off [Hz] (default :data:`DEFAULT_CUTOFF_HZ`; it must
            be below 0.45 of the sample rate).
        decimate: keep every k-th sample (default 1 with the log's derivatives, else
            the largest k keeping 2 samples per cut-off period: the filtered noise of
            samples nearer than that is correlated).
        strict: refuse unknown columns (default: for a CSV file other than a simulate
            output's simulation.csv, not for a folder).
    Raises:
        IdentificationError: naming the column, row, time or option at fault.
    """
    require_robot(robot)
    check_choice("derivatives", derivatives, ("auto", "log", "filter"))
    src, cols = read_columns(source)
    if strict is None:   # a simulate output's own file holds more columns: not a user log
        strict = Path(source).is_file() and Path(source).name != "simulation.csv"
    _check_columns(robot, src, cols, strict)
    actuated = _actuated_set(robot, src, cols, actuation)
    driving = _driving_set(robot, src, cols, actuated)
    t = cols["t"]
    rate = 1.0 / _check_time(src, t)
    q = np.column_stack([cols[f"{j}_q"] for j in driving])
    tau = np.column_stack([cols[f"tau_{j}"] for j in actuated])
    has = all(f"{j}_v" in cols and f"{j}_a" in cols for j in driving)
    if derivatives == "log" and not has:
        _fail(src, f"derivatives='log' needs {[f'{j}_v' for j in driving]} and "
                   f"{[f'{j}_a' for j in driving]}")
    use_log = has and derivatives != "filter"
    settings = {"samples_read": int(len(t)), "rate_hz": float(rate),
                "derivatives": "log" if use_log else "filtered"}
    if use_log:
        v = np.column_stack([cols[f"{j}_v"] for j in driving])
        a = np.column_stack([cols[f"{j}_a"] for j in driving])
        k = 1 if decimate is None else int(decimate)
        lo, hi = 0, len(t)
    else:
        fc = DEFAULT_CUTOFF_HZ if cutoff_hz is None else float(cutoff_hz)
        if not (np.isfinite(fc) and 0 < fc < 0.45 * rate):
            _fail(src, f"the cut-off {fc:g} Hz must be positive and below 0.45 of the sample "
                       f"rate {rate:g} Hz (--cutoff)")
        trim = int(np.ceil(TRIM_PERIODS * rate / fc))
        if len(t) < 2 * trim + MIN_SAMPLES:
            _fail(src, f"too short: {len(t)} samples; filtering at {fc:g} Hz drops {trim} at "
                       f"each end and {MIN_SAMPLES} must remain")
        dt = 1.0 / rate
        qf = lowpass(q, rate, fc)
        v = derivative(qf, dt)
        a = derivative(v, dt)
        q, tau = qf, lowpass(tau, rate, fc)
        # kept samples 1 / (2 fc) apart: the filtered noise is correlated over about that
        # time, and least squares' deviations assume independent samples
        k = max(1, int(rate // (2 * fc))) if decimate is None else int(decimate)
        lo, hi = trim, len(t) - trim
        settings.update(cutoff_hz=fc, filter=f"Butterworth order {FILTER_ORDER}, zero phase "
                                             "(filtfilt), on positions and torques")
    if k < 1:
        _fail(src, f"decimation must be a positive integer, got {k}")
    keep = np.arange(lo, hi, k)
    if len(keep) < MIN_SAMPLES:
        _fail(src, f"too short: {len(keep)} samples after filtering and decimation (at least "
                   f"{MIN_SAMPLES})")
    settings.update(decimate=k, samples=int(len(keep)))
    motion = _given_motion(robot, cols, keep) if use_log else None
    settings["kinematics"] = "the log's (every joint, closed)" if motion is not None else \
        f"closed-loop kinematics from {', '.join(driving)}"
    if motion is None:
        motion = _closed_motion(robot, src, t[keep], q[keep], v[keep], a[keep], driving,
                                working_mode)
    _check_redundant(robot, src, cols, motion, actuated, driving, keep)
    return Log(src, tuple(actuated), tuple(driving), tau[keep], motion, settings)


def _given_motion(robot, cols, keep) -> KinematicTrajectory | None:
    """Every joint's q, v, a as the log gives them (joints.csv of inverse-dynamics), when
    it gives them all for one-dof joints and they close the loops
    (:func:`parallel_dyn.kinematics.closed_motion.check_closed_motion`); else None."""
    model = robot.model
    if any(model.joints[j].nq != 1 or model.joints[j].nv != 1 for j in range(1, model.njoints)):
        return None
    names = robot.joint_names
    if not all(f"{j}_{c}" in cols for j in names for c in "qva"):
        return None
    n = len(keep)
    Q, V, A = (np.empty((n, model.nv)) for _ in range(3))
    for j in names:
        jm = model.joints[robot.joint_id(j)]
        Q[:, jm.idx_q] = cols[f"{j}_q"][keep]
        V[:, jm.idx_v] = cols[f"{j}_v"][keep]
        A[:, jm.idx_v] = cols[f"{j}_a"][keep]
    try:
        check_closed_motion(robot, Q, V)
    except InvalidArgumentError:
        return None
    z = np.zeros((n, robot.dof))
    return KinematicTrajectory(cols["t"][keep], z, z, z, Q, V, A, np.ones(n))


def _closed_motion(robot, src, t, q, v, a, driving, working_mode) -> KinematicTrajectory:
    from ..kinematics.motions import joint_space_motion  # deferred: off the CLI start-up path
    from ..kinematics.reach import home_configuration
    q_home = home_configuration(robot, working_mode)
    try:
        q_start = solve_actuated(robot, q[0], driving, q_home)
        return joint_space_motion(robot, t, q, v, a, driving, q_start=q_start)
    except AssemblyError as exc:
        _fail(src, f"the motion leaves the workspace: the loops do not close with "
                   f"{', '.join(driving)} at the logged positions (Newton residual "
                   f"{getattr(exc, 'residual', float('nan')):.3g}); is it a log of robot "
                   f"'{robot.name}'?")
    except SingularityError as exc:
        _fail(src, f"the motion crosses a singularity of {list(driving)} at t = {exc.t:.6g} s: "
                   "identify on a motion that stays on one branch")


def _check_redundant(robot, src, cols, motion, actuated, driving, keep) -> None:
    """The logged positions of the other actuated joints must be those the loops give."""
    for j in actuated:
        if j in driving or f"{j}_q" not in cols:
            continue
        jm = robot.model.joints[robot.joint_id(j)]
        got = motion.q[:, jm.idx_q]
        err = np.abs(got - cols[f"{j}_q"][keep])
        if err.max() > LOG_POSITION_TOL:
            k = int(np.argmax(err))
            _fail(src, f"column {j}_q differs from the position the loops give from "
                       f"{list(driving)} by {err[k]:.3g} at t = {motion.t[k]:.6g} s (more "
                       f"than {LOG_POSITION_TOL:g}): the log is not a motion of robot "
                       f"'{robot.name}'")
