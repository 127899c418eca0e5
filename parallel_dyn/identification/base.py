"""Base parameters: the combinations of the standard parameters a motion can identify.

The standard (Gautier) numerical method: stack the regressor ``W`` of many random
closed samples (random actuated positions within the joint reach, random actuated
rates and accelerations; the loops give the rest), scale every column to unit norm
(so that the rank does not depend on the units; a column at rounding level,
``BASE_ZERO_COLUMN_TOL``, is zero first), and take the QR decomposition with
column pivoting ``W_s P = Q R``. The rank r is the number of diagonal entries of R
above ``BASE_RANK_TOL`` times the first; the first r pivoted columns are independent
(set 1) and the others (set 2) are combinations of them, ``W2 = W1 K`` with
``K = R11^-1 R12`` (unscaled back to SI). The model is then ``W theta = W1 beta`` with
the base parameters ``beta = theta1 + K theta2``: each a named linear combination of
standard parameters (``m_l1 + 0.244 mx_l2 ...``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from ..errors import AssemblyError, ParallelDynError
from ..kinematics.reach import home_configuration, joint_reach
from ..kinematics.solvers import (KinematicTrajectory, acceleration_from_actuated,
                                  constraint_jacobian, solve_actuated, velocity_from_actuated)
from ..model.robot import ParallelRobot
from ..tolerances import BASE_COEFFICIENT_TOL, BASE_RANK_TOL, BASE_ZERO_COLUMN_TOL
from .regressor import Regressor, parameter_units, regressor

#: Random closed samples stacked for the base parameters (and tried at most 4 times
#: as many positions).
BASE_SAMPLES = 120
#: Fraction of each actuated joint's reach the random positions span.
REACH_FRACTION = 0.8
#: Smallest singular value of [K; S] relative to its largest kept in a random sample
#: (a sample nearer a type II singularity is drawn again).
SAMPLE_RCOND = 1e-3


@dataclass
class BaseParameters:
    """The base parameters of a robot (for an actuation set's offsets).

    Attributes:
        names: every standard parameter's name (p); units: their units (p);
        independent: indices of the pivoted independent columns (r);
        dependent: indices of the others (p - r);
        K: regrouping coefficients, shape (r, p - r): ``beta = theta[independent] +
        K theta[dependent]``; rank: r; tol: the rank tolerance used;
        diagonal: |R_ii| / |R_00| of the scaled QR, shape (min(rows, p),);
        column_rms: RMS of every base regressor column over the random samples (r,):
        the scale a log's columns are compared with (``EXCITATION_MIN_COLUMN``).
    """

    names: list[str]
    units: list[str]
    independent: np.ndarray
    dependent: np.ndarray
    K: np.ndarray
    rank: int
    tol: float
    diagonal: np.ndarray
    column_rms: np.ndarray | None = None

    @property
    def B(self) -> np.ndarray:
        """The combination matrix, shape (r, p): beta = B theta."""
        B = np.zeros((self.rank, len(self.names)))
        B[np.arange(self.rank), self.independent] = 1.0
        B[:, self.dependent] = self.K
        return B

    def values(self, theta: np.ndarray) -> np.ndarray:
        """Base parameters of standard parameters theta (p,): shape (r,)."""
        return self.B @ np.asarray(theta, float)

    def base_columns(self, W: np.ndarray) -> np.ndarray:
        """The base regressor (the independent columns) of W (..., p): shape (..., r)."""
        return W[..., self.independent]

    @property
    def base_names(self) -> list[str]:
        """A short name per base parameter: its independent standard parameter, with
        'R' appended when others regroup into it."""
        return [self.names[i] + ("R" if np.any(self.K[k] != 0) else "")
                for k, i in enumerate(self.independent)]

    def expressions(self, digits: int = 6) -> list[str]:
        """Each base parameter as a linear combination of standard parameters."""
        out = []
        for k, i in enumerate(self.independent):
            terms = [self.names[i]]
            for c, j in sorted(zip(self.K[k], self.dependent), key=lambda cj: cj[1]):
                if c == 0:
                    continue
                mag = abs(c)
                coef = "" if np.isclose(mag, 1.0, rtol=1e-12, atol=0) else f"{mag:.{digits}g} "
                terms.append(f"{'-' if c < 0 else '+'} {coef}{self.names[j]}")
            out.append(" ".join(terms))
        return out

    def unidentifiable(self) -> list[str]:
        """Standard parameters with no effect on the motion (zero columns): they are
        in no base parameter."""
        return [self.names[j] for c, j in enumerate(self.dependent) if not np.any(self.K[:, c])]

    def describe(self) -> str:
        """A printable table: base parameter, unit, combination."""
        lines = [f"{self.rank} base parameters of {len(self.names)} standard ones "
                 f"(rank tolerance {self.tol:g}):"]
        width = max((len(n) for n in self.base_names), default=0)
        for name, i, expr in zip(self.base_names, self.independent, self.expressions()):
            lines.append(f"  {name:<{width}}  [{self.units[i]}]  = {expr}")
        return "\n".join(lines)


_REACH: dict = {}


def cached_joint_reach(robot: ParallelRobot, joints: tuple[str, ...], working_mode: str | None = None):
    """(home configuration, :func:`parallel_dyn.kinematics.reach.joint_reach`) of a set,
    cached per robot, set and working mode (the sweeps cost hundreds of solves; base
    parameters and excitation of one robot share them)."""
    key = (id(robot.model), tuple(joints), working_mode)
    hit = _REACH.get(key)
    if hit is not None and hit[0] is robot.model:
        return hit[1], hit[2]
    q0 = home_configuration(robot, working_mode)
    reach = joint_reach(robot, tuple(joints), working_mode, q_home=q0)
    if len(_REACH) >= 16:
        _REACH.pop(next(iter(_REACH)))
    _REACH[key] = (robot.model, q0, reach)   # the model kept: its id stays unique
    return q0, reach


def random_samples(robot: ParallelRobot, n: int = BASE_SAMPLES, *, seed: int = 0,
                   working_mode: str | None = None) -> KinematicTrajectory:
    """Random closed samples: positions of the non-redundant actuated set uniform within
    ``REACH_FRACTION`` of its joint reach around the working mode, rates and
    accelerations standard normal [rad/s, rad/s^2 or m/s, m/s^2]; the loops give the
    other joints (forward kinematics from home, so every sample is on the working
    mode's branch or on one next to it: any closed configuration serves)."""
    rng = np.random.default_rng(seed)
    joints = robot.actuation(robot.actuation_name("non_redundant"))
    q0, reach = cached_joint_reach(robot, joints, working_mode)
    lo, hi = reach.home - REACH_FRACTION * reach.minus, reach.home + REACH_FRACTION * reach.plus
    S = robot.selection(joints)
    Q, V, A = [], [], []
    for _ in range(4 * n):
        if len(Q) == n:
            break
        try:
            q = solve_actuated(robot, rng.uniform(lo, hi), joints, q0)
        except (AssemblyError, np.linalg.LinAlgError):
            continue
        sv = np.linalg.svd(np.vstack([constraint_jacobian(robot, q), S]), compute_uv=False)
        if sv[-1] < SAMPLE_RCOND * sv[0]:
            continue
        v = velocity_from_actuated(robot, q, joints, rng.standard_normal(len(joints)))
        a = acceleration_from_actuated(robot, q, v, joints, rng.standard_normal(len(joints)))
        Q.append(q), V.append(v), A.append(a)
    if len(Q) < max(2, n // 4):
        raise ParallelDynError(f"robot '{robot.name}': only {len(Q)} random closed samples of "
                               f"{4 * n} tries; the base parameters need a robot that moves")
    k, d = len(Q), robot.task.size
    z = np.zeros((k, d))
    return KinematicTrajectory(np.arange(k, dtype=float), z, z, z, np.array(Q), np.array(V),
                               np.array(A), np.ones(k))


def qr_base(W: np.ndarray, names: list[str], units: list[str], *,
            tol: float = BASE_RANK_TOL) -> BaseParameters:
    """Base parameters from a stacked regressor W, shape (rows, p) (module docstring)."""
    W = np.asarray(W, float)
    norms = np.linalg.norm(W, axis=0)
    zero = norms <= BASE_ZERO_COLUMN_TOL * norms.max()   # rounding: no effect at all
    W = np.where(zero, 0.0, W)
    scale = np.where(zero, 1.0, norms)
    # the zero columns (a planar robot's out-of-plane moments: 63 of the 3-RRR's 99) are
    # dependent with no coefficient: left out of the QR, which is then small enough for
    # OpenBLAS to run on one thread (see estimate.QR_BLOCK_ENTRIES)
    live, dead = np.nonzero(~zero)[0], np.nonzero(zero)[0]
    R, pv = scipy.linalg.qr(W[:, live] / scale[live], mode="r", pivoting=True)
    piv = np.concatenate([live[pv], dead])
    diag = np.zeros(min(W.shape))
    diag[:min(R.shape)] = np.abs(np.diag(R))
    ref = diag[0] if diag.size and diag[0] > 0 else 1.0
    rank = int(np.sum(diag > tol * ref))
    ind, dep = piv[:rank], piv[rank:]
    Ks = np.zeros((rank, len(dep)))
    if rank:
        Ks[:, :R.shape[1] - rank] = scipy.linalg.solve_triangular(R[:rank, :rank],
                                                                  R[:rank, rank:])
    K = Ks * scale[dep][None, :] / scale[ind][:, None]
    K[np.abs(Ks) < BASE_COEFFICIENT_TOL] = 0.0   # rounding-level regrouping is none
    order = np.argsort(ind, kind="stable")       # base parameters in the names' order
    ind = ind[order]
    return BaseParameters(list(names), list(units), ind, dep, K[order], rank, tol,
                          diag / ref, np.sqrt(np.mean(W[:, ind] ** 2, axis=0)))


def base_parameters(robot: ParallelRobot, actuation: str | tuple[str, ...] | None = None, *,
                    samples: int = BASE_SAMPLES, seed: int = 0, friction: bool = True,
                    tol: float = BASE_RANK_TOL, working_mode: str | None = None) -> BaseParameters:
    """The base parameters of a robot (module docstring).

    Args:
        actuation: the set whose actuator offsets are parameters (default: the robot's
            non-redundant set); samples: random closed samples stacked; seed: their
            seed; friction: include friction and offsets; tol: the rank tolerance
            (:data:`parallel_dyn.tolerances.BASE_RANK_TOL`).
    Returns:
        :class:`BaseParameters`; ``print(bp.describe())`` lists them.
    """
    motion = random_samples(robot, samples, seed=seed, working_mode=working_mode)
    reg = regressor(robot, motion, actuation, friction=friction)
    return base_of(robot, reg, tol=tol)


def base_of(robot: ParallelRobot, reg: Regressor, *, tol: float = BASE_RANK_TOL) -> BaseParameters:
    """Base parameters from an already computed regressor of generic samples."""
    units = parameter_units(robot, reg.actuated)[:reg.p]
    return qr_base(reg.stacked(), reg.names, units, tol=tol)
