"""``universal``: a universal (Cardan) joint at the cut, 4 rows.

The cut joint's first axis ``u`` is fixed in frame A (``axis_a``, frame A's axes), its
second axis ``w`` in frame B (``axis_b``, frame B's axes); the two are orthogonal
when assembled, as in a Cardan cross. Rows::

    phi = [p_a - p_b;  (R_a u) . (R_b w)]          [m, -]

The origins coincide (the cross's centre) and the axes stay orthogonal: frame B
may turn relative to frame A about ``u`` and about ``w`` and no other way (the
relative angular velocity lies in span(u_a, w_b)); the cut transmits a force and a
moment about ``u_a x w_b``. Typical use: a Gough-Stewart (UPS) leg cut at its
universal joint, a coupler bound to a rocker by a Cardan joint (tests/test_cut_joints.py).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .axes import PointAndAxesClosure
from .base import unit_vector


@dataclass
class UniversalClosure(PointAndAxesClosure):
    """Point + orthogonality of ``axis_a`` (frame A) and ``axis_b`` (frame B).

    Attributes:
        axis_a: u, unit, frame A's axes, shape (3,); axis_b: w, unit, frame B's axes.
    """

    axis_a: np.ndarray | None = None
    axis_b: np.ndarray | None = None

    type_name = "universal"
    ROWS = 4
    spec_keys = ("axis_a", "axis_b")

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.axis_a is None or self.axis_b is None:
            raise ValueError(f"universal closure '{self.name}' needs axis_a and axis_b")
        u, w = (np.asarray(a, float) / np.linalg.norm(a) for a in (self.axis_a, self.axis_b))
        self.axis_a, self.axis_b = u, w
        self._u, self._W = u, w[:, None]

    def compiled_form(self):
        """kUniversal (src/closures.hpp): B = u (frame A's axes), w (frame B's)."""
        return 4, None, 0, np.concatenate([self.axis_a, self.axis_b])

    @classmethod
    def parse_fields(cls, spec: dict, where: str, problems: list[str]) -> dict:
        fields = {}
        for key in cls.spec_keys:
            if key not in spec:
                problems.append(f"{where}: a universal closure needs '{key}' (a 3-vector in "
                                f"frame {key[-1].upper()}'s axes)")
                continue
            fields[key] = unit_vector(spec[key], where, key, problems)
        return fields
