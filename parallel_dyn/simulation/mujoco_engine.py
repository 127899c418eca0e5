"""Replay actuator torques in MuJoCo, on the model written by :mod:`parallel_dyn.simulation.mjcf_export`.

MuJoCo is the independent engine of the verification: its own mass matrix, bias
forces, (soft) loop constraints and integrator. What is recorded:

- the end effector from MuJoCo's own site position (``data.site_xpos``), not from
  our kinematics;
- the loop residual as our ``phi(q)`` of MuJoCo's configuration (the same measure
  as for our simulator, so the two engines are compared on one scale), and
  MuJoCo's own equality-constraint violation (``efc_pos``) in ``settings``.

With MuJoCo's RK4 integrator the torque is evaluated at the time of each of its four
stages (``mjcb_control``, which MuJoCo calls at every stage with the stage's time), so
the replay of a smooth torque signal is fourth-order accurate as our simulator's; a
command held over the step (the torque at the step's midpoint, ``torque_sampling=
"midpoint"``, the only choice for the other integrators) is second-order accurate, and
its error dominated the replay of marginally stable motions (6-UPS, 8-UPS: see
docs/simulation.md). ``mjcb_control`` is one process-wide callback: it is set for the
run and the previous one restored, as the warning handler is; runs in two threads of
one process take turns (a lock) rather than interfere.

The joints' friction (robot.yaml ``friction``, :mod:`parallel_dyn.model.friction`) is
applied as ``qfrc_applied = -f(qvel)`` from the control callback, at every evaluation
(each RK4 stage): the same f as our simulator's. The exported MJCF has no friction
(:mod:`.mjcf_export` says why).

MuJoCo's soft constraints need a small step to be stiff: the equality ``solref``
time constant is set to twice the step (the smallest MuJoCo accepts with its
safety clamp on) and ``solimp`` close to 1 (see
:data:`parallel_dyn.simulation.mjcf_export.STIFF_SOLIMP`).

MuJoCo is imported when a :class:`MujocoSimulator` is built.
"""
from __future__ import annotations

import threading
import time

import numpy as np
import pinocchio as pin

from ..errors import SimulationError
from ..model.robot import ParallelRobot
from .engine import ClosedLoopSimulator
from .mjcf_export import STIFF_SOLIMP, MjcfModel, compile_model, export_mjcf
from .results import (Recorder, SimulationResult, output_times, resolve_time_span, substeps,
                      with_jumps)
from .torques import TorqueInput, check_torques
from ..model.frames import FrameBatch, FrameSampler

#: Held by a run while it owns MuJoCo's process-wide warning handler and control callback:
#: replays in two threads of one process take turns instead of interfering.
_HOOKS = threading.Lock()
#: Default largest MuJoCo step [s]; see docs/simulation.md for the accuracy it gives.
MUJOCO_DT = 1e-4


