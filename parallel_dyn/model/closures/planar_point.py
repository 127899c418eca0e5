"""``planar_point``: the in-plane components of the two origins coincide, 2 rows.

For planar mechanisms, where a 3-D point closure would have a zero row (the
constraint Jacobian would be rank deficient: Pinocchio's CONTACT_3D keeps all three rows).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .base import LoopClosure, unit_vector
from .equalities import Connect

from ...tolerances import PLANARITY_TOL

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def plane_basis(normal) -> np.ndarray:
    """Orthonormal in-plane basis E, shape (3, 2), of the plane with this normal."""
    n = np.asarray(normal, dtype=float)
    n = n / np.linalg.norm(n)
    seed = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = seed - n * (seed @ n)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)
    return np.column_stack([e1, e2])


@dataclass
class PlanarPointClosure(LoopClosure):
    """Rows ``phi = E^T (p_a - p_b)`` [m], E the in-plane basis of :func:`plane_basis`.

    Attributes:
        normal: the plane's normal, world axes, shape (3,) (robot.yaml ``normal``,
        default [0, 0, 1]).
    """

    normal: np.ndarray | None = None

    type_name = "planar_point"
    ROWS = 2
    spec_keys = ("normal",)
    as_point = True
    linear_residual = True

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.normal is None:
            raise ValueError(f"planar_point closure '{self.name}' needs a normal")
        self.normal = np.asarray(self.normal, float)
        E = plane_basis(self.normal)
        self._S = np.hstack([E.T, np.zeros((2, 3))])

    @classmethod
    def parse_fields(cls, spec: dict, where: str, problems: list[str]) -> dict:
        normal = unit_vector(spec.get("normal", [0, 0, 1]), where, "normal", problems)
        # kept as written (the basis normalises it), so the closure equals the file's
        return {"normal": None if normal is None else np.asarray(spec.get("normal", [0, 0, 1]),
                                                                  dtype=float)}

    @property
    def selector(self) -> np.ndarray:
        return self._S

    def compiled_form(self):
        """kPlanarPoint (src/closures.hpp) with E (3, 2), the in-plane basis."""
        return 0, self._S[:, :3].T, 0, None

    def _out_of_plane(self, model: pin.Model, data: pin.Data):
        """At the configuration in ``data`` (frames placed): the unit normal n, shape (3,);
        the out-of-plane offset n.(p_a - p_b) [m]; the out-of-plane Jacobian row
        n^T (J_a - J_b) (translation rows, LOCAL_WORLD_ALIGNED), shape (nv,) [m/rad or 1]."""
        n = self.normal / np.linalg.norm(self.normal)
        off = n @ (data.oMf[self.frame_a_id].translation - data.oMf[self.frame_b_id].translation)
        row = n @ (pin.getFrameJacobian(model, data, self.frame_a_id, LWA)[:3]
                   - pin.getFrameJacobian(model, data, self.frame_b_id, LWA)[:3])
        return n, off, row

    def substitute_problems(self, model: pin.Model, data: pin.Data) -> list[str]:
        """A 3-D point stands in only when the tree keeps the two frames in one plane:
        zero out-of-plane offset and zero out-of-plane Jacobian row."""
        _, off, row = self._out_of_plane(model, data)
        if abs(off) > PLANARITY_TOL or np.abs(row).max() > PLANARITY_TOL:
            return [f"planar_point closure '{self.name}': the tree does not keep its two frames "
                    f"in one plane (out-of-plane offset {off:.3e} m, Jacobian row norm "
                    f"{np.linalg.norm(row):.3e}), so a 3D point constraint would "
                    "over-constrain it"]
        return []

    def geometry_problems(self, model: pin.Model, data: pin.Data, where: str) -> list[str]:
        """The closure's plane must hold the tree's motion of its two frames: zero
        out-of-plane offset and Jacobian row (:data:`~parallel_dyn.tolerances.PLANARITY_TOL`),
        else the dropped out-of-plane row is a real constraint left out."""
        n, off, row = self._out_of_plane(model, data)
        if abs(off) > PLANARITY_TOL or np.linalg.norm(row) > PLANARITY_TOL:
            return [f"loop '{self.name}' (planar_point): the tree does not keep its frames in "
                    f"the plane of normal {np.round(n, 6).tolist()} at {where} (out-of-plane "
                    f"offset {abs(off):.3g} m, out-of-plane Jacobian row {np.linalg.norm(row):.3g} "
                    f"m/rad; PLANARITY_TOL = {PLANARITY_TOL:g}): the mechanism is not planar in "
                    "that plane; give its normal, or a point or spatial closure"]
        return []

    def mujoco_equalities(self, *, lever: float) -> list:
        """A ``connect``: its out-of-plane row is identically zero where
        :meth:`substitute_problems` finds nothing, and MuJoCo's regularised solver
        tolerates a zero row (MuJoCo has no 2-row point constraint)."""
        return [Connect()]
