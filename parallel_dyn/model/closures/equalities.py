"""How a closure is expressed in MuJoCo: descriptions the MJCF export writes.

A closure type answers :meth:`~parallel_dyn.model.closures.base.LoopClosure.mujoco_equalities`
with a list of these (plain data: nothing here imports MuJoCo). Offsets are in the
axes of the frame they are attached to, in metres; a site is placed at each.

=============  ============================================================================
description    MJCF written by :func:`parallel_dyn.simulation.mjcf_export.export_mjcf`
=============  ============================================================================
Connect        ``<connect site1 site2>``: the two points coincide (3 rows)
Weld           ``<weld site1 site2>``: the two frames coincide (6 rows)
Distance       a spatial tendon through the two points and a ``<tendon>`` equality that
               holds its length at ``length`` (1 row)
SlideWeld      an auxiliary body on body a at frame A with a ``slide`` joint along
               ``axis``, welded to frame B (6 rows, 1 extra degree of freedom; the
               auxiliary body carries half of body b's inertia, so that the welded pair
               has body b's; see docs/design.md)
=============  ============================================================================
"""
from __future__ import annotations

from dataclasses import dataclass

ZERO = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Connect:
    """The point ``offset_a`` of frame A and the point ``offset_b`` of frame B coincide."""

    offset_a: tuple[float, float, float] = ZERO
    offset_b: tuple[float, float, float] = ZERO


@dataclass(frozen=True)
class Weld:
    """Frames A and B coincide."""


@dataclass(frozen=True)
class Distance:
    """The points ``offset_a`` (frame A) and ``offset_b`` (frame B) stay ``length`` [m] apart."""

    offset_a: tuple[float, float, float]
    offset_b: tuple[float, float, float]
    length: float


@dataclass(frozen=True)
class SlideWeld:
    """Frame B is welded to a body that slides along ``axis`` (unit, frame A's axes) from
    frame A: B's origin on A's axis line, the two frames' orientations equal."""

    axis: tuple[float, float, float]
