"""Library side of ``parallel-dyn check``: every problem of a robot, not only the first,
and the smoke checks every catalog robot passes.

- the smoke checks (used by ``parallel-dyn check``, the tests and
  ``benchmarks/bench_catalog.py``): :func:`start_configuration`, :func:`actuated_motion`
  builds a small smooth motion of the actuated joints, :func:`jacobian_errors` compares
  every derivative the solvers use with finite differences, and :func:`round_trip`
  replays the inverse-dynamics torques through Pinocchio's constrained forward dynamics;
- :func:`partial_problems`: when a schema-1 robot.yaml has errors, the parts that are
  valid (loops, actuation sets, working modes) are still assembled, so that mobility
  and actuation problems are reported together with the description's errors;
- :func:`physics_problems`: the smoke checks of a loaded robot (the loop residual after
  assembly, :func:`jacobian_errors`, and the inverse-then-forward round trip
  :func:`round_trip` on a small actuated motion), against the bounds below.
"""
from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from ..importers.native import (build_tree_model, check_mobility, parse_spec, read_yaml,
                                robot_yaml_format)
from ..errors import ParallelDynError
from ..kinematics.solvers import (KinematicTrajectory, acceleration_from_actuated, assemble,
                                  loop_residual, solve_actuated, solve_task,
                                  task_velocity_matrix, update_kinematics, update_motion,
                                  velocity_from_actuated)
from ..dynamics.pipeline import inverse_dynamics
from ..model.robot import ParallelRobot, WorkingMode
from ..model.tasks import TaskMap

#: Bounds of the physics smoke checks: assembly residual and the task error at the
#: configuration's own coordinates [m, rad]; finite-difference agreement (h = 1e-6,
#: central) [-]; round trip relative error [-].
RESIDUAL_BOUND = 1e-10
FD_BOUND = 1e-6
ROUND_TRIP_BOUND = 1e-8

#: What each entry of jacobian_errors compares, for the messages.
FD_CHECKS = {"K": "the loop Jacobian K and differences of the loop residual",
             "task": "the task Jacobian and differences of the task error",
             "drift": "the loop drift gamma and differences of K along v",
             "task_drift": "the task drift and differences of the task Jacobian along v"}


# -- smoke checks ---------------------------------------------------------------------------

def start_configuration(robot: ParallelRobot, working_mode: str | None = None) -> np.ndarray:
    """The closed start configuration of a working mode (default: the first): the
    inverse kinematics at its task point when it has one, else its guess assembled
    by Newton. Shape (nq,)."""
    mode = robot.working_mode(working_mode)
    if mode.task is not None:
        return solve_task(robot, mode.task, mode.q_guess)
    return assemble(robot, mode.q_guess)


