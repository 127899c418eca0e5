"""Time laws shared by the trajectory builders: rest-to-rest blends and sample times.

Every builder moves along its figure with a phase ``s(u)``, ``u = t / T`` in [0, 1],
whose first and second derivatives vanish at both ends (the quintic
``s = 10u^3 - 15u^4 + 6u^5``), so a trajectory starts and ends at rest with zero
acceleration: a robot at rest in its working mode can follow it from the first
sample, and the motion can be repeated.
"""
from __future__ import annotations

import numpy as np

from ..errors import TrajectoryError


def quintic_blend(u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The rest-to-rest quintic and its derivatives with respect to u.

    Args:
        u: normalised time in [0, 1], any shape.
    Returns:
        (s, ds/du, d2s/du2), each of u's shape; s(0) = 0, s(1) = 1, and both
        derivatives vanish at u = 0 and u = 1.
    """
    u = np.asarray(u, float)
    s = u**3 * (10 - 15 * u + 6 * u**2)
    ds = 30 * u**2 * (1 - u) ** 2
    dds = 60 * u * (1 - u) * (1 - 2 * u)
    return s, ds, dds


def there_and_back(u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A blend that goes from 0 to 1 on [0, 1/2] and back to 0 on [1/2, 1].

    Each half is the quintic of :func:`quintic_blend` in ``2u`` (resp. ``2 - 2u``), so
    the blend is twice continuously differentiable (rest with zero acceleration at
    0, 1/2 and 1). Returns (b, db/du, d2b/du2), each of u's shape.
    """
    u = np.asarray(u, float)
    w = np.where(u <= 0.5, 2 * u, 2 - 2 * u)
    sign = np.where(u <= 0.5, 2.0, -2.0)
    s, ds, dds = quintic_blend(w)
    return s, ds * sign, dds * 4.0


def sample_times(samples: int, duration: float) -> np.ndarray:
    """``samples`` evenly spaced times on [0, duration] [s], shape (samples,).

    Raises:
        TrajectoryError: fewer than 2 samples, or a duration that is not a positive
        finite number of seconds.
    """
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 2:
        raise TrajectoryError(f"a trajectory needs at least 2 samples, got {samples!r}")
    if not (isinstance(duration, (int, float)) and np.isfinite(duration) and duration > 0):
        raise TrajectoryError(f"a trajectory duration must be a positive number of seconds, "
                              f"got {duration!r}")
    return np.linspace(0.0, float(duration), int(samples))
