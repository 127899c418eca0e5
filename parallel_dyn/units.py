"""Units: SI in code and files; the conversions that reports and figures quote.

Every quantity inside parallel_dyn is SI (m, rad, kg, s, N, N*m, W), as URDF is.
The only conversions are the ones at the edge, listed here and used by reports,
figures and command-line messages: millimetres and milliradians for small
tracking errors, and the paper's units (mm, g, s, so a torque is g*mm^2/s^2 =
micro-N*mm and a force is micro-N) for comparisons with the 3-RRR paper.
"""
from __future__ import annotations

from .errors import InvalidArgumentError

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


# -- actuator efforts: a torque [N*m] on a revolute joint, a force [N] on a prismatic one --
#: Pinocchio joint models (``JointModel.shortname()``) with one rotation coordinate:
#: their generalised force is a torque [N*m] (helical joints: the torque about the axis).
REVOLUTE_JOINT_MODELS = frozenset({
    "JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned",
    "JointModelRUBX", "JointModelRUBY", "JointModelRUBZ", "JointModelRevoluteUnboundedUnaligned",
    "JointModelHX", "JointModelHY", "JointModelHZ", "JointModelHelicalUnaligned"})
#: Pinocchio joint models with one translation coordinate: their generalised force is a
#: force [N].
PRISMATIC_JOINT_MODELS = frozenset({
    "JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned"})

#: The effort unit of each one-dof joint kind, as written in files and tables.
EFFORT_UNITS = {"revolute": "N*m", "prismatic": "N"}
#: What an effort is called, per unit.
EFFORT_QUANTITIES = {"N*m": "torque", "N": "force"}
#: The paper's unit of an effort (mm, g, s) and the factor from SI, per SI unit.
PAPER_EFFORT_UNITS = {"N*m": (NM_TO_UNMM, "uN*mm"), "N": (N_TO_UN, "uN")}
#: A unit as figures print it.
_PRETTY = {"N*m": "N·m", "uN*mm": "µN·mm", "uN": "µN"}


def joint_kind(joint_model_name: str) -> str | None:
    """'revolute' or 'prismatic' for a one-dof Pinocchio joint model (its ``shortname()``),
    None for any other (spherical, planar, free flyer, composite, mimic, ...)."""
    if joint_model_name in REVOLUTE_JOINT_MODELS:
        return "revolute"
    if joint_model_name in PRISMATIC_JOINT_MODELS:
        return "prismatic"
    return None


def effort_unit(joint_model_name: str) -> str:
    """The unit of the effort (generalised force) of a one-dof joint: 'N*m' for a
    revolute (or helical) joint, 'N' for a prismatic one.

    Raises:
        InvalidArgumentError: for a joint model with no single effort unit.
    """
    kind = joint_kind(joint_model_name)
    if kind is None:
        raise InvalidArgumentError(
            f"a {joint_model_name} joint has no single effort unit: an actuated joint must be "
            "revolute (torque [N*m]) or prismatic (force [N])")
    return EFFORT_UNITS[kind]


def effort_quantity(units) -> str:
    """'torque' when every unit is N*m, 'force' when every one is N, else 'effort'.

    Args:
        units: effort units, shape (n_act,) ('N*m' or 'N').
    """
    names = {EFFORT_QUANTITIES[u] for u in units}
    return names.pop() if len(names) == 1 else "effort"


def common_unit(units) -> str:
    """The one unit of a set of efforts ('N*m' or 'N'), or 'N*m or N' when they mix."""
    found = list(dict.fromkeys(units))
    return found[0] if len(found) == 1 else " or ".join(sorted(found, reverse=True))


def paper_effort_unit(unit: str) -> tuple[float, str]:
    """(factor from SI, the paper's unit) of an effort in 'N*m' or 'N'."""
    return PAPER_EFFORT_UNITS[unit]


def pretty(unit: str) -> str:
    """A unit as a figure label shows it: 'N·m', 'µN·mm', 'µN' (others unchanged; each
    part of 'N*m or N' too)."""
    return " or ".join(_PRETTY.get(u, u) for u in unit.split(" or "))
