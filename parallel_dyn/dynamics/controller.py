"""The control-rate API: inverse dynamics for one sample per call, prepared once.

:func:`parallel_dyn.dynamics.pipeline.inverse_dynamics` validates, tracks and builds
everything for a whole trajectory; called for one sample it costs about 1.5 ms. A
controller needs the torques of one sample at every tick. An
:class:`InverseDynamicsController` is prepared once for a robot, an actuation set, an
objective and the limits, and each call computes one sample's torques [N*m] and joint
wrenches without rebuilding anything::

    import parallel_dyn as pd
    robot = pd.load_robot("3rrr")
    ctl = pd.InverseDynamicsController(robot, "min-force")
    tau, wrenches = ctl(x, xd, xdd)          # task coordinates and derivatives
    tau, wrenches = ctl.from_joints(q, v, a) # or a joint motion that closes the loops

The mathematics is the batch pipeline's (the same torques and wrenches to rounding;
tests/test_controller.py holds them equal to 1e-10 relative on several robots and
every objective):

- task path: Newton on ``[phi(q); x(q) - x] = 0`` from the previous call's solution
  (the first call starts from the working mode's guess, or ``q_start``), then
  ``A v = [0; xd]`` and ``A a = [-gamma; xdd - J_task_dot v]`` with ``A = [K; J_task]``;
- joint path: q, v, a as given; they must close the loops: ``|phi(q)|`` and
  ``|K v| / (1 + |v|)`` at most ``tolerances.JOINT_MOTION_TOL`` (1e-9 m or rad), else
  InvalidArgumentError naming the residual (the accelerations are not checked);
- RNEA, the projection ``N tau = r``, the loop forces and joint-wrench maps, the
  objective's ``H, g``, the SVD reduction ``tau = tau_p + Z xi`` and the reduced QP.
  Its unconstrained optimum is computed exactly (a Cholesky solve); when it keeps
  within the limits it is the QP's solution (a KKT point with zero bound multipliers),
  else a ProxSuite dense QP created at construction is updated and solved.

Two implementations, chosen at construction (``backend``):

- ``"compiled"`` (default where the compiled kernels are built and every closure of
  the robot has a compiled form, as every registered type has, and the task is a
  one-frame or multi-frame task map): one C++ call per tick (src/controller.cpp,
  with the closure and task mathematics of src/closures.cpp that the batch kernels
  use) into buffers allocated at construction;
- ``"python"``: the batch pipeline's own functions on a one-sample batch (any robot,
  any kernels; several hundred microseconds a tick).

A robot with joint friction (robot.yaml ``friction``) runs on the Python path, which
adds the friction to the tree's forces as the batch pipeline does; the C++ step does
not take friction yet, so ``backend=None`` falls back to Python and says so once per
robot (a :class:`~parallel_dyn.errors.ParallelDynWarning`).

Errors are the library's: a bad shape, or an input that is not finite or beyond the
plausible magnitude of its kind (``validation.BOUNDS``: 1e4 m or rad, 1e6 m/s, 1e10
m/s^2; checked where a call does not succeed at once, off the hot path), raises
InvalidArgumentError naming the input; a target out of
reach UnreachableError; a type I crossing (det A changes sign between two ticks) or a
type II singularity SingularityError; limits that exclude every solution
InfeasibleLimitsError. After an error the controller keeps its previous solution as
the next start.

Threads: one object belongs to one thread. The arrays a call returns are the object's
buffers, overwritten by the next call (copy them to keep them); two threads need two
objects (:meth:`InverseDynamicsController.copy`). The model, its gravity included, is
copied at construction.
"""
from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import proxsuite

from .. import kernels
from ..errors import DistributionError, InvalidArgumentError, ParallelDynWarning, SingularityError
from ..model.rotation_coordinates import GIMBAL_LOCK_COS
from ..tolerances import ASSEMBLY_TOL, JOINT_MOTION_TOL
from ..validation import configuration, limits_dict, require_robot
from .controller_python import PythonPath, check_plausible
from .inverse import loop_sides
from .objectives import POWER_EPS, POWER_FLOOR, get_objective
from .pipeline import resolve_actuation

