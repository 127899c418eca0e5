"""The fastest motion along a geometric path within the actuators' limits.

``time_optimal(robot, path, ...)`` chains the steps:

1. the path q(s), s in [0, 1], from a trajectory spec, a TaskTrajectory or a joint
   motion (:func:`.path_dynamics.path_motion`), refused if it reaches a singularity of
   the actuation set (the existing path checks) or does not move;
2. ``N tau = a sdd + b sd^2 + c`` at every grid point (:mod:`.path_dynamics`);
3. the feasible (sdd, sd^2) of each point with the free torques of a redundant set
   as decision variables (:mod:`.path_constraints`);
4. TOPP-RA (:mod:`.reachability`, interpolation scheme: the torques just before and
   just after every grid point within the limits): the time law s(t) on the grid, rest
   to rest by default; with ``samples_per_interval`` > 1 the law is checked between
   grid points and re-planned where a sample needs more than the limits;
5. the timed motion's torques by the pipeline's distribution
   (:func:`.distribution.distribute` on the path dynamics' terms at the chosen law),
   the distribution mode picking the torques among those within the limits (the
   limits are the QP's bounds).

An infeasible path (a point where no torque within the limits holds the robot, or
no controllable start) raises :class:`~parallel_dyn.errors.InfeasiblePathError`
naming the first grid point and the binding constraint.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from ..errors import InfeasiblePathError, InvalidArgumentError, SingularityError, TrajectoryError
from ..kinematics.singularity import check_path
from ..kinematics.solvers import KinematicTrajectory
from ..model.robot import ParallelRobot
from ..trajectories.base import TaskTrajectory
from ..trajectories.registry import builder
from ..validation import check_int, check_number, limits_dict, require_robot
from . import path_constraints, reachability
from .distribution import distribute
from .path_dynamics import PathDynamics, path_dynamics, path_motion, timed
from .pipeline import InverseDynamicsResult, prepare, resolve_actuation
from .time_law import between, open_loop_table

#: Relative margin kept inside the torque limits when the time law is planned, so
#: that the distribution QP on the timed motion finds the torques within them.
LIMIT_MARGIN = 1e-8
#: Default number of grid points.
DEFAULT_GRID = 1000
#: Samples per grid interval of the written motion by default (``samples_per_interval``
#: None, the CLI): with 4 the 3-RRR spiral's torques replayed open loop track its 1000-
#: point law within verify's 1 um (docs/time-optimal.md).
DENSE_SAMPLES = 4
#: Re-plans at most this many times while samples between grid points need more than
#: the limits (``samples_per_interval`` > 1).
MAX_TIGHTENING = 8


@dataclass
class TimeOptimalResult:
    """The time-optimal law along a path and the motion it gives.

    Attributes:
        duration: [s]; s: grid, shape (n,); sd: path speed ds/dt [1/s], shape (n,);
        sdd: path acceleration on each interval [1/s^2], shape (n,); t: times of the
        grid points [s], shape (n,); mvc: the maximum velocity curve, the largest
        feasible sd per point [1/s], shape (n,) (inf where unbounded);
        controllable: the controllable sets' sd bounds [1/s], shape (n, 2);
        active: the constraints active at each grid point, n lists of names
        ('A1 upper', 'A1 velocity', 'controllable set'); actuation: set name;
        limits: {joint: (lower, upper)} [N*m]; velocity_limits: {joint: vmax};
        trajectory: the timed motion (TaskTrajectory, or KinematicTrajectory for a
        joint path); result: the inverse dynamics of the timed motion (tau, joint
        forces) at the written samples (the grid points, or ``samples_per_interval``
        per interval); dynamics: the path's a, b, c on the grid; tau_before: the torques
        just before each grid point [N*m], shape (n, n_act) (row 0: just after it);
        grid_index: the grid points' rows in the written samples, shape (n,);
        limit_scale: the fraction of the limits the law was planned within at each grid
        point, shape (n,) (1 - 1e-8, less where samples between grid points needed more).
    """

    duration: float
    s: np.ndarray
    sd: np.ndarray
    sdd: np.ndarray
    t: np.ndarray
    mvc: np.ndarray
    controllable: np.ndarray
    active: list
    actuation: str
    objective: str
    limits: dict
    velocity_limits: dict
    trajectory: object
    result: InverseDynamicsResult
    dynamics: PathDynamics
    joint_space: bool = False
    force_limits: dict = field(default_factory=dict)
    grid_index: np.ndarray | None = None
    limit_scale: np.ndarray | None = None
    samples_per_interval: int = 1
    #: callable(indices) -> the torques just before those grid points (computed on demand)
    left_torques: object = field(default=None, repr=False)
    _tau_before: np.ndarray | None = field(default=None, repr=False)

    @property
    def tau_before(self) -> np.ndarray:
        """Actuator torques just before each grid point [N*m], shape (n, n_act) (row 0:
        just after it): the pipeline's distribution at ``(sdd_{k-1}, sd_k)``, computed on
        first use."""
        if self._tau_before is None:
            self._tau_before = self.left_torques(np.arange(len(self.s)))
        return self._tau_before

    @property
    def tau(self) -> np.ndarray:
        """Actuator torques at the written samples [N*m], shape (k, n_act) (just after each)."""
        return self.result.tau

    @property
    def tau_grid(self) -> np.ndarray:
        """Actuator torques just after each grid point [N*m], shape (n, n_act)."""
        return self.result.tau[self.grid_index]

    def open_loop_torques(self) -> tuple[np.ndarray, np.ndarray]:
        """(t (r,), tau (r, n_act)): the written samples' torques with the torques just
        before each grid point as a second row at the same time (a torques table with
        jumps, :func:`.time_law.open_loop_table`)."""
        return open_loop_table(self.result.t, self.result.tau, self.grid_index,
                               self.tau_before)

    def stretches(self) -> list[dict]:
        """Consecutive grid points with the same first active constraint:
        [{"from_s", "to_s", "from_t", "to_t", "constraint"}]."""
        out, start = [], 0
        names = [a[0] if a else "none" for a in self.active]
        for k in range(1, len(names) + 1):
            if k == len(names) or names[k] != names[start]:
                out.append({"from_s": float(self.s[start]), "to_s": float(self.s[k - 1]),
                            "from_t": float(self.t[start]), "to_t": float(self.t[k - 1]),
                            "constraint": names[start]})
                start = k
        return out


def _limits(robot: ParallelRobot, joints: tuple, torque_limits) -> dict:
    """{joint: (lower, upper)} for every joint of the set, from the argument or the robot."""
    lim = dict(robot.limits)
    if torque_limits is not None:
        if not isinstance(torque_limits, dict):
            raise InvalidArgumentError("torque_limits maps joint names to (lower, upper) [N*m]")
        lim.update(limits_dict(robot, torque_limits))
    missing = [j for j in joints if j not in lim or not np.all(np.isfinite(lim[j]))]
    if missing:
        raise InvalidArgumentError(
            f"no finite torque limit for {missing} (actuation set {list(joints)}): give one "
            "per joint (--torque-limit VALUE for all, or NAME=VALUE), or declare them in "
            "robot.yaml's limits")
    for j in joints:
        lo, hi = lim[j]
        if not lo < 0 < hi:
            raise InvalidArgumentError(f"torque limits of '{j}' must have lower < 0 < upper "
                                       f"[N*m], got ({lo}, {hi})")
    return {j: (float(lim[j][0]), float(lim[j][1])) for j in joints}


def _task_bounds(name: str, value, n_task: int) -> np.ndarray | None:
    """Per-coordinate positive bounds (n_task,) from one value or one per coordinate."""
    if value is None:
        return None
    arr = np.atleast_1d(np.asarray(value, float)) if not isinstance(value, str) else None
    if arr is None or arr.ndim != 1 or len(arr) not in (1, n_task) or \
            np.any(np.isnan(arr)) or np.any(arr <= 0):
        raise InvalidArgumentError(f"{name} must be one positive number or {n_task} (one per "
                                   f"task coordinate; inf for none), got {value!r}")
    return np.broadcast_to(arr, (n_task,)).astype(float)


def _task_active(active: list, path, sd, sdd, coordinates, task_v, task_a, tol=1e-6) -> None:
    """Add the task speed and acceleration limits active at each grid point to ``active``."""
    if task_v is not None:
        for k, c in zip(*np.nonzero(np.abs(path.x_dot) * sd[:, None] >= task_v * (1 - tol))):
            active[k].append(f"task {coordinates[c]} speed")
    if task_a is not None:
        acc = np.abs(path.x_dot * sdd[:, None] + path.x_ddot * (sd**2)[:, None])
        for k, c in zip(*np.nonzero(acc >= task_a * (1 - tol))):
            active[k].append(f"task {coordinates[c]} acceleration")


def _velocity_limits(joints: tuple, velocity_limits) -> dict:
    out = {}
    for j, v in (velocity_limits or {}).items():
        if j not in joints:
            raise InvalidArgumentError(f"velocity limit on '{j}', which is not an actuated joint "
                                       f"of the set {list(joints)}")
        v = float(v)
        if not v > 0:
            raise InvalidArgumentError(f"velocity limit of '{j}' must be positive [rad/s or "
                                       f"m/s], got {v}")
        out[j] = v
    return out


def resolve_path(robot: ParallelRobot, path, grid: int | None, working_mode=None, *,
                 trust_derivatives: bool = False):
    """(path motion with t = s, joint_space) from a spec text, a TaskTrajectory or a joint
    motion; a spec's ``samples`` is set to ``grid`` (a CSV, or a TaskTrajectory, is
    resampled by its quintic Hermite interpolant when ``grid`` differs from its rows)."""
    from ..kinematics.motions import resolve_trajectory  # deferred: off the CLI start-up path
    from ..trajectories.spec import TrajectorySpec, parse_spec
    if isinstance(path, (str, TrajectorySpec)):
        spec = path if isinstance(path, TrajectorySpec) else parse_spec(path)
        params = dict(spec.params)
        if grid is not None and "samples" in builder(spec.builder).parameters:
            params["samples"] = grid
        path = resolve_trajectory(robot, TrajectorySpec(spec.builder, params),
                                  working_mode=working_mode, trust_derivatives=trust_derivatives)
    if grid is not None and len(path.t) != grid and not isinstance(path, KinematicTrajectory):
        path = _resample(path, grid)
    joint_space = isinstance(path, KinematicTrajectory)
    return path_motion(robot, path, working_mode=working_mode), joint_space


def _resample(traj, n: int):
    """A task trajectory at n evenly spaced times, by the quintic Hermite interpolant
    of its positions, velocities and accelerations (SciPy's BPoly.from_derivatives)."""
    from scipy.interpolate import BPoly  # deferred: slow to import, on the CLI start-up path
    yi = np.stack([traj.x, traj.x_dot, traj.x_ddot], axis=1)        # (k, 3, n_task)
    poly = BPoly.from_derivatives(traj.t, yi)
    t = np.linspace(traj.t[0], traj.t[-1], n)
    return TaskTrajectory(t, poly(t), poly.derivative(1)(t), poly.derivative(2)(t),
                          traj.coordinates)


def time_optimal(robot: ParallelRobot, path, *, grid: int | None = None, actuation=None,
                 distribution: str | None = None, torque_limits=None, velocity_limits=None,
                 force_limits=None, working_mode=None, sd_start: float = 0.0,
                 sd_end: float = 0.0, trust_derivatives: bool = False,
                 task_speed_limit=None, task_acceleration_limit=None,
                 samples_per_interval: int | None = 1) -> TimeOptimalResult:
    """The time-optimal time law along a path within torque (and rate, force) limits.

    Args:
        path: a trajectory spec (``"spiral"``, ``"circle:size=0.2"``, a CSV file), a
            TaskTrajectory or a joint-space KinematicTrajectory: only its geometry and
            parameterisation are used (s = normalised time).
        grid: number of grid points (a spec's ``samples``, a CSV or TaskTrajectory
            resampled; default :data:`DEFAULT_GRID` for a spec, the trajectory's own
            samples otherwise; a joint motion is never resampled).
        actuation: set name (default: the redundant set if any).
        distribution: mode that picks the torques on the timed motion (default
            'min-force', 'min-norm' for a robot without passive joints).
        torque_limits: {joint: (lower, upper)} [N*m or N] (default: the robot's).
        velocity_limits: {actuated joint: vmax} [rad/s or m/s].
        force_limits: {passive joint: Fmax} [N] on each world component of its force.
        sd_start, sd_end: path speeds at the ends [1/s] (0: at rest).
        trust_derivatives: a CSV path's velocities and accelerations are used unchecked.
        task_speed_limit, task_acceleration_limit: bounds on each task coordinate's
            |x_dot| [m/s or rad/s] and |x_ddot| [m/s^2 or rad/s^2]: one value for all, or
            one per coordinate (inf: none).
        samples_per_interval: samples of the timed motion per grid interval (1: the grid
            points only). Above 1 the law is checked at every sample between grid
            points and re-planned with the limits tightened where a sample needs more
            than them (up to :data:`MAX_TIGHTENING` times), so that every written sample
            is within the limits; a joint path cannot be sampled between its points
            (None: :data:`DENSE_SAMPLES` for a task path, 1 for a joint path).
    Raises:
        InvalidArgumentError: limits missing, of the wrong sign or for unknown joints.
        SingularityError: the path reaches a singularity of the set.
        TrajectoryError: the path does not move.
        InfeasiblePathError: no law keeps within the limits (the first grid point and the
            binding constraint named).
    """
    require_robot(robot)
    if grid is None and isinstance(path, str):
        grid = DEFAULT_GRID
    if grid is not None:
        grid = check_int("grid", grid, minimum=3)
    sd_start = check_number("the start path speed sd_start", sd_start, "velocity",
                            non_negative=True)
    sd_end = check_number("the end path speed sd_end", sd_end, "velocity", non_negative=True)
    objective = distribution or ("min-force" if robot.passive_joints else "min-norm")
    set_name = resolve_actuation(robot, objective, actuation)
    joints = robot.actuation(set_name)
    limits = _limits(robot, joints, torque_limits)
    vlim = _velocity_limits(joints, velocity_limits)
    flim = {}
    for j, f in (force_limits or {}).items():
        robot.joint_id(j)
        if not float(f) > 0:
            raise InvalidArgumentError(f"force limit of '{j}' must be positive [N], got {f}")
        flim[j] = float(f)
    n_task = len(robot.task.coordinates)
    task_v = _task_bounds("task_speed_limit", task_speed_limit, n_task)
    task_a = _task_bounds("task_acceleration_limit", task_acceleration_limit, n_task)
    m = None if samples_per_interval is None else \
        check_int("samples_per_interval", samples_per_interval, minimum=1)
    motion, joint_space = resolve_path(robot, path, grid, working_mode,
                                       trust_derivatives=trust_derivatives)
    if m is None:
        m = 1 if joint_space else DENSE_SAMPLES
    if m > 1 and joint_space:
        raise InvalidArgumentError("samples_per_interval must be 1 for a joint-space path: "
                                   "its geometry between the grid points is not known")
    if not np.any(np.abs(motion.v) > 1e-12 * max(1.0, float(np.abs(motion.q).max()))):
        raise TrajectoryError("the path has zero length: no joint moves along it")
    try:
        check_path(robot, motion, set_name)
    except SingularityError as exc:
        raise SingularityError(f"along the path (sample times are path positions s in "
                               f"[0, 1]): {exc}", sample=exc.sample, t=exc.t, kind=exc.kind,
                               measure=exc.measure) from None
    wrench = tuple(dict.fromkeys(tuple(robot.passive_joints) + tuple(flim)))
    pdyn = path_dynamics(robot, motion, joints, wrench_joints=wrench)
    lo = np.array([limits[j][0] for j in joints])
    hi = np.array([limits[j][1] for j in joints])
    vmax = np.array([vlim.get(j, np.inf) for j in joints]) if vlim else None
    n = len(pdyn.s)
    if m > 1:
        fine = resolve_path(robot, path, m * (n - 1) + 1, working_mode,
                            trust_derivatives=trust_derivatives)[0]
        pfine = path_dynamics(robot, fine, joints, wrench_joints=wrench)
    else:
        fine, pfine = motion, pdyn
    grid_index = np.arange(n) * m
    if not np.allclose(pfine.s[grid_index], pdyn.s, rtol=0, atol=1e-12):
        raise TrajectoryError("the path resampled between its grid points does not pass "
                              "through them; use samples_per_interval=1")
    s_fine = pfine.s.copy()
    s_fine[grid_index] = pdyn.s
    scale = np.full(n, 1.0 - LIMIT_MARGIN)
    for attempt in range(MAX_TIGHTENING + 1):
        C = path_constraints.build(pdyn, lo * scale[:, None], hi * scale[:, None],
                                   vmax=vmax, force_limits=flim, task_speed=task_v,
                                   task_acceleration=task_a)
        law = _plan(C, pdyn, joints, limits, sd_start, sd_end, robot.effort_units(joints))
        X = C.scale
        sd = np.sqrt(np.maximum(law.x, 0.0) * X)
        sdd = law.u * X
        t = _times(pdyn.s, sd)
        t_f, sd_f, sdd_f, interval = between(pdyn.s, sd, sdd, t, s_fine)
        if m == 1:
            break
        need = path_constraints.limit_ratio(pfine, lo, hi, sdd_f, sd_f**2)
        over = need > 1.0 - 0.5 * LIMIT_MARGIN
        if not over.any() or attempt == MAX_TIGHTENING:
            break
        worst = np.zeros(n - 1)
        np.maximum.at(worst, interval[over], need[over] - 1.0 + LIMIT_MARGIN)
        for i in np.nonzero(worst > 0)[0]:  # both ends of the interval: twice the excess
            scale[i:i + 2] = np.minimum(scale[i:i + 2], scale[i:i + 2] - 2.0 * worst[i])
    traj = timed(robot, fine, t_f, sd_f, sdd_f, joint_space=joint_space)
    res = _distribute(robot, pfine, timed(robot, fine, t_f, sd_f, sdd_f, joint_space=True),
                      sd_f, sdd_f, objective, set_name, limits, wrench)
    before = np.r_[sdd[0], sdd[:-1]]

    def left_torques(idx: np.ndarray) -> np.ndarray:
        """The distribution's torques just before the grid points idx, shape (k, n_act)."""
        sub = timed(robot, _subset(motion, idx, n), t[idx], sd[idx], before[idx],
                    joint_space=True)
        return _distribute(robot, _subset(pdyn, idx, n), sub, sd[idx], before[idx], objective,
                           set_name, limits, wrench).tau
    mvc = np.sqrt(np.maximum(C.x_max, 0.0) * X)
    mvc[C.x_max >= 0.999 * path_constraints.CAP] = np.inf
    plan_lo, plan_hi = lo * scale[:, None], hi * scale[:, None]
    right = res.tau[grid_index]
    # the torques just before a grid point where none just after it is at a limit
    idle = np.nonzero(~np.any((right >= plan_hi * (1 - 1e-6)) | (right <= plan_lo * (1 - 1e-6)),
                              axis=1))[0]
    left = right.copy()
    if idle.size:
        left[idle] = left_torques(idle)
    active = _active(right, plan_lo, plan_hi, sd, pdyn.rates, joints, vlim,
                     law.limited_by_set, before=left)
    _task_active(active, motion, sd, sdd, robot.task.coordinates, task_v, task_a)
    active = [sorted(a, key=lambda name: name == "controllable set") for a in active]
    return TimeOptimalResult(float(t[-1]), pdyn.s, sd, sdd, t, mvc,
                             np.sqrt(np.maximum(law.K, 0.0) * X), active, set_name, objective,
                             limits, vlim, traj, res, pdyn, joint_space, flim, grid_index,
                             scale, m, left_torques)


def _subset(obj, idx: np.ndarray, n: int):
    """A copy of a per-sample dataclass (PathDynamics, ClosedLoopDynamics,
    KinematicTrajectory, nested) at the samples idx: every array of leading size n is
    indexed, frames and factors dropped."""
    out = {}
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if f.name in ("frames", "lu", "A"):
            v = None
        elif isinstance(v, np.ndarray) and v.ndim and v.shape[0] == n:
            v = v[idx]
        elif dataclasses.is_dataclass(v) and not isinstance(v, type):
            v = _subset(v, idx, n)
        out[f.name] = v
    return dataclasses.replace(obj, **out)


def _distribute(robot, pdyn: PathDynamics, joint_motion, sd, sdd, objective, set_name, limits,
                wrench) -> InverseDynamicsResult:
    """The pipeline's distribution on the timed motion, the limits as its bounds (the
    terms are the path dynamics' combination: no second tracking, no second RNEA; the
    tests replay the written trajectory through inverse_dynamics itself)."""
    plan = prepare(robot, joint_motion, objective, actuation=set_name, limits=limits,
                   wrench_joints=wrench)
    dyn = pdyn.closed_loop_at(joint_motion.t, sd, sdd)
    prob, sol = distribute(dyn, objective, passive_joints=plan.passive, limits=plan.limits)
    return InverseDynamicsResult(robot.name, objective, plan.set_name, plan.joints, joint_motion,
                                 dyn, prob, sol, passive_joints=plan.passive,
                                 effort_units=tuple(robot.effort_units(plan.joints).values()))


def _plan(C, pdyn, joints, limits, sd_start, sd_end, units) -> reachability.Parameterisation:
    """Both passes, or InfeasiblePathError at the first grid point that stops them: the
    first with no feasible state at any speed, else the first where the robot cannot
    be at rest (a law from rest must pass it), else where the backward pass failed."""
    X = C.scale
    polys = reachability.polygons(path_constraints.interpolated(C, pdyn.s))
    K, empty = reachability.backward(C, pdyn.s, sd_end**2 / X, polys)
    if empty < 0 and not (K[0, 0] <= sd_start**2 / X <= K[0, 1] * (1 + 1e-9)):
        lo, hi = np.sqrt(np.maximum(K[0], 0.0) * X)
        raise InfeasiblePathError(0, 0.0, "controllable set", (
            f"the start path speed {sd_start:.6g} 1/s is outside the speeds from which the "
            f"end can be reached within the limits, {lo:.6g} to {hi:.6g} 1/s"))
    if empty >= 0:
        x_min = np.where(C.valid, C.V[..., 1], np.inf).min(axis=1)
        none = np.nonzero(~np.isfinite(x_min))[0]
        busy = np.nonzero(x_min > 1e-9)[0]
        k = int(none[0]) if none.size else int(busy[0]) if busy.size else empty
        raise InfeasiblePathError(k, float(pdyn.s[k]), *_binding(pdyn, k, joints, limits, units,
                                                                  moving=bool(none.size)))
    return reachability.forward(C, pdyn.s, K, sd_start**2 / X, polys)


def _binding(pdyn: PathDynamics, k: int, joints, limits, units: dict, *,
             moving: bool) -> tuple[str, str]:
    """(constraint name, explanation) at grid point k: the joint whose limit the static
    torques (holding the robot at rest there) need most beyond, by SciPy's HiGHS."""
    from scipy.optimize import linprog  # deferred: slow to import, on the CLI start-up path
    N, c = pdyn.N[k], pdyn.c[k]
    na = N.shape[1]
    lo = np.array([limits[j][0] for j in joints])
    hi = np.array([limits[j][1] for j in joints])
    # smallest lam with N tau = c, lam*lo <= tau <= lam*hi: variables (tau, lam)
    A_ub = np.block([[np.eye(na), -hi[:, None]], [-np.eye(na), lo[:, None]]])
    sol = linprog(np.r_[np.zeros(na), 1.0], A_ub=A_ub, b_ub=np.zeros(2 * na),
                  A_eq=np.hstack([N, np.zeros((N.shape[0], 1))]), b_eq=c,
                  bounds=[(None, None)] * na + [(0, None)], method="highs")
    speed = "no path speed keeps within the limits there" if moving else \
        "no law from rest keeps within the limits, and here the robot cannot even be held"
    if sol.status != 0:
        return "equilibrium", f"{speed}: no actuator torques hold the robot there"
    tau, lam = sol.x[:na], sol.x[-1]
    ratio = np.maximum(tau / hi, tau / lo)
    j = int(np.argmax(ratio))
    side = "upper" if tau[j] > 0 else "lower"
    bound = hi[j] if tau[j] > 0 else lo[j]
    if lam > 1:
        return (f"{joints[j]} {side}", f"{speed}: holding the robot at rest there needs "
                f"{lam:.4g} times the limits ('{joints[j]}': {tau[j]:.6g} {units[joints[j]]} against "
                f"its {side} limit {bound:.6g} {units[joints[j]]}); raise the limits or change "
                "the path")
    return ("controllable set", "the limits allow no motion from the start that keeps "
            "within them (a start speed too high, or a point that cannot be left)")


def _times(s: np.ndarray, sd: np.ndarray) -> np.ndarray:
    """Times of the grid points [s] under constant sdd per interval:
    dt_i = 2 delta_i / (sd_i + sd_{i+1})."""
    den = sd[1:] + sd[:-1]
    if np.any(den <= 0):
        k = int(np.nonzero(den <= 0)[0][0])
        raise InfeasiblePathError(k, float(s[k]), "controllable set",
                                  "the path speed is zero on an interval: the robot cannot move")
    return np.concatenate([[0.0], np.cumsum(2.0 * np.diff(s) / den)])


def _active(tau, lo, hi, sd, rates, joints, vlim, cut, tol: float = 1e-6, *,
            before=None) -> list:
    """Names of the constraints active at each grid point (torques just after it, or
    just before it when ``before`` is given, within tol of the limits the law was planned
    within, lo and hi of shape (n, n_act); rates within tol of their limit; the
    controllable set when it cut u)."""
    flags = [(tau >= hi * (1 - tol), " upper"), (tau <= lo * (1 - tol), " lower")]
    if before is not None:
        flags[0] = (flags[0][0] | (before >= hi * (1 - tol)), " upper")
        flags[1] = (flags[1][0] | (before <= lo * (1 - tol)), " lower")
    vm = np.array([vlim.get(j, np.inf) for j in joints])
    flags.append((np.abs(rates) * sd[:, None] >= vm * (1 - tol), " velocity"))
    out = [[] for _ in range(len(sd))]
    for mask, word in flags:
        for k, i in zip(*np.nonzero(mask)):
            out[k].append(joints[i] + word)
    for k in np.nonzero(cut)[0]:
        out[k].append("controllable set")
    return out
