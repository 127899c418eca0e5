"""Units: SI in code and files; the conversions that reports and figures quote.

Every quantity inside parallel_dyn is SI (m, rad, kg, s, N, N*m, W), as URDF is.
The only conversions are the ones at the edge, listed here and used by reports,
figures and command-line messages: millimetres and milliradians for small
tracking errors, and the paper's units (mm, g, s, so a torque is g*mm^2/s^2 =
micro-N*mm and a force is micro-N) for comparisons with the 3-RRR paper.
"""
from __future__ import annotations

#: 1 m = 1e3 mm; 1 rad = 1e3 mrad.
M_TO_MM = 1e3
RAD_TO_MRAD = 1e3
#: The paper's torque unit: 1 N*m = 1e9 micro-N*mm (g*mm^2/s^2).
NM_TO_UNMM = 1e9
#: The paper's force unit: 1 N = 1e6 micro-N (g*mm/s^2).
N_TO_UN = 1e6

#: Task coordinates that are rotations [rad]; every other one is a position [m].
ROTATION_COORDINATES = ("rx", "ry", "rz")


def is_rotation(coordinate: str) -> bool:
    """True for a rotation task coordinate [rad], False for a position [m]: ``rx, ry, rz``,
    also as a part of a several-frame task (``<frame>.rx``, the name after the last dot)."""
    return str(coordinate).rsplit(".", 1)[-1] in ROTATION_COORDINATES


def si_unit(coordinate: str) -> str:
    """'rad' for a rotation coordinate, 'm' for a position coordinate."""
    return "rad" if is_rotation(coordinate) else "m"


def milli_unit(coordinate: str) -> str:
    """'mrad' for a rotation coordinate, 'mm' for a position coordinate."""
    return "mrad" if is_rotation(coordinate) else "mm"


def to_milli(coordinates, values) -> dict:
    """Values [m or rad] x 1e3, grouped by unit: ``{'mm': {c: v}, 'mrad': {c: v}}``.

    Args:
        coordinates: task coordinate names, shape (k,); values: shape (k,) [m or rad].
    Returns:
        Only the units that occur.
    """
    out: dict = {"mm": {}, "mrad": {}}
    for c, v in zip(coordinates, values):
        out[milli_unit(c)][c] = float(v) * M_TO_MM
    return {k: v for k, v in out.items() if v}
