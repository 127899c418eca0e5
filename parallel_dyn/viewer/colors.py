"""The viewer's colours: chain palette, arrows, base, background, and their names.

Colours are RGB triples in [0, 1]. This module imports nothing heavy: the CLI and the
tests read it without loading Pinocchio or Meshcat.
"""
from __future__ import annotations

from collections.abc import Sequence

#: One colour per chain (cycled when a robot has more chains).
CHAIN_PALETTE = ((0.85, 0.25, 0.2), (0.2, 0.55, 0.85), (0.25, 0.7, 0.3), (0.8, 0.6, 0.1),
                 (0.55, 0.3, 0.75), (0.1, 0.65, 0.65))
#: Straight arrows of the reaction forces at passive joints.
FORCE_RGB = (0.85, 0.1, 0.7)
#: Curved (and straight prismatic) arrows of the actuator efforts.
TORQUE_RGB = (0.12, 0.12, 0.12)
#: Fixed pivots and the base outline.
BASE_RGB = (0.55, 0.55, 0.55)
#: Joints above the tree's first fork (a leg's hip).
TRUNK_RGB = (0.42, 0.45, 0.55)
#: The end-effector sphere.
END_EFFECTOR_RGB = (0.25, 0.25, 0.25)
#: Actuated revolute joints.
ACTUATED_JOINT_RGB = (0.15, 0.15, 0.15)
#: Background gradient (top, bottom): neutral, so that no chain colour is lost in it.
BACKGROUND_RGB = ((0.98, 0.98, 0.98), (0.80, 0.81, 0.83))


def tint(rgb: Sequence[float], white: float = 0.55) -> tuple:
    """The colour mixed with a fraction ``white`` of white (passive joints)."""
    return tuple(white + (1.0 - white) * float(c) for c in rgb[:3])


def rgb_int(rgb: Sequence[float]) -> int:
    """The colour as the 0xRRGGBB integer three.js materials take."""
    r, g, b = (int(round(255 * float(c))) for c in rgb[:3])
    return (r << 16) + (g << 8) + b


def color_name(rgb: Sequence[float]) -> str:
    """A word for the colours of this module ('red', 'magenta', ...), else 'rgb(r, g, b)'."""
    names = {CHAIN_PALETTE[0]: "red", CHAIN_PALETTE[1]: "blue", CHAIN_PALETTE[2]: "green",
             CHAIN_PALETTE[3]: "amber", CHAIN_PALETTE[4]: "purple", CHAIN_PALETTE[5]: "teal",
             FORCE_RGB: "magenta", TORQUE_RGB: "black", END_EFFECTOR_RGB: "dark grey"}
    key = tuple(round(float(c), 2) for c in rgb[:3])
    for k, v in names.items():
        if tuple(round(c, 2) for c in k) == key:
            return v
    return "rgb(" + ", ".join(f"{c:.2f}" for c in rgb[:3]) + ")"
