"""The robot catalog: every robot parallel_dyn can load, with its metadata.

Entries come from three places:

- ``builtin``: the folders of ``robots/`` (URDF + robot.yaml, or an SDF/MJCF
  description named in robot.yaml), loaded with
  :func:`parallel_dyn.importers.native.load_robot`;
- ``gepetto``: the Gepetto "Extended URDF" robots of example-parallel-robots,
  when their folder is found (``$PARALLEL_DYN_THIRDPARTY`` when set, else
  ``shared/thirdparty/example-parallel-robots/robots`` beside the repository:
  :func:`thirdparty_dir`); they are used in place, never copied;
- ``sdf``: Cassie, from example-robot-data's ``cassie_v2.sdf`` when that package is
  installed (:mod:`parallel_dyn.importers.sdf`);
- robots that fail to load stay in the catalog with the reason.

The module also holds the smoke checks every entry must pass (used by
``parallel-dyn check``, the tests and ``benchmarks/bench_catalog.py``):
:func:`actuated_motion` builds a small smooth motion of the actuated joints, and
:func:`round_trip` replays the inverse-dynamics torques through Pinocchio's
constrained forward dynamics.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from .native import builtin_robots, load_robot, robots_dir
from ..errors import ParallelDynError, UnknownNameError
from ..kinematics.solvers import (KinematicTrajectory, acceleration_from_actuated, assemble,
                         solve_actuated, solve_task, task_velocity_matrix, update_kinematics,
                         update_motion, velocity_from_actuated)
from ..model.robot import ParallelRobot

#: Prefix of the catalog names of the Gepetto example-parallel-robots models.
GEPETTO_PREFIX = "gepetto/"
GEPETTO_SOURCE = "Gepetto example-parallel-robots"
GEPETTO_LICENSE = "BSD-2-Clause (see the LICENSE beside the robots folder)"


@dataclass(frozen=True)
class CatalogEntry:
    """One robot of the catalog.

    Attributes:
        name: catalog name (``gepetto/<folder>`` for third-party robots);
        kind: 'builtin', 'gepetto' or 'sdf'; path: the robot folder (or SDF file).
    """

    name: str
    kind: str
    path: Path


#: Environment variable naming the example-parallel-robots ``robots`` folder.
THIRDPARTY_ENV = "PARALLEL_DYN_THIRDPARTY"


def thirdparty_candidates() -> list[Path]:
    """Where :func:`thirdparty_dir` looks, in order: ``$PARALLEL_DYN_THIRDPARTY`` alone
    when it is set (an explicit choice is not second-guessed), else
    ``../shared/thirdparty/example-parallel-robots/robots`` beside the repository."""
    env = os.environ.get(THIRDPARTY_ENV)
    if env:
        return [Path(env).expanduser()]
    repo = robots_dir().resolve().parent
    return [repo.parent / "shared" / "thirdparty" / "example-parallel-robots" / "robots"]


def thirdparty_dir() -> Path | None:
    """The example-parallel-robots ``robots`` folder, or None when absent."""
    for c in thirdparty_candidates():
        if c.is_dir():
            return c
    return None


def thirdparty_hint() -> str:
    """Why the Gepetto robots are missing and how to provide them (one line)."""
    where = ", ".join(str(c) for c in thirdparty_candidates())
    return (f"example-parallel-robots not found (looked in {where}); set ${THIRDPARTY_ENV} "
            "to its 'robots' folder")


def entries() -> list[CatalogEntry]:
    """Every catalog entry, built-in robots first."""
    from .sdf import cassie_sdf_path
    out = [CatalogEntry(n, "builtin", robots_dir() / n) for n in builtin_robots()]
    sdf = cassie_sdf_path()
    if sdf is not None:
        out.append(CatalogEntry("cassie", "sdf", sdf))
    tp = thirdparty_dir()
    if tp is not None:
        for d in sorted(tp.iterdir()):
            if (d / "robot.yaml").is_file() and (d / "robot.urdf").is_file():
                out.append(CatalogEntry(GEPETTO_PREFIX + d.name, "gepetto", d))
    return out


def find_entry(name: str) -> CatalogEntry:
    """The entry of a catalog name; raises with the valid names."""
    for e in entries():
        if e.name == name:
            return e
    raise UnknownNameError("catalog robot", name, [e.name for e in entries()])


def load_entry(name: str) -> ParallelRobot:
    """Load a catalog robot by name (see :func:`entries`)."""
    e = find_entry(name)
    if e.kind == "sdf":
        from .sdf import load_cassie
        return load_cassie(e.path)
    robot = load_robot(e.path)
    if e.kind == "gepetto":
        robot.name = e.name
        robot.meta.setdefault("source", GEPETTO_SOURCE)
        robot.meta["source"] = robot.meta["source"] or GEPETTO_SOURCE
        robot.meta["license"] = robot.meta.get("license") or GEPETTO_LICENSE
    return robot


def resolve(name_or_path: str | Path) -> ParallelRobot:
    """Load a robot from a catalog name (e.g. ``gepetto/talos_like``), a built-in name,
    a robot folder, an MJCF file (``.xml``) or a Cassie SDF file: what the command-line
    tools accept."""
    name = str(name_or_path)
    path = Path(name)
    if path.is_file() and path.suffix.lower() == ".xml":
        from .mjcf import load_mjcf
        return load_mjcf(path)
    if path.is_file() and path.suffix.lower() == ".sdf":
        from .sdf import load_cassie
        return load_cassie(path)
    names = {e.name for e in entries()}
    if not path.exists() and name in names and name not in builtin_robots():
        return load_entry(name)
    if not path.exists() and name not in names:
        missing = f" ({thirdparty_hint()})" if name.startswith(GEPETTO_PREFIX) and \
            thirdparty_dir() is None else ""
        raise UnknownNameError("robot", name, names,
                               where="the catalog (parallel-dyn list); or give a robot folder, "
                                     f"an MJCF .xml or a Cassie .sdf file{missing}")
    return load_robot(name_or_path)


def catalog() -> list[dict]:
    """One summary per entry: name, dof, loops, rows, actuation sets, sizes, source.

    An entry that fails to load has the keys name, kind, path and error.
    """
    out = []
    for e in entries():
        try:
            s = load_entry(e.name).summary()
        except ParallelDynError as exc:
            out.append({"name": e.name, "kind": e.kind, "path": str(e.path), "error": str(exc)})
            continue
        s["name"] = e.name
        s["kind"] = e.kind
        s["path"] = str(e.path)
        out.append(s)
    return out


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
    q_act0 = robot.joint_positions(q, joints)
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

    For every sample, ``pin.forwardDynamics(model, data, q, v, S^T tau, K, gamma)``
    solves ``M a + h = S^T tau + K^T lam, K a + gamma = 0`` for (a, lam); the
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
        a_fd = pin.forwardDynamics(model, data, q, v, S.T @ tau[k], K, gamma, 0.0).copy()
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