class MujocoSimulator:
    """Simulate a robot in MuJoCo from a closed start state.

    Args:
        robot: the robot; actuation: actuation set driven by the motors.
        integrator: MuJoCo integrator ('RK4', 'Euler', 'implicit', 'implicitfast').
        solref: equality (timeconst [s], dampratio); default (2 * step, 1).
        solimp: equality impedance (see MuJoCo's documentation).
        dt: default largest step [s] when ``run`` is not given one.
        torque_sampling: 'stages' (the torque at the time of every integrator stage;
            default with RK4) or 'midpoint' (held over each step at its midpoint;
            default and only choice with the other integrators).
    Raises:
        ExportError: the robot has no MJCF equivalent or MuJoCo is missing.
    """

    engine = "mujoco"

    def __init__(self, robot: ParallelRobot, *, actuation: str | None = None,
                 integrator: str = "RK4", solref: tuple[float, float] | None = None,
                 solimp: tuple[float, ...] = STIFF_SOLIMP, dt: float = MUJOCO_DT,
                 torque_sampling: str | None = None):
        import mujoco  # deferred: optional dependency (the 'mujoco' extra)
        if torque_sampling is None:
            torque_sampling = "stages" if integrator == "RK4" else "midpoint"
        if torque_sampling not in ("stages", "midpoint") or \
                (torque_sampling == "stages" and integrator != "RK4"):
            raise SimulationError(f"torque_sampling {torque_sampling!r}: valid are 'stages' "
                                  "(with the RK4 integrator only) and 'midpoint'",
                                  engine=self.engine)
        self.torque_sampling = torque_sampling
        self._mj = mujoco
        self.robot = robot
        self.actuated = tuple(robot.actuation(actuation))
        self.integrator = integrator
        self.solref = solref
        self.solimp = tuple(solimp)
        self.dt = dt
        self.exported: MjcfModel = export_mjcf(robot, actuation=actuation, timestep=dt,
                                               integrator=integrator, solref=solref, solimp=solimp)
        self.model, self.data = compile_model(self.exported)
        m = self.model
        joints = self.exported.joints
        jid = {j.name: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j.name) for j in joints}
        one = [j for j in joints if j.kind not in ("free", "ball")]
        #: ball joints: (idx_q, idx_v, qposadr, dofadr); quaternions (x, y, z, w) in
        #: Pinocchio, (w, x, y, z) in MuJoCo; the same local angular velocity in both
        self.balls = [(j.idx_q, j.idx_v, int(m.jnt_qposadr[jid[j.name]]),
                       int(m.jnt_dofadr[jid[j.name]])) for j in joints if j.kind == "ball"]
        self.qposadr = np.array([m.jnt_qposadr[jid[j.name]] for j in one], dtype=int)
        self.dofadr = np.array([m.jnt_dofadr[jid[j.name]] for j in one], dtype=int)
        self.idx_q = np.array([j.idx_q for j in one], dtype=int)
        self.idx_v = np.array([j.idx_v for j in one], dtype=int)
        self.continuous = np.array([j.kind == "continuous" for j in one], dtype=bool)
        model = robot.model
        #: free joints: (idx_q, idx_v, qposadr, dofadr, joint placement in the world)
        self.free = [(j.idx_q, j.idx_v, int(m.jnt_qposadr[jid[j.name]]),
                      int(m.jnt_dofadr[jid[j.name]]), model.jointPlacements[model.getJointId(j.name)])
                     for j in joints if j.kind == "free"]
        self.ee_site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, self.exported.end_effector_site)
        #: (frame id, site id) of every task frame (a MultiFrameTask has several)
        task_ids = list(dict.fromkeys(getattr(robot.task, "frame_ids", [robot.task.frame_id])))
        self.task_sites = [(f, mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE,
                                                 self.exported.sites[robot.model.frames[f].name]))
                           for f in task_ids]
        self.eq_rows = None
        #: joints MuJoCo has and Pinocchio not: (qposadr, dofadr, closure); their values
        #: follow from the tree's state through the closure
        closures = {c.name: c for c in robot.loops.closures}
        self.aux = []
        for a in self.exported.auxiliary:
            i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, a.name)
            self.aux.append((int(m.jnt_qposadr[i]), int(m.jnt_dofadr[i]), closures[a.closure]))
        self._aux_sampler = FrameSampler(
            [f for _, _, c in self.aux for f in (c.frame_a_id, c.frame_b_id)], rotations=True,
            angular_velocity=True, linear_velocity=True)
        self._aux_data = model.createData()
        #: the joints' friction (robot.friction) as MuJoCo dof addresses: applied as
        #: qfrc_applied = -f(qvel) at every evaluation (one-dof joints: qvel is v)
        fr = robot.friction
        self._friction = None if fr is None else (
            np.array([self.dofadr[list(self.idx_v).index(i)] for i in fr.v_index], dtype=int), fr)

    def _auxiliary(self, q: np.ndarray, v: np.ndarray, *, drift: bool = False):
        """[(qposadr, dofadr, values (k,), d values/dq (k, nv), drift (k,) or None)] of the
        auxiliary joints at the Pinocchio state (q, v)."""
        model, data = self.robot.model, self._aux_data
        fb = self._aux_sampler.sample_positions(model, data, q[None])
        if drift:
            self._aux_sampler.sample_accelerations(model, data, q[None], v[None], fb)
        out = []
        for qa, da, c in self.aux:
            s, J, g = c.mujoco_auxiliary(fb, jacobian=True, drift=drift)
            out.append((qa, da, s[0], J[0], None if g is None else g[0]))
        return out

    # -- state maps -------------------------------------------------------------------
    def set_state(self, q: np.ndarray, v: np.ndarray) -> None:
        """Write a Pinocchio state (q (nq,), v (nv,)) into MuJoCo's qpos/qvel."""
        d = self.data
        qp = q[self.idx_q].copy()
        if self.continuous.any():
            c = self.idx_q[self.continuous]
            qp[self.continuous] = np.arctan2(q[c + 1], q[c])
        d.qpos[self.qposadr] = qp
        d.qvel[self.dofadr] = v[self.idx_v]
        for iq, iv, qa, da in self.balls:
            x, y, z, w = q[iq:iq + 4]
            d.qpos[qa:qa + 4] = [w, x, y, z]
            d.qvel[da:da + 3] = v[iv:iv + 3]
        for iq, iv, qa, da, X in self.free:
            M = X * pin.XYZQUATToSE3(q[iq:iq + 7])
            c = pin.Quaternion(M.rotation).coeffs()  # (x, y, z, w)
            d.qpos[qa:qa + 7] = [*M.translation, c[3], c[0], c[1], c[2]]
            d.qvel[da:da + 3] = M.rotation @ v[iv:iv + 3]  # MuJoCo: linear in world axes
            d.qvel[da + 3:da + 6] = v[iv + 3:iv + 6]
        if self.aux:
            for qa, da, s, J, _ in self._auxiliary(q, v):
                d.qpos[qa:qa + len(s)] = s
                d.qvel[da:da + len(s)] = J @ v

    def get_state(self) -> tuple[np.ndarray, np.ndarray]:
        """MuJoCo's qpos/qvel as a Pinocchio state (q (nq,), v (nv,))."""
        model, d = self.robot.model, self.data
        q = np.zeros(model.nq)
        v = np.zeros(model.nv)
        qp = d.qpos[self.qposadr]
        q[self.idx_q] = qp
        if self.continuous.any():
            c = self.idx_q[self.continuous]
            q[c], q[c + 1] = np.cos(qp[self.continuous]), np.sin(qp[self.continuous])
        v[self.idx_v] = d.qvel[self.dofadr]
        for iq, iv, qa, da in self.balls:
            w, x, y, z = d.qpos[qa:qa + 4]
            quat = np.array([x, y, z, w])
            q[iq:iq + 4] = quat / np.linalg.norm(quat)
            v[iv:iv + 3] = d.qvel[da:da + 3]
        for iq, iv, qa, da, X in self.free:
            w, x, y, z = d.qpos[qa + 3:qa + 7]
            quat = pin.Quaternion(w, x, y, z)
            quat.normalize()
            M = X.inverse() * pin.SE3(quat.matrix(), np.array(d.qpos[qa:qa + 3]))
            q[iq:iq + 7] = pin.SE3ToXYZQUAT(M)
            R = quat.matrix()
            v[iv:iv + 3] = R.T @ d.qvel[da:da + 3]
            v[iv + 3:iv + 6] = d.qvel[da + 3:da + 6]
        return q, v

    def velocity_map(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(T, Tdot v): MuJoCo's qvel = T v and qacc = T a + Tdot v at (q, v).

        T, shape (MuJoCo's nv, nv), is a permutation for one-dof and ball joints and, for a free
        joint, rotates the linear velocity from body to world axes; the rows of
        auxiliary joints (closures expressed with an extra body) are the rates of their
        coordinates, valid on the loops.
        """
        nv = self.robot.model.nv
        T = np.zeros((self.model.nv, nv))
        T[self.dofadr, self.idx_v] = 1.0
        for _, iv, _, da in self.balls:
            T[da:da + 3, iv:iv + 3] = np.eye(3)
        Tdv = np.zeros(self.model.nv)
        for _, da, _, J, g in (self._auxiliary(q, v, drift=True) if self.aux else []):
            T[da:da + len(g)] = J
            Tdv[da:da + len(g)] = g
        for iq, iv, _, da, X in self.free:
            R = (X * pin.XYZQUATToSE3(q[iq:iq + 7])).rotation
            T[da:da + 3, iv:iv + 3] = R
            T[da + 3:da + 6, iv + 3:iv + 6] = np.eye(3)
            Tdv[da:da + 3] = R @ np.cross(v[iv + 3:iv + 6], v[iv:iv + 3])
        return T, Tdv

    def end_effector(self) -> np.ndarray:
        """Task coordinates of the end effector from MuJoCo's site, shape (n_task,)."""
        d = self.data
        sites = [s for _, s in self.task_sites]
        # the task's own coordinates (roll-pitch-yaw about its reference), frame by frame
        fb = FrameBatch({f: k for k, (f, _) in enumerate(self.task_sites)},
                        p=np.array(d.site_xpos[sites]).reshape(1, len(sites), 3),
                        R=np.array(d.site_xmat[sites]).reshape(1, len(sites), 3, 3))
        return self.robot.task.value_batch(fb)[0]

    def constraint_violation(self) -> float:
        """MuJoCo's own largest equality-constraint violation |efc_pos| [m, rad]."""
        mj, d = self._mj, self.data
        if d.nefc == 0:
            return 0.0
        rows = np.asarray(d.efc_type) == mj.mjtConstraint.mjCNSTR_EQUALITY
        return float(np.max(np.abs(d.efc_pos[rows]))) if rows.any() else 0.0

    @property
    def settings(self) -> dict:
        """The settings, for reports."""
        return {"integrator": self.integrator, "solref": list(self.solref) if self.solref else
                "2*step, 1", "solimp": list(self.solimp), "mujoco": self._mj.__version__,
                "torque_sampling": "at every RK4 stage (mjcb_control)"
                if self.torque_sampling == "stages" else "midpoint of each step (zero-order hold)"}

    # -- run --------------------------------------------------------------------------
    def run(self, torques: TorqueInput, q0: np.ndarray, v0: np.ndarray, *, t0: float | None = None,
            t_end: float | None = None, dt: float | None = None, t_out=None) -> SimulationResult:
        """Integrate from (q0, v0) at t0 to t_end; same arguments as
        :meth:`parallel_dyn.simulation.engine.ClosedLoopSimulator.run`, except that ``dt``
        defaults to this simulator's ``dt`` and ``t_out`` to every ``dt``.

        MuJoCo's warnings are collected during the run (no MUJOCO_LOG.TXT is written)
        and quoted in the error.

        Raises:
            SimulationError: bad start state, non-finite state, or MuJoCo's bad qacc,
                qpos, qvel or ctrl warnings (with the time).
        """
        mj, m, d = self._mj, self.model, self.data
        check_torques(torques, self.actuated)
        t0, t_end, dt = resolve_time_span(torques, t0, t_end, self.dt if dt is None else dt)
        times = output_times(t0, t_end, dt, t_out)
        # the same start-state checks as our simulator (and the same exact projection)
        q, v = ClosedLoopSimulator(self.robot, self.actuated).check_start(q0, v0, t0=t0)
        with _HOOKS:  # MuJoCo's warning handler and control callback are process-wide
            messages: list[str] = []
            previous_handler = mj.get_mju_user_warning()
            # collect MuJoCo's warnings for the error message (instead of MUJOCO_LOG.TXT in
            # the working directory); the previous handler is restored below
            mj.set_mju_user_warning(messages.append)
            previous_control = mj.get_mjcb_control()
            try:
                mj.mj_resetData(m, d)
                self.set_state(q, v)
                d.time = t0
                d.ctrl[:] = torques(t0)
                mj.mj_forward(m, d)
                rec = Recorder(self.robot, len(times), len(self.actuated))
                self._record(rec, 0, times[0], torques(times[0]))
                warnings = {mj.mjtWarning.mjWARN_BADQACC: "accelerations (bad qacc)",
                            mj.mjtWarning.mjWARN_BADQPOS: "positions (bad qpos)",
                            mj.mjtWarning.mjWARN_BADQVEL: "velocities (bad qvel)",
                            mj.mjtWarning.mjWARN_BADCTRL: "actuator commands (bad ctrl)"}
                count0 = {w: 0 for w in warnings}
                worst_eq = self.constraint_violation()
                wall, steps, worst_loop = self._loop(times, dt, torques, rec, warnings, count0)
            except SimulationError as exc:
                if messages:
                    raise SimulationError(f"{exc.reason} (MuJoCo: {messages[0]})", t=exc.t,
                                          engine=self.engine) from None
                raise
            finally:
                mj.set_mju_user_warning(previous_handler)
                mj.set_mjcb_control(previous_control)
        worst_eq = max(worst_eq, worst_loop)
        settings = dict(self.settings, mujoco_equality_violation_max=worst_eq)
        return rec.result(self.engine, self.actuated, dt, steps, wall, settings)

    def _record(self, rec: Recorder, k: int, t: float, tau: np.ndarray) -> None:
        """Record MuJoCo's state as a Pinocchio state, with MuJoCo's own end effector."""
        q, v = self.get_state()
        rec.add(k, t, q, v, tau, x=self.end_effector())

    def _loop(self, times, dt, torques, rec, warnings, count0) -> tuple[float, int, float]:
        """The stepping loop of :meth:`run`; returns (wall time [s], steps, MuJoCo's
        largest equality violation at the records [m, rad])."""
        mj, m, d = self._mj, self.model, self.data
        wall = time.perf_counter()
        t = times[0]
        steps = 0
        worst = 0.0
        stages = self.torque_sampling == "stages"
        fric = self._friction
        grid, recorded = with_jumps(times, torques)
        end = [times[0]]  # the current step's end: a jump there takes the value before it
        if stages:
            t_lo, t_hi = times[0], times[-1]
            failure: list[BaseException] = []

            def control(_m, data) -> None:  # called by MuJoCo at every RK4 stage
                if failure:
                    return
                try:
                    tt = min(max(data.time, t_lo), t_hi)
                    data.ctrl[:] = torques.left(end[0]) if \
                        tt >= end[0] - 1e-9 * m.opt.timestep else torques(tt)
                    if fric is not None:
                        data.qfrc_applied[fric[0]] = -fric[1].joint_forces(data.qvel[fric[0]])
                except BaseException as exc:  # noqa: BLE001 - re-raised after the step
                    failure.append(exc)
            mj.set_mjcb_control(control)
        elif fric is not None:  # the friction at the evaluation's velocity (once per step)
            def friction(_m, data) -> None:
                data.qfrc_applied[fric[0]] = -fric[1].joint_forces(data.qvel[fric[0]])
            mj.set_mjcb_control(friction)
        k = 0
        for g in range(1, len(grid)):
            n, h = substeps(t, grid[g], dt)
            if m.opt.timestep != h:
                m.opt.timestep = h
                if self.solref is None:
                    m.eq_solref[:, 0] = 2.0 * h
            if stages:
                for s in range(n):
                    d.time = t + s * h  # the stage times from the grid, not a running sum
                    end[0] = grid[g] if s == n - 1 else t + (s + 1) * h
                    mj.mj_step(m, d)
                if failure:
                    raise failure[0]
            else:
                for s in range(n):
                    d.ctrl[:] = torques(t + (s + 0.5) * h)
                    mj.mj_step(m, d)
            steps += n
            t_prev, t = t, grid[g]
            hit = [what for w, what in warnings.items() if d.warning[w].number > count0[w]]
            if hit or not np.all(np.isfinite(d.qpos)):
                raise SimulationError(
                    f"MuJoCo reported invalid {', '.join(hit) or 'positions'} after "
                    f"t = {t_prev:.9g} s and reset its state: the torques are too large, "
                    "the step too long or the constraints inconsistent", t=t, engine=self.engine)
            if recorded[g]:
                k += 1
                worst = max(worst, self.constraint_violation())
                self._record(rec, k, t, torques(t))
        return time.perf_counter() - wall, steps, worst


def mujoco_closed_loop_terms(sim: MujocoSimulator, q: np.ndarray, v: np.ndarray,
                             a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """MuJoCo's own closed-loop dynamics terms at (q, v, a), in Pinocchio's velocity
    coordinates (through :meth:`MujocoSimulator.velocity_map`: b = T^T (M qacc + h),
    J = J_mj T).

    Returns:
        (M a + h + f(v)) [N*m], shape (nv,), from ``mj_fullM``, ``qfrc_bias`` and the
        joints' friction the runs apply (``qfrc_applied``; none by default); J, MuJoCo's
        equality-constraint Jacobian (its ``efc_J`` rows), shape (rows, nv); and G, an
        orthonormal basis of null(J), shape (nv, dof).
    """
    mj, m, d = sim._mj, sim.model, sim.data
    mj.mj_resetData(m, d)
    sim.set_state(q, v)
    mj.mj_forward(m, d)
    M = np.zeros((m.nv, m.nv))
    mj.mj_fullM(m, d, M)
    T, Tdv = sim.velocity_map(q, v)
    b = T.T @ (M @ (T @ a + Tdv) + np.asarray(d.qfrc_bias))
    if sim._friction is not None:  # what the run applies as qfrc_applied = -f(qvel)
        dofs, fr = sim._friction
        f = np.zeros(m.nv)
        f[dofs] = fr.joint_forces(np.asarray(d.qvel)[dofs])
        b = b + T.T @ f
    rows = np.asarray(d.efc_type) == mj.mjtConstraint.mjCNSTR_EQUALITY
    J = np.asarray(d.efc_J).reshape(d.nefc, m.nv)  # dense: the export sets jacobian="dense"
    J = J[rows] @ T
    _, s, vt = np.linalg.svd(J)
    rank = int(np.sum(s > 1e-10 * max(s.max(), 1e-300))) if s.size else 0
    G = vt[rank:].T
    return b, J, G
