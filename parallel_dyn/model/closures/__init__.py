"""Loop-closure constraints between two frames of the open tree: one module per type.

==============  ====  ===================================================================
type            rows  what is kept equal (module)
==============  ====  ===================================================================
planar_point    2     the in-plane components of the two origins (``planar_point``)
point           3     the two origins: a spherical joint (``point``)
universal       4     the origins, and frame A's ``axis_a`` orthogonal to frame B's
                      ``axis_b``: a Cardan joint (``universal``)
revolute        5     the origins, and frame A's z axis along frame B's z axis (``revolute``)
prismatic       5     the orientations, and B's origin on A's ``axis`` line: a slider
                      (``prismatic``)
frame           6     the two frames: a weld (``frame``)
subspace        r     chosen rows of a point or weld, in frame A's axes (``subspace``,
                      written by the importers' reduction)
==============  ====  ===================================================================

:mod:`.base` holds the conventions (signs, the wrench map) and the base class,
:mod:`.registry` the table robot.yaml reads, :mod:`.constraints` the stack of a
robot's closures, :mod:`.equalities` how MuJoCo expresses them. This package may
import the model's frames and the errors, nothing above the model.
"""
from __future__ import annotations

from .base import ClosureFrames, LoopClosure
from .constraints import LoopConstraints
from .frame import FrameClosure
from .planar_point import PlanarPointClosure, plane_basis
from .point import PointClosure
from .prismatic import PrismaticClosure
from .registry import CLOSURE_TYPES, closure_type, make_closure
from .revolute import RevoluteClosure
from .subspace import SubspaceClosure, SubspaceConstraints
from .universal import UniversalClosure

__all__ = ["CLOSURE_TYPES", "ClosureFrames", "FrameClosure", "LoopClosure", "LoopConstraints",
           "PlanarPointClosure", "PointClosure", "PrismaticClosure", "RevoluteClosure",
           "SubspaceClosure", "SubspaceConstraints", "UniversalClosure", "closure_type",
           "make_closure", "plane_basis"]
