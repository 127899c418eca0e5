"""The closure types robot.yaml may name: one line per type.

To add a type: write its module (a :class:`~parallel_dyn.model.closures.base.LoopClosure`
subclass) and add its line below; robot.yaml parsing, the simulators and the MJCF
export then know it through its methods and capabilities.
"""
from __future__ import annotations

from ...errors import UnknownNameError
from .base import LoopClosure
from .frame import FrameClosure
from .planar_point import PlanarPointClosure
from .point import PointClosure
from .prismatic import PrismaticClosure
from .revolute import RevoluteClosure
from .subspace import SubspaceClosure
from .universal import UniversalClosure

CLOSURE_TYPES: dict[str, type[LoopClosure]] = {
    "planar_point": PlanarPointClosure,
    "point": PointClosure,
    "revolute": RevoluteClosure,
    "frame": FrameClosure,
    "universal": UniversalClosure,
    "prismatic": PrismaticClosure,
    "subspace": SubspaceClosure,
}


def closure_type(kind) -> type[LoopClosure]:
    """The class of a closure type name.

    Raises:
        UnknownNameError: the name is not registered (the valid ones are listed).
    """
    try:
        return CLOSURE_TYPES[kind]
    except (KeyError, TypeError):
        raise UnknownNameError("closure type", str(kind), CLOSURE_TYPES) from None


def make_closure(kind: str, model, *, name: str, frame_a: str, frame_b: str,
                 **fields) -> LoopClosure:
    """A closure of a registered type between two frames of ``model``, by name.

    Args:
        kind: the type's name; model: the Pinocchio tree model; name: loop name;
        frame_a, frame_b: frame names; fields: the type's own fields (e.g. ``normal``).
    """
    fa, fb = model.getFrameId(frame_a), model.getFrameId(frame_b)
    cls = closure_type(kind)
    return cls(name, kind, frame_a, frame_b, fa, fb, model.frames[fa].parentJoint,
               model.frames[fb].parentJoint, **fields)
