"""The options of a view: geometry styles, playback defaults, and their validation.

Pure Python (no NumPy, Pinocchio or Meshcat): the CLI reads them for its ``--help``
without loading the viewer.
"""
from __future__ import annotations

import math

from ..errors import ViewerError

#: Geometry styles: "auto" (description meshes if any, else primitives),
#: "primitives" (always drawn from the kinematics), "description" (the URDF's own visuals).
GEOMETRY_STYLES = ("auto", "primitives", "description")
#: Default playback speed of animations (motion seconds per playback second).
DEFAULT_SPEED = 0.1
#: Default maximum number of animation key frames.
DEFAULT_MAX_FRAMES = 200
#: Key frames per playback second of the recorded animations.
FRAME_RATE = 30.0


def check_playback(speed: float, max_frames: int) -> None:
    """Refuse a playback speed that is not a finite positive number, or fewer than 2 frames.

    Raises:
        ViewerError: naming the bad value.
    """
    if not (isinstance(speed, (int, float)) and math.isfinite(speed) and speed > 0):
        raise ViewerError(f"playback speed must be a positive number, got {speed!r}")
    if int(max_frames) < 2:
        raise ViewerError(f"max_frames must be at least 2, got {max_frames!r}")