def actuated_motion(robot: ParallelRobot, *, amplitude: float = 0.05, duration: float = 0.5,
                    samples: int = 11, actuation: str | None = None,
                    working_mode: str | None = None) -> KinematicTrajectory:
    """A small smooth motion of the actuated joints, with every joint's q, v, a.

    Actuated joint k follows ``q_k(t) = q_k0 + d_k (1 - cos(pi t / T)) / 2`` with
    ``d_k = amplitude * (-1)^k * (1 - 0.3 k / n)`` (so the joints do not all move
    alike); the other joints follow from the loops (forward kinematics by Newton).

    Args:
        amplitude: largest actuated displacement [rad or m]; duration: T [s];
        samples: number of samples; actuation: the set that defines the motion
            (default: the robot's non-redundant set, so the motion is consistent);
        working_mode: assembly branch (default: the robot's first).
    Returns:
        the motion, with task coordinates, velocities and accelerations filled in.
    """
    joints = robot.actuation(actuation or robot.actuation_name("non_redundant"))
    model = robot.model
    q = start_configuration(robot, working_mode)
    n = len(joints)
    d = amplitude * np.array([(-1.0) ** k * (1.0 - 0.3 * k / max(n, 1)) for k in range(n)])
    t = np.linspace(0.0, duration, samples)
    w = np.pi / duration
    q_act0 = robot.joint_positions(q, joints)  # (angles of continuous joints)
    nt = robot.task.size
    out = {k: [] for k in ("q", "v", "a", "x", "xd", "xdd", "det")}
    for tk in t:
        qa = q_act0 + d * (1.0 - np.cos(w * tk)) / 2.0
        va = d * w * np.sin(w * tk) / 2.0
        aa = d * w * w * np.cos(w * tk) / 2.0
        q = solve_actuated(robot, qa, joints, q)
        v = velocity_from_actuated(robot, q, joints, va)
        a = acceleration_from_actuated(robot, q, v, joints, aa)
        update_motion(robot, q, v)
        drift = robot.task.drift(model, robot.data)
        update_kinematics(robot, q)
        J = robot.task.jacobian(model, robot.data)
        A = task_velocity_matrix(robot)
        out["q"].append(q)
        out["v"].append(v)
        out["a"].append(a)
        out["x"].append(robot.task.value(robot.data))
        out["xd"].append(J @ v)
        out["xdd"].append(J @ a + drift)
        out["det"].append(np.linalg.det(A) if A.shape[0] == A.shape[1] else
                          np.linalg.svd(A, compute_uv=False)[-1])
    arr = {k: np.array(v) for k, v in out.items()}
    return KinematicTrajectory(t, arr["x"].reshape(-1, nt), arr["xd"].reshape(-1, nt),
                               arr["xdd"].reshape(-1, nt), arr["q"], arr["v"], arr["a"],
                               arr["det"])


class RoundTrip(NamedTuple):
    """Inverse-then-forward dynamics agreement along a motion.

    Attributes:
        acceleration: max_k ||a_fd - a|| / max_k ||a|| (relative; a [rad/s^2, m/s^2]);
        loop_forces: max_k ||lam_fd - lam|| / max_k ||lam|| (relative; lam [N, N*m]);
        loop_velocity: max_k ||K v|| along the motion [m/s, rad/s].
    """

    acceleration: float
    loop_forces: float
    loop_velocity: float


def round_trip(robot: ParallelRobot, motion: KinematicTrajectory, actuated: tuple[str, ...],
               tau: np.ndarray, loop_forces: np.ndarray | None = None) -> RoundTrip:
    """Replay actuator torques in Pinocchio's constrained forward dynamics.

    For every sample, ``pin.forwardDynamics(model, data, q, v, S^T tau - f(v), K, gamma)``
    solves ``M a + h = S^T tau - f(v) + K^T lam, K a + gamma = 0`` for (a, lam) (f the
    joints' friction, ``robot.friction``, if any); the
    inverse dynamics that produced ``tau`` must be recovered. A non-finite forward
    solution (singular mass matrix) gives infinite errors.

    Args:
        motion: the motion the torques were computed for; actuated: joint names (n_act);
        tau: actuator torques [N*m or N], shape (n, n_act);
        loop_forces: the inverse dynamics' loop multipliers, shape (n, m), to compare too.
    """
    model, data = robot.model, robot.data
    S = robot.selection(actuated)
    da, a_ref, dl, l_ref, kv = 0.0, 0.0, 0.0, 0.0, 0.0
    for k in range(len(motion.t)):
        q, v, a = motion.q[k], motion.v[k], motion.a[k]
        update_motion(robot, q, v)
        gamma = robot.loops.drift(model, data)
        update_kinematics(robot, q)
        K = robot.loops.jacobian(model, data)
        tau_tree = S.T @ tau[k]
        if robot.friction is not None:  # the joints' friction (model/friction.py)
            tau_tree = tau_tree - robot.friction.generalized_forces(v)
        a_fd = pin.forwardDynamics(model, data, q, v, tau_tree, K, gamma, 0.0).copy()
        if not np.all(np.isfinite(a_fd)):
            return RoundTrip(float("inf"), float("inf"), float(np.linalg.norm(K @ v)))
        da = max(da, float(np.linalg.norm(a_fd - a)))
        a_ref = max(a_ref, float(np.linalg.norm(a)))
        kv = max(kv, float(np.linalg.norm(K @ v)))
        if loop_forces is not None:
            dl = max(dl, float(np.linalg.norm(data.lambda_c - loop_forces[k])))
            l_ref = max(l_ref, float(np.linalg.norm(loop_forces[k])))
    return RoundTrip(da / max(a_ref, 1e-300), dl / max(l_ref, 1e-300) if loop_forces is not None
                     else float("nan"), kv)