#: ProxSuite's tolerance when it only has to find the active set, and its tight one
#: (distribution.py's) when the active set it found is not a KKT point.
_QP_EPS_ACTIVE_SET, _QP_EPS = 1e-9, 1e-13
#: Status codes of the C++ step (src/controller.hpp, ControllerStatus).
(_OK, _NEEDS_QP, _NO_CONVERGENCE, _TYPE_II, _GIMBAL, _TYPE_I, _INFEASIBLE, _SINGULAR_QP,
 _NON_FINITE, _LOOPS_OPEN) = range(10)


_FRICTION_NOTED: set = set()


def friction_fallback(robot, backend) -> str:
    """The reason the compiled step cannot run a robot with friction; warns once per
    robot name when the Python path is taken in its place (``backend=None``)."""
    reason = "the robot has joint friction (robot.yaml friction), which the C++ step does not take"
    if backend is None and robot.name not in _FRICTION_NOTED:
        _FRICTION_NOTED.add(robot.name)
        warnings.warn(f"InverseDynamicsController: {reason}; the Python path runs instead "
                      "(several hundred microseconds a tick)", ParallelDynWarning, stacklevel=4)
    return reason


def _tick_method(names, units: str, shapes_attr: str, step: str, python_step: str,
                 from_here: bool, doc: str):
    """The tick method of one path (from_task, from_joints; one body, and no extra call
    on the hot path): the three inputs as float arrays of the shapes in
    ``getattr(self, shapes_attr)`` (else InvalidArgumentError naming them, with
    ``units``), then the compiled step ``step`` (a non-zero status through
    ``_finish``, which may hand the sample to the Python path ``python_step``, started
    from the compiled step's q when ``from_here``) or the Python path."""

    def tick(self, a, b, c):
        asarray = np.asarray
        try:
            a, b, c = asarray(a, float), asarray(b, float), asarray(c, float)
        except (TypeError, ValueError) as exc:
            raise InvalidArgumentError(f"{', '.join(names)} must be arrays of real numbers "
                                       f"[{units}]: {exc}") from None
        shapes = getattr(self, shapes_attr)
        if a.shape != shapes[0] or b.shape != shapes[1] or c.shape != shapes[2]:
            want = (f"each have shape {shapes[0]} (the task coordinates "
                    f"{list(self.robot.task.coordinates)})" if from_here else
                    "have shapes " + ", ".join(map(str, shapes)))
            raise InvalidArgumentError(f"{', '.join(names)} must {want}, got {a.shape}, "
                                       f"{b.shape}, {c.shape}")
        self._ticks += 1
        core = self._core
        if core is None:
            getattr(self, python_step)(a, b, c)
            return self.tau, self.wrenches
        st = getattr(core, step)(a, b, c)
        if st:
            kw = {"q_start": self.q.copy()} if from_here else {}
            self._finish(st, lambda: getattr(self, python_step)(a, b, c, **kw),
                         *zip(names, (a, b, c)))
        return self.tau, self.wrenches

    tick.__name__ = tick.__qualname__ = step
    tick.__doc__ = doc
    return tick


