"""``subspace``: the independent rows of a point or weld closure, in frame A's axes.

The importers (:mod:`parallel_dyn.importers.gepetto` and those that share its
reduction) declare every cut as a full point or weld and keep only the rows the
mechanism can violate: ``phi = E^T e`` with ``e = R_a^T (p_b - p_a)`` (``parent_kind``
'point', E shape (3, r)) or ``e = [R_a^T (p_b - p_a); log3(R_a^T R_b)]`` ('frame', E
shape (6, r)); E has orthonormal columns fixed in frame A's axes.

A robot.yaml may declare one too: ``{type: subspace, of: point | frame, basis: [[...],
...]}``, ``basis`` listing the r columns of E (3 or 6 numbers each, orthonormal).

In MuJoCo (:meth:`SubspaceClosure.mujoco_equalities`) the closure is the full point
(``connect``) or weld it keeps rows of, where the dropped rows hold identically (the
reduction drops only rows the tree cannot change; :meth:`substitute_problems` checks
them at the export's configuration); a weld whose rotation about ``free_axis`` was
dropped because a revolute joint turns there (a Gepetto revolute cut) is two
``connect``s on that axis: the revolute joint.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..frames import FrameBatch, log3_batch
from .base import LoopClosure, unit_vector
from .constraints import LoopConstraints
from .equalities import Connect, Weld
from ...tolerances import STRUCTURAL_TOL

#: Largest deviation of E^T E from the identity accepted in a robot.yaml basis [-].
ORTHONORMAL_TOL = 1e-9
#: Largest value and Jacobian row [m, rad, -] of a dropped row for the full point or weld
#: to stand in for the closure in MuJoCo (the rows hold identically where the tree keeps them).
DROPPED_ROW_TOL = 1e-9


@dataclass
class SubspaceClosure(LoopClosure):
    """The rows ``E^T e`` of a point or weld closure (see the module docstring).

    Exactness: phi and K are exact at every configuration; the drift gamma is
    exact on the constraint manifold for admissible velocities (K v = 0), where
    it is used (like the 'frame' closure). The loop applies the wrench
    ``W lam`` on body a at frame A's origin, ``W = -[R_a E_lin; R_a E_rot]``.

    Attributes:
        basis: E (see above); parent_kind: 'point' or 'frame';
        free_axis: for 'frame', the unit axis (frame A's axes) of a revolute joint at the
            cut whose rotation the rows leave free (a Gepetto revolute cut), or None.
    """

    basis: np.ndarray | None = None
    parent_kind: str = "frame"
    free_axis: np.ndarray | None = None

    type_name = "subspace"
    spec_keys = ("of", "basis", "free_axis")
    needs_rotations = True

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.parent_kind not in ("point", "frame"):
            raise ValueError(f"parent_kind must be 'point' or 'frame', got {self.parent_kind!r}")
        dim = 3 if self.parent_kind == "point" else 6
        E = np.asarray(self.basis, float)
        if E.ndim != 2 or E.shape[0] != dim or E.shape[1] < 1:
            raise ValueError(f"basis must have shape ({dim}, r >= 1), got {E.shape}")
        self.basis = E
        self.rows = E.shape[1]

    def compiled_form(self):
        """kSubspacePoint / kSubspaceFrame (src/closures.hpp): r rows, B = E (3 or 6, r)
        row-major."""
        return (6 if self.parent_kind == "point" else 7), None, self.rows, self.basis.ravel()

    # -- MuJoCo -------------------------------------------------------------------------
    def _dropped(self) -> np.ndarray:
        """Orthonormal directions of e the rows neither keep nor leave free, (dim, k)."""
        keep = self.basis
        if self.free_axis is not None:
            u = np.zeros((6, 1))
            u[3:, 0] = np.asarray(self.free_axis, float) / np.linalg.norm(self.free_axis)
            keep = np.hstack([keep, u])
        U, s, _ = np.linalg.svd(keep, full_matrices=True)
        return U[:, int(np.sum(s > 1e-12)):]

    def substitute_problems(self, model: pin.Model, data: pin.Data) -> list[str]:
        """The full point or weld stands in only where the dropped rows hold: zero value
        and zero Jacobian row at the configuration in ``data``."""
        D = self._dropped()
        if D.shape[1] == 0:
            return []
        fb = self.sampler.from_data(model, data, jacobians=True)
        val = self.error_batch(fb)[0] @ D
        row = D.T @ self.error_jacobian_batch(fb)[0]
        if np.abs(val).max() > DROPPED_ROW_TOL or np.abs(row).max() > DROPPED_ROW_TOL:
            return [f"subspace closure '{self.name}': the rows it drops of its "
                    f"{'point' if self.parent_kind == 'point' else 'weld'} do not hold (value "
                    f"{np.abs(val).max():.3e}, Jacobian row {np.abs(row).max():.3e}), so MuJoCo's "
                    "full constraint would over-constrain the tree"]
        return []

    def geometry_problems(self, model: pin.Model, data: pin.Data, where: str) -> list[str]:
        """The rows the basis leaves out (neither kept nor a free axis) must be rows the tree
        cannot change: their Jacobian below STRUCTURAL_TOL of the full error Jacobian's norm
        (the reduction's own criterion), else the closure drops a real constraint."""
        D = self._dropped()
        if D.shape[1] == 0:
            return []
        J = self.error_jacobian_batch(self.sampler.from_data(model, data, jacobians=True))[0]
        scale = max(float(np.linalg.norm(J, 2)), 1e-300)
        worst = float(np.linalg.norm(D.T @ J, 2))
        if worst <= STRUCTURAL_TOL * scale:
            return []
        return [f"loop '{self.name}' (subspace): the tree moves the rows its basis leaves out "
                f"at {where} (their Jacobian is {worst / scale:.3g} of the whole, "
                f"STRUCTURAL_TOL = {STRUCTURAL_TOL:g}): the basis drops a real constraint; "
                "add those directions to the basis"]

    def mujoco_equalities(self, *, lever: float) -> list:
        """``connect`` for a point (or a frame whose kept rows have no rotation part),
        ``weld`` for a frame, and for a frame with a free axis u two ``connect``s: the
        origins, and the points ``lever * u`` of both frames (u has the same components
        in both, the relative rotation being about u)."""
        if self.parent_kind == "point" or not np.any(np.abs(self.basis[3:]) > 1e-12):
            return [Connect()]  # (a weld whose rotation rows all hold identically: a point)
        if self.free_axis is None:
            return [Weld()]
        u = np.asarray(self.free_axis, float)
        u = tuple(float(c) * lever for c in u / np.linalg.norm(u))
        return [Connect(), Connect(u, u)]

    @classmethod
    def parse_fields(cls, spec: dict, where: str, problems: list[str]) -> dict:
        of = spec.get("of")
        if of not in ("point", "frame"):
            problems.append(f"{where}: a subspace closure needs 'of: point' or 'of: frame', "
                            f"got {of!r}")
            return {}
        dim = 3 if of == "point" else 6
        try:
            E = np.asarray(spec.get("basis"), dtype=float).T
        except (TypeError, ValueError):
            E = None
        if E is None or E.ndim != 2 or E.shape[0] != dim or not 1 <= E.shape[1] <= dim \
                or not np.all(np.isfinite(E)):
            problems.append(f"{where}: 'basis' must list 1 to {dim} directions of {dim} numbers "
                            f"each, got {spec.get('basis')!r}")
            return {}
        if np.abs(E.T @ E - np.eye(E.shape[1])).max() > ORTHONORMAL_TOL:
            problems.append(f"{where}: the 'basis' directions must be orthonormal")
            return {}
        fields = {"basis": E, "parent_kind": of}
        if spec.get("free_axis") is not None:
            axis = unit_vector(spec["free_axis"], where, "free_axis", problems)
            if of != "frame":
                problems.append(f"{where}: 'free_axis' (a revolute joint's axis at the cut, "
                                "frame A's axes) needs 'of: frame'")
            elif axis is not None:
                fields["free_axis"] = axis
        return fields

    def to_spec(self) -> dict:
        """The robot.yaml entry: ``of``, ``basis`` (the columns of E) and ``free_axis``."""
        out = {"name": self.name, "type": self.kind, "frame_a": self.frame_a,
               "frame_b": self.frame_b, "of": self.parent_kind,
               "basis": np.asarray(self.basis, float).T.tolist()}
        if self.free_axis is not None:
            out["free_axis"] = np.asarray(self.free_axis, float).tolist()
        return out

    def _parts(self, fb: FrameBatch):
        pa, pb = fb.col("p", self.frame_a_id), fb.col("p", self.frame_b_id)
        Ra, Rb = fb.col("R", self.frame_a_id), fb.col("R", self.frame_b_id)
        return pa, pb, Ra, Rb

    def error_batch(self, fb: FrameBatch) -> np.ndarray:
        """The full cut error e, shape (n, 3) or (n, 6) [m, rad]."""
        pa, pb, Ra, Rb = self._parts(fb)
        lin = np.einsum("nji,nj->ni", Ra, pb - pa)
        if self.parent_kind == "point":
            return lin
        return np.concatenate([lin, log3_batch(np.swapaxes(Ra, 1, 2) @ Rb)], axis=1)

    def residual_batch(self, fb: FrameBatch) -> np.ndarray:
        """phi, shape (n, rows)."""
        return self.error_batch(fb) @ self.basis

    def error_jacobian_batch(self, fb: FrameBatch) -> np.ndarray:
        """de/dq (exact), shape (n, 3 or 6, nv)."""
        pa, pb, Ra, Rb = self._parts(fb)
        Ja, Jb = fb.col("J", self.frame_a_id), fb.col("J", self.frame_b_id)
        d = pb - pa
        # d/dt R_a^T d = R_a^T (d_dot + d x w_a)
        lin = Jb[:, :3] - Ja[:, :3] + np.cross(d[:, :, None], Ja[:, 3:], axis=1)
        lin = np.einsum("nji,njx->nix", Ra, lin)
        if self.parent_kind == "point":
            return lin
        Rrel = np.swapaxes(Ra, 1, 2) @ Rb
        Jl = np.array([pin.Jlog3(R) for R in Rrel]).reshape(len(Rrel), 3, 3)
        rot = Jl @ np.swapaxes(Rb, 1, 2) @ (Jb[:, 3:] - Ja[:, 3:])
        return np.concatenate([lin, rot], axis=1)

    def jacobian_batch(self, fb: FrameBatch) -> np.ndarray:
        """K, shape (n, rows, nv)."""
        return np.einsum("ir,nix->nrx", self.basis, self.error_jacobian_batch(fb))

    def drift_batch(self, fb: FrameBatch) -> np.ndarray:
        """gamma, shape (n, rows): on the manifold (d = 0, R_a = R_b, K v = 0)."""
        pa, pb, Ra, Rb = self._parts(fb)
        dacc = fb.col("acc", self.frame_b_id) - fb.col("acc", self.frame_a_id)
        lin = np.einsum("nji,nj->ni", Ra, dacc[:, :3])
        if self.parent_kind == "point":
            return lin @ self.basis
        rot = np.einsum("nji,nj->ni", Rb, dacc[:, 3:])
        return np.concatenate([lin, rot], axis=1) @ self.basis

    def wrench_map_batch(self, fb: FrameBatch) -> np.ndarray:
        """W, shape (n, 6, rows): lam -> (force, torque about frame A's origin) on body a."""
        Ra = fb.col("R", self.frame_a_id)
        n, r = Ra.shape[0], self.rows
        W = np.zeros((n, 6, r))
        W[:, :3] = -Ra @ self.basis[:3]
        if self.parent_kind == "frame":
            W[:, 3:] = -Ra @ self.basis[3:]
        return W


class SubspaceConstraints(LoopConstraints):
    """LoopConstraints of an imported robot: frame rotations always read.

    Args:
        extra_frames: frame ids the robot's batches must also read (those of a
            :class:`~parallel_dyn.model.tasks.MultiFrameTask` beyond its first frame).
    """

    def __init__(self, closures: list[LoopClosure], extra_frames=()):
        super().__init__(closures, extra_frames)
        self.rotational = True