def jacobian_errors(robot: ParallelRobot, q: np.ndarray, v: np.ndarray, *, h: float = 1e-6,
                    seed: int = 0) -> dict:
    """The derivatives the solvers use, against central differences of the functions
    they solve, at a closed configuration q and an admissible velocity v (K v = 0).

    With delta a random unit tangent direction and ``q +- h delta`` from
    ``pin.integrate``:

    - ``K``: ``(phi(q + h delta) - phi(q - h delta)) / 2h`` against ``K delta``, phi the
      loop residual (``robot.loops.residual_batch``) that Newton closes;
    - ``task``: the same difference of the task *error* ``e(q; x*)``
      (``robot.task.error_batch``, the function position solvers zero; rotation rows
      are the world orientation error) against ``J_task delta``, with x* the task
      coordinates at q: at the solution of x*, J_task must be its derivative;
    - ``task_zero``: ``max |e(q; x*)|`` [m, rad], absolute: the error vanishes at the
      configuration's own coordinates (so that q solves x*);
    - ``drift``: ``(K(q + h v) - K(q - h v)) v / 2h`` against gamma
      (``robot.loops.drift``);
    - ``task_drift``: the same with J_task against ``robot.task.drift`` (J_task_dot v,
      the term inverse dynamics adds to J_task a).

    Returns:
        {'K', 'task', 'task_zero', 'drift', 'task_drift'}; except task_zero, each
        ||fd - analytic|| / ||analytic|| (absolute when the analytic value vanishes).
    """
    model, data = robot.model, robot.data
    rng = np.random.default_rng(seed)
    delta = rng.normal(size=model.nv)
    delta /= np.linalg.norm(delta)
    Q = np.array([q] + [pin.integrate(model, q, s * h * d)
                        for d in (delta, v) for s in (1.0, -1.0)])  # q, q +- h delta, q +- h v
    fb = robot.frame_sampler.sample_positions(model, data, Q)
    phi = robot.loops.residual_batch(fb)
    K = robot.loops.jacobian_batch(fb)
    target = np.repeat(robot.task.value_batch(fb)[:1], len(Q), axis=0)
    err = robot.task.error_batch(fb, target)
    J = robot.task.jacobian_batch(fb)

    def rel(fd, an):
        d = float(np.linalg.norm(fd - an))
        n = float(np.linalg.norm(an))
        return d / n if n > 1e-9 else d

    update_motion(robot, q, v)
    gamma = robot.loops.drift(model, data)
    task_drift = robot.task.drift(model, data)
    return {"K": rel((phi[1] - phi[2]) / (2 * h), K[0] @ delta),
            "task": rel((err[1] - err[2]) / (2 * h), J[0] @ delta),
            "task_zero": float(np.abs(err[0]).max(initial=0.0)),
            "drift": rel((K[3] - K[4]) @ v / (2 * h), gamma),
            "task_drift": rel((J[3] - J[4]) @ v / (2 * h), task_drift)}


# -- every problem of a robot -----------------------------------------------------------------