class InverseDynamicsController(PythonPath):
    """Inverse dynamics of one sample per call, prepared once (see the module docstring).

    Args:
        robot: the robot (its model is copied: later changes to it are not seen;
            ``ctl.robot`` is the controller's copy).
        objective: one of :data:`parallel_dyn.dynamics.distribution.OBJECTIVES`.
        actuation: actuation set name (default: as
            :func:`~parallel_dyn.dynamics.pipeline.inverse_dynamics`: the non-redundant
            set for 'non-redundant', the redundant one otherwise).
        passive_joints: joints of 'min-force' (default: the robot's passive joints).
        limits: {joint: (lower, upper)} [N*m]; default: the robot's limits.
        wrench_joints: joints whose wrenches are returned (default: the passive joints;
            ``"all"`` for every joint; others are added after the passive joints).
        working_mode: the working mode whose guess starts the first Newton solve.
        q_start: the first Newton start instead, shape (nq,).
        backend: "compiled", "python" or None (compiled where it can be).
    Attributes:
        actuated: actuated joint names (n_act); wrench_joints: joint names (J);
        backend: the implementation in use; q, v, a: the last call's joint motion
        (nq,), (nv,), (nv,); tau: torques [N*m] (n_act,); wrenches: (J, 6) [N, N*m]
        (force, moment about the joint origin, world axes, parent to child);
        loop_forces: (m,). All are buffers overwritten by the next call.
    Raises:
        DistributionError: unknown objective, 'non-redundant' on a redundant set,
        'min-force' without passive joints; UnknownNameError: unknown set or joint.
    """

    def __init__(self, robot, objective: str = "min-force", *, actuation: str | None = None,
                 passive_joints=None, limits=None, wrench_joints=None,
                 working_mode: str | None = None, q_start=None, backend: str | None = None):
        require_robot(robot)
        spec = get_objective(objective)  # DistributionError listing the valid names
        if isinstance(passive_joints, str) or \
                isinstance(wrench_joints, str) and wrench_joints != "all":
            raise InvalidArgumentError("passive_joints and wrench_joints are sequences of joint "
                                       "names (wrench_joints may be 'all'), not one string")
        if backend not in (None, "compiled", "python"):
            raise InvalidArgumentError(f"backend must be 'compiled', 'python' or None, got "
                                       f"{backend!r}")
        # the controller's own copy of the model (gravity included): later changes to the
        # caller's robot are not seen, on either path
        robot = dataclasses.replace(robot, model=robot.model.copy())
        self.robot, self.objective = robot, objective
        self.actuation = resolve_actuation(robot, objective, actuation)
        self.actuated = robot.actuation(self.actuation)
        self.passive_joints = tuple(robot.passive_joints if passive_joints is None
                                    else passive_joints)
        for j in self.passive_joints:
            robot.joint_id(j)
        if wrench_joints is None:
            names = self.passive_joints
        elif wrench_joints == "all":
            names = tuple(robot.joint_names)
        else:
            names = tuple(dict.fromkeys(self.passive_joints + tuple(wrench_joints)))
        for j in names:
            robot.joint_id(j)
        self.wrench_joints = names
        self.limits = robot.limits if limits is None else limits_dict(robot, limits)
        self._spec = spec
        na, dof = len(self.actuated), robot.task.size
        if spec.square_only and na != dof:
            raise DistributionError(f"'{objective}' needs as many actuators as DOF ({dof}); the "
                                    f"set {list(self.actuated)} has {na}")
        if spec.needs_passive_joints and not self.passive_joints:
            raise DistributionError(f"'{objective}' needs at least one passive joint")
        self._lower, self._upper = self._bounds()
        q0 = robot.working_mode(working_mode).q_guess if q_start is None else q_start
        self._q0 = configuration(robot, q0, "q_start").copy()
        self._q_prev = self._q0.copy()
        self._det_sign = 0
        self._ticks = 0
        #: Ticks of the compiled path whose bound QP ProxSuite solved (a bound was active).
        self.qp_solves = 0
        model = robot.model
        self.q, self.v, self.a = np.zeros(model.nq), np.zeros(model.nv), np.zeros(model.nv)
        self.tau = np.zeros(na)
        self.loop_forces = np.zeros(robot.loops.rows)
        self.wrenches = np.zeros((len(names), 6))
        self._shape_task = (dof,)
        self._shape_q, self._shape_v = (model.nq,), (model.nv,)
        self._shapes_task = (self._shape_task,) * 3
        self._shapes_joints = (self._shape_q, self._shape_v, self._shape_v)
        self._core = self._build_core(backend)
        self.backend = "compiled" if self._core is not None else "python"
        self._qp = self._make_qp(na - dof, na)

    # -- construction ---------------------------------------------------------------------
    def _bounds(self):
        if not self.limits:
            return None, None
        na = len(self.actuated)
        lower, upper = np.full(na, -np.inf), np.full(na, np.inf)
        for j, (lo, hi) in self.limits.items():
            if j in self.actuated:
                k = self.actuated.index(j)
                lower[k], upper[k] = lo, hi
        if not np.any(np.isfinite(lower) | np.isfinite(upper)):
            return None, None
        return lower, upper

    def _build_core(self, backend):
        if backend == "python":
            return None
        reason = None
        if kernels.BACKEND != "compiled":
            reason = "the compiled kernels are not in use"
        elif self.robot.friction is not None:
            reason = friction_fallback(self.robot, backend)
        else:
            from ..kernels import _core, compiled  # deferred: _core is absent without the C++ build
            spec = compiled.general_spec(self.robot.loops, self.robot.task)
            if spec is None or not hasattr(_core, "Controller"):
                reason = ("a closure or the task of the robot has no compiled form (see the "
                          "KernelsWarning naming it)")
            elif self._spec.controller_code is None:  # the objective declares none
                reason = f"the objective '{self.objective}' has no C++ form"
            elif self.robot.loops.rows + self.robot.task.size != self.robot.model.nv:
                # the C++ step has the batch's pseudo-inverse for a non-square [K; J_task],
                # but no catalog robot has one to test it on: the Python path takes them
                reason = "[K; J_task] is not square"
        if reason is not None:
            if backend == "compiled":
                raise kernels.KernelsUnavailableError(f"backend='compiled': {reason}")
            return None
        (kinds, fa, fb, E, r_sub, B), parts = spec
        robot, model = self.robot, self.robot.model
        jids = [robot.joint_id(j) for j in self.wrench_joints]
        sign = loop_sides(robot, jids)
        lo = [] if self._lower is None else list(np.where(np.isfinite(self._lower),
                                                          self._lower, -1e20))
        hi = [] if self._upper is None else list(np.where(np.isfinite(self._upper),
                                                          self._upper, 1e20))
        passive = [self.wrench_joints.index(j) for j in self.passive_joints] \
            if self._spec.needs_passive_joints else []
        core = _core.Controller(
            model.saveToString(), np.ascontiguousarray(model.gravity.vector, dtype=float),
            kinds, fa, fb, np.ascontiguousarray(E, dtype=float), r_sub,
            np.ascontiguousarray(B, dtype=float), parts,
            [robot.v_index(j) for j in self.actuated], jids, np.ascontiguousarray(sign),
            self._spec.controller_code, passive, lo, hi, float(ASSEMBLY_TOL), 30,
            float(POWER_EPS), float(POWER_FLOOR), float(GIMBAL_LOCK_COS),
            float(JOINT_MOTION_TOL), self._q0)
        na, r = core.na, core.r
        self._tau_p, self._Z, self._Hs = np.zeros(na), np.zeros((na, r)), np.zeros((r, r))
        self._gs, self._lo, self._hi = np.zeros(r), np.zeros(na), np.zeros(na)
        core.set_outputs(self.q, self.v, self.a, self.tau, self.loop_forces, self.wrenches,
                         self._tau_p, self._Z, self._Hs, self._gs, self._lo, self._hi)
        return core

    @staticmethod
    def _make_qp(r: int, na: int):
        """The reduced QP for ticks where a bound binds (r variables, na rows): made once,
        updated per tick; None without redundancy."""
        if r <= 0:
            return None
        qp = proxsuite.proxqp.dense.QP(r, 0, na)
        s = qp.settings
        s.eps_abs, s.eps_rel, s.max_iter, s.verbose = _QP_EPS, 0.0, 1000, False
        s.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        qp.init(np.eye(r), np.zeros(r), None, None, np.zeros((na, r)), np.full(na, -1e20),
                np.full(na, 1e20))
        return qp

    def _solve_qp(self, Hs, gs, Z, lo, hi, polish_fn):
        """ProxSuite finds the active set (loosely: the KKT solve on it is exact); where
        that is not a KKT point, it solves again to its tight tolerance. Returns ProxSuite's
        x when neither gives a polished solution (``polish_fn(x, z)`` True when it did),
        or None when ProxSuite fails."""
        qp = self._qp
        qp.update(H=Hs, g=gs, C=Z, l=lo, u=hi)
        self.qp_solves += 1
        solved = proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
        for eps in (_QP_EPS_ACTIVE_SET, _QP_EPS):
            qp.settings.eps_abs = eps
            qp.solve()
            res = qp.results
            if res.info.status == solved and polish_fn(res.x, res.z):
                return True
        return res.x if res.info.status == solved else None

    def copy(self) -> "InverseDynamicsController":
        """A new controller with the same settings (for another thread), started at this
        one's last solution."""
        return InverseDynamicsController(
            self.robot, self.objective, actuation=self.actuation,
            passive_joints=self.passive_joints, limits=dict(self.limits),
            wrench_joints=self.wrench_joints, backend=self.backend,
            q_start=self._q0 if not self._ticks else
            (self.q.copy() if self._core is not None else self._q_prev))

    # -- calls ------------------------------------------------------------------------------
    def reset(self, q=None) -> None:
        """Start the next task-path Newton solve from q (default: the first start) and
        forget the side of the type I singularity."""
        q = self._q0 if q is None else configuration(self.robot, q, "q")
        self._q_prev = np.array(q, float)
        self._det_sign = 0
        if self._core is not None:
            self._core.reset(self._q_prev)

    def __call__(self, x, xd, xdd):
        """Same as :meth:`from_task`."""
        return self.from_task(x, xd, xdd)

    from_task = _tick_method(
        ("x", "xd", "xdd"), "m, rad, and their rates", "_shapes_task", "from_task",
        "_python_task", True,
        """One tick from task coordinates x [m, rad], xd, xdd, each shape (n_task,).

        Returns:
            (tau (n_act,) [N*m], wrenches (J, 6) [N, N*m]): the object's buffers.
        """)
    from_joints = _tick_method(
        ("q", "v", "a"), "rad or m, and their rates", "_shapes_joints", "from_joints",
        "_python_joints", False,
        """One tick from a joint motion that satisfies the loops: q (nq,), v, a (nv,).

        Returns:
            (tau (n_act,) [N*m], wrenches (J, 6) [N, N*m]): the object's buffers.
        """)

    # -- the compiled path's exceptions ------------------------------------------------------
    def _finish(self, st: int, python_step, *inputs) -> None:
        """A non-zero status of the C++ step: solve the bound QP, or raise the error the
        Python path raises for this sample (``inputs``: (name, array) of the call)."""
        check_plausible(inputs)
        if st in (_NEEDS_QP, _SINGULAR_QP):
            x = self._solve_qp(self._Hs, self._gs, self._Z, self._lo, self._hi,
                               self._core.polish)
            if x is True:
                return
            if x is not None:
                self._core.finish(x)
                if self._lower is None or self._within_limits():
                    return
            # infeasible: the Python path names the joint and the excess
            self._core.undo()
        elif st == _TYPE_I:
            raise SingularityError(
                f"call {self._ticks}: the motion crossed a type I singularity since the "
                "previous call (det [K; J_task] changed sign): the working mode would change; "
                "reset() to start again", sample=self._ticks - 1, kind="type I")
        self._det_sign = 0  # (the compiled step keeps its own; it judged the side)
        python_step()  # raises the library's error for this sample
        if not (np.all(np.isfinite(self.tau)) and np.all(np.isfinite(self.wrenches))):
            raise DistributionError(f"call {self._ticks}: the torques are not finite "
                                    f"(status {st} of the compiled step)")
        # the Python path solved what the compiled step could not (rounding at a limit of
        # convergence): its result stands, and the next Newton solve starts from it
        self._core.reset(self.q.copy())

    def _within_limits(self) -> bool:
        tau = self.tau
        viol = np.maximum(tau - self._upper, 0) + np.maximum(self._lower - tau, 0)
        return bool(viol.max() <= 1e-9 * max(1.0, np.abs(tau).max()))
