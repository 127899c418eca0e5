"""Loop cuts: the closures an importer declares, their full errors and their assembly.

A cut says that two frames of the open tree coincide when the mechanism is assembled:
their origins (kind 'point', 3 rows) or their poses (kind 'frame', 6 rows). The full
rows may be redundant in the mechanism (a weld on a planar loop); the reduction
(:mod:`parallel_dyn.importers.reduction`) keeps the independent ones. Here: the cut
record, its full error ``e = [R_a^T (p_b - p_a), log3(R_a^T R_b)]`` [m, rad] with its
exact Jacobian, Levenberg-Marquardt assembly of all cuts, and the check that every
declared row holds (:func:`cut_residual`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..errors import AssemblyError
from ..model.closures import SubspaceClosure
from ..model.frames import FrameSampler
from ..model.robot import ParallelRobot
from ..tolerances import ASSEMBLY_TOL  # on the full cut error [m, rad]
from ..tolerances import LM_DAMPING_MAX, LM_DAMPING_MIN


@dataclass(frozen=True)
class Cut:
    """A declared loop cut: frames A and B coincide (kind 'point': origins; 'frame': poses)."""

    name: str
    frame_a: str
    frame_b: str
    kind: str

    @property
    def dim(self) -> int:
        """Rows of the full closure."""
        return 3 if self.kind == "point" else 6


def full_closures(model: pin.Model, cuts: list[Cut]) -> list[SubspaceClosure]:
    """Every row of each cut as a closure (basis = identity, 3 or 6 rows), in cut order."""
    out = []
    for c in cuts:
        fa, fb = model.getFrameId(c.frame_a), model.getFrameId(c.frame_b)
        out.append(SubspaceClosure(c.name, "subspace", c.frame_a, c.frame_b, fa, fb,
                                   model.frames[fa].parentJoint, model.frames[fb].parentJoint,
                                   basis=np.eye(c.dim), parent_kind=c.kind))
    return out


def cut_errors(model: pin.Model, data: pin.Data, cuts: list[Cut], q: np.ndarray,
               *, jacobian: bool = True) -> tuple[list[np.ndarray], list[np.ndarray] | None]:
    """Full cut errors e_k (3 or 6 each) [m, rad] and, optionally, de_k/dq (exact)."""
    closures = full_closures(model, cuts)
    sampler = FrameSampler([f for c in closures for f in (c.frame_a_id, c.frame_b_id)],
                           rotations=True, angular_velocity=False)
    fb = sampler.sample_positions(model, data, np.asarray(q, float)[None])
    errs = [c.error_batch(fb)[0] for c in closures]
    jacs = [c.error_jacobian_batch(fb)[0] for c in closures] if jacobian else None
    return errs, jacs


def _lm(model: pin.Model, cuts: list[Cut], q: np.ndarray, tol: float, max_iter: int):
    """Levenberg-Marquardt on the full cut errors from q: (q, residual, iterations, errors)."""
    data = model.createData()
    errs, jacs = cut_errors(model, data, cuts, q)
    e, J = np.concatenate(errs), np.vstack(jacs)
    cost = float(e @ e)
    mu, it = 1e-2, 0
    eye = np.eye(model.nv)
    for it in range(max_iter):
        if np.sqrt(cost) < tol:
            break
        dq = -np.linalg.solve(J.T @ J + mu * eye, J.T @ e)
        qn = pin.integrate(model, q, dq)
        errs_n, jacs_n = cut_errors(model, data, cuts, qn)
        en = np.concatenate(errs_n)
        if en @ en < cost:
            q, e, J, errs, cost = qn, en, np.vstack(jacs_n), errs_n, float(en @ en)
            mu = max(mu / 3.0, LM_DAMPING_MIN)
        else:
            mu *= 3.0
            if mu > LM_DAMPING_MAX:
                break
    return q, float(np.sqrt(cost)), it, errs


def assemble_cuts(model: pin.Model, cuts: list[Cut], q0: np.ndarray, *,
                  tol: float = ASSEMBLY_TOL, max_iter: int = 500, restarts: int = 8,
                  start: str = "neutral pose") -> np.ndarray:
    """Close the declared cuts from q0: Levenberg-Marquardt on the full errors.

    The full rows may be redundant (rank deficient): LM handles that. When it stalls
    (a straight reference pose is a stationary point), it restarts from seeded
    perturbations of q0 (normal, 0.3 rad) and keeps the first assembly found.

    Returns:
        q, shape (nq,), with every full cut error below ``tol``.
    Raises:
        AssemblyError: no convergence; the message lists each cut's remaining error.
    """
    q0 = np.asarray(q0, float)
    q, res, it, errs = _lm(model, cuts, q0.copy(), tol, max_iter)
    rng = np.random.default_rng(0)
    tries = 0
    while res >= tol and tries < restarts:
        tries += 1
        qs = pin.integrate(model, q0, rng.normal(0.0, 0.3, model.nv))
        qt, rt, it_t, errs_t = _lm(model, cuts, qs, tol, max_iter)
        if rt < res:
            q, res, it, errs = qt, rt, it_t, errs_t
    if res >= tol:
        detail = ", ".join(f"{c.name} {np.linalg.norm(ek[:3]):.2e} m / "
                           f"{(np.linalg.norm(ek[3:]) if c.dim == 6 else 0.0):.2e} rad"
                           for c, ek in zip(cuts, errs))
        raise AssemblyError(f"the declared cuts cannot all be closed from the {start} "
                            f"(best least-squares minimum of {1 + restarts} starts; remaining "
                            f"error per cut: {detail})", res, it)
    return q


def cut_residual(robot: ParallelRobot, q: np.ndarray) -> float:
    """Norm of the full declared cut errors (all 3 or 6 rows of each) at q [m, rad].

    The reduced closures keep only independent rows; this checks the others too
    (except the rotation about the axis of a revolute cut, which is free).
    """
    red = robot.meta["reduction"]
    cuts = [Cut(*c) for c in red["cuts"]]
    errs, _ = cut_errors(robot.model, robot.model.createData(), cuts, q, jacobian=False)
    for c, e in zip(cuts, errs):
        axis = red.get("free_axes", {}).get(c.name)
        if axis is not None:  # a revolute cut turns freely about its axis
            e[3:] -= np.asarray(axis) * (np.asarray(axis) @ e[3:])
    return float(np.linalg.norm(np.concatenate(errs)))