def partial_problems(folder: str | Path) -> tuple[list[str], list[str]]:
    """Mobility and actuation problems of a schema-1 folder whose robot.yaml has errors.

    When every loop is valid, the valid parts (loops, actuation sets, working modes)
    are assembled with a placeholder task if the declared one is invalid; problems
    about the task's size are kept only when the declared coordinates were valid.
    With an invalid loop the mobility is unknown: a note says so.

    Returns:
        (problems, notes).
    """
    folder = Path(folder)
    try:
        spec = read_yaml(folder / "robot.yaml")
        if robot_yaml_format(spec) != "native":
            return [], []
        model = build_tree_model(folder / str(spec.get("urdf", "robot.urdf")))
    except ParallelDynError:
        return [], []
    parts, _ = parse_spec(spec, model, str(folder))
    declared = spec.get("loops") if isinstance(spec.get("loops"), list) else []
    if len(parts["loops"].closures) < len(declared):
        return [], ["mobility and actuation are checked once every loop is valid"]
    sets = parts.get("actuation_sets") or {}
    if not sets or not parts.get("working_modes"):
        return [], []
    task = parts.get("task")
    placeholder = task is None
    if placeholder:
        task = TaskMap(model.frames[-1].name, model.nframes - 1, ["x"])
    modes = {k: WorkingMode(k, m.q_guess, None) for k, m in parts["working_modes"].items()}
    g = parts.get("gravity")
    robot = ParallelRobot("partial", model, parts["loops"], sets, tuple(parts["passive_joints"]),
                          task, modes)
    if g is not None:
        model.gravity = pin.Motion(np.asarray(g, float), np.zeros(3))
    try:
        found = check_mobility(robot)
    except ParallelDynError as exc:
        return [str(exc)], []
    if placeholder:
        found = [p for p in found if "end effector has" not in p]
    return found, []


def physics_problems(robot: ParallelRobot) -> tuple[list[str], dict]:
    """Run the smoke checks on a loaded robot against the bounds above.

    Returns:
        (problems, one line each; measured values: 'assembly_residual' [m, rad],
        'finite_differences' (jacobian_errors' dict), 'round_trip' {'acceleration',
        'loop_forces'} (relative)).
    """
    problems: list[str] = []
    out: dict = {}
    try:
        q = start_configuration(robot)
        out["assembly_residual"] = float(abs(loop_residual(robot, q)).max(initial=0.0))
        motion = actuated_motion(robot, amplitude=0.02, samples=7)
        out["finite_differences"] = jacobian_errors(robot, motion.q[3], motion.v[3])
        res = inverse_dynamics(robot, motion, "non-redundant",
                               actuation=robot.actuation_name("non_redundant"))
        rt = round_trip(robot, motion, res.actuated, res.tau, res.loop_forces)
        out["round_trip"] = {"acceleration": rt.acceleration, "loop_forces": rt.loop_forces}
    except ParallelDynError as exc:
        return [f"physics: {exc}"], out
    if out["assembly_residual"] >= RESIDUAL_BOUND:
        problems.append(f"physics: loop residual after assembly {out['assembly_residual']:.2e} "
                        f">= {RESIDUAL_BOUND:g}")
    fd = dict(out["finite_differences"])
    zero = fd.pop("task_zero")
    if not zero < RESIDUAL_BOUND:
        problems.append(f"physics: the task error at the configuration's own task coordinates "
                        f"is {zero:.2e} (should vanish) >= {RESIDUAL_BOUND:g}")
    for k, v in fd.items():
        if not v < FD_BOUND:
            problems.append(f"physics: {FD_CHECKS.get(k, k)} differ by {v:.2e} (relative) "
                            f">= {FD_BOUND:g}")
    for k, v in out["round_trip"].items():
        if not v < ROUND_TRIP_BOUND:
            problems.append(f"physics: inverse-then-forward round trip of the {k.replace('_', ' ')} "
                            f"is off by {v:.2e} (relative) >= {ROUND_TRIP_BOUND:g}")
    return problems, out
