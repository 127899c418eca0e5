"""Distribution objectives: a registry of quadratic costs on the actuator torques.

An objective turns the inverse-dynamics terms of a trajectory into the cost
``1/2 tau^T H tau + g^T tau`` of every sample (see :mod:`.distribution`). Adding one
is one function here decorated with ``@objective("name")`` (or in a module imported
below): it receives the :class:`~parallel_dyn.dynamics.inverse.ClosedLoopDynamics`
and the passive joints, and returns ``(H, g, regularisation)`` with shapes
(n, n_act, n_act), (n, n_act) and a JSON-able dict reported with the solution. The
decorator also declares what the other layers ask of it (:class:`Objective`: whether it
is square-only, needs redundancy or passive joints, its code in the controller's C++
step); they ask the entry and never compare objective names.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .. import kernels
from ..errors import DistributionError
from .inverse import ClosedLoopDynamics

#: Relative and absolute regularisation of the minimum-power weights [-, (rad/s)^2].
POWER_EPS = 1e-6
POWER_FLOOR = 1e-12
#: Regularisation entries that count samples: a run computed in chunks sums them
#: (:mod:`.chunked`); every other entry is the same for all chunks.
SUMMED_REGULARISATION = ("samples_at_rest",)


@dataclass(frozen=True)
class Objective:
    """A registered objective and what the other layers ask of it.

    Attributes:
        name: its name on the command line and in results;
        cost: ``cost(dyn, passive_joints) -> (H, g, regularisation)``;
        square_only: whether it applies only to a set with as many actuators as DOF
            (then a run uses the robot's non-redundant set by default);
        needs_redundancy: whether it means something only with more actuators than
            DOF (on a square set every such objective returns the unique torques):
            ``info``, bench suites and design studies offer it on redundant sets only;
        needs_passive_joints: whether it needs at least one passive joint (they are
            passed to its cost, and to the controller's C++ step);
        controller_code: its code in the controller's C++ step (src/controller.hpp,
            ``objective``: 0 H = I, 1 min-force, 2 min-power), or None: the controller
            runs it on the Python path;
        summary: one line for help texts.
    """

    name: str
    cost: Callable
    square_only: bool = False
    needs_redundancy: bool = False
    needs_passive_joints: bool = False
    controller_code: int | None = None
    summary: str = ""

    @property
    def actuation_kind(self) -> str:
        """The kind of actuation set a run uses by default: 'non_redundant' for a
        square-only objective, 'redundant' otherwise (:meth:`ParallelRobot.actuation_name`)."""
        return "non_redundant" if self.square_only else "redundant"

    def allowed_on(self, n_actuators: int, dof: int) -> bool:
        """Whether it means something for a set of ``n_actuators`` on ``dof`` DOF (a set
        with fewer actuators than DOF allows none)."""
        if n_actuators == dof:
            return not self.needs_redundancy
        return n_actuators > dof and not self.square_only


#: Every objective, by name, in registration order (the CLI lists them so).
OBJECTIVE_TYPES: dict[str, Objective] = {}


def objective(name: str, *, square_only: bool = False, needs_redundancy: bool = False,
              needs_passive_joints: bool = False, controller_code: int | None = None):
    """Decorator registering ``cost`` under ``name`` with its capabilities (see
    :class:`Objective`; its docstring's first line is the summary)."""
    def deco(cost):
        summary = (cost.__doc__ or "").strip().splitlines()[0] if cost.__doc__ else ""
        OBJECTIVE_TYPES[name] = Objective(name, cost, square_only, needs_redundancy,
                                          needs_passive_joints, controller_code, summary)
        return cost
    return deco


def objective_names() -> tuple[str, ...]:
    """The registered objectives' names, read when asked (so one registered later is in)."""
    return tuple(OBJECTIVE_TYPES)


def get_objective(name: str) -> Objective:
    """The objective of a name; DistributionError listing the valid names otherwise."""
    if not isinstance(name, str) or name not in OBJECTIVE_TYPES:
        raise DistributionError(f"unknown distribution objective {name!r}; valid: "
                                f"{', '.join(OBJECTIVE_TYPES)}")
    return OBJECTIVE_TYPES[name]


def allowed_objectives(n_actuators: int, dof: int) -> tuple[str, ...]:
    """The objectives that mean something for a set of ``n_actuators`` on ``dof`` DOF
    (:meth:`Objective.allowed_on`), in registration order."""
    return tuple(name for name, o in OBJECTIVE_TYPES.items() if o.allowed_on(n_actuators, dof))


def passive_force_map(dyn: ClosedLoopDynamics, joints) -> tuple[np.ndarray, np.ndarray]:
    """(F0, D): stacked reaction forces F = F0 + D tau at the joints, shapes (n, 3k), (n, 3k, n_act)."""
    idx = [dyn.joint_index(j) for j in joints]
    F0 = dyn.w0[:, idx, :3].reshape(len(dyn.t), -1)
    D = dyn.W[:, idx, :3, :].reshape(len(dyn.t), -1, len(dyn.actuated))
    return F0, D


def _identity(dyn: ClosedLoopDynamics):
    n, _, na = dyn.N.shape
    return np.broadcast_to(np.eye(na), (n, na, na)).copy(), np.zeros((n, na))


@objective("non-redundant", square_only=True, controller_code=0)
def non_redundant(dyn: ClosedLoopDynamics, passive_joints=()):
    """A square actuation set: the unique torques (H = I)."""
    return (*_identity(dyn), {})


@objective("min-force", needs_redundancy=True, needs_passive_joints=True, controller_code=1)
def min_force(dyn: ClosedLoopDynamics, passive_joints=()):
    """Least sum of squared reaction-force norms at the passive joints."""
    F0, D = passive_force_map(dyn, passive_joints)
    H, g = kernels.gram(D, F0)  # D^T D, D^T F0
    return H, g, {"passive_joints": list(passive_joints)}


@objective("min-power", needs_redundancy=True, controller_code=2)
def min_power(dyn: ClosedLoopDynamics, passive_joints=()):
    """Least sum of squared actuator powers (tau_i * qdot_i)^2, regularised."""
    na = dyn.N.shape[2]
    rate2 = dyn.actuated_rates**2
    w = rate2 + POWER_EPS * rate2.max(axis=1, keepdims=True) + POWER_FLOOR
    H = np.einsum("ka,ab->kab", w, np.eye(na))
    g = np.zeros((len(dyn.t), na))
    return H, g, {"weights": "alphadot_i^2 + eps*max_j alphadot_j^2 + floor",
                  "eps": POWER_EPS, "floor_rad2_per_s2": POWER_FLOOR,
                  "samples_at_rest": int(np.sum(rate2.max(axis=1) == 0.0))}


@objective("min-norm", needs_redundancy=True, controller_code=0)
def min_norm(dyn: ClosedLoopDynamics, passive_joints=()):
    """Least sum of squared torques (H = I)."""
    return (*_identity(dyn), {})
