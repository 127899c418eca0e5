"""The time law of a time-optimal run between its grid points, and the torques on both
sides of each grid point.

On interval i the path acceleration is constant, ``sdd = u_i``, so the squared path
speed is linear in s, ``sd^2(s) = sd_i^2 + 2 u_i (s - s_i)``, and the time from s_i is
``2 (s - s_i) / (sd_i + sd(s))``: the law is known exactly at any s, and the motion
between grid points is the path followed with it. :func:`between` samples it on a
finer grid (``m`` samples per interval, the grid points among them).

The path acceleration jumps at the grid points, and so do the torques: at grid point
k the torques just before it are those of ``(u_{k-1}, sd_k^2)``, just after it those of
``(u_k, sd_k^2)``. The written trajectory gives the acceleration just after each sample
(the convention of docs/trajectories.md); :func:`open_loop_table` adds the torques just
before each grid point as a second row at the same time, the form of a torques file
with jumps that ``parallel-dyn simulate`` follows (docs/simulation.md).
"""
from __future__ import annotations

import numpy as np


def between(s: np.ndarray, sd: np.ndarray, sdd: np.ndarray, t: np.ndarray,
            s_fine: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The law at the path positions ``s_fine`` (shape (k,), within [s_0, s_{n-1}]).

    Args:
        s, sd, sdd, t: the law on the grid (shape (n,)): path position, speed [1/s],
            acceleration of each interval [1/s^2] (sdd[-1]: the value at the end), time [s].
    Returns:
        (t, sd, sdd, interval) at ``s_fine``: times [s], path speeds [1/s], path
        accelerations just after each sample [1/s^2] and the interval index of each.
    """
    n = len(s)
    i = np.clip(np.searchsorted(s, s_fine, side="right") - 1, 0, n - 2)
    ds = s_fine - s[i]
    at_end = s_fine >= s[-1]
    i_after = np.where(at_end, n - 1, i)
    x = np.maximum(sd[i] ** 2 + 2.0 * sdd[i] * ds, 0.0)
    sd_f = np.sqrt(x)
    den = sd[i] + sd_f
    with np.errstate(divide="ignore", invalid="ignore"):
        tau = np.where(ds > 0, 2.0 * ds / np.where(den > 0, den, 1.0), 0.0)
    t_f = np.where(at_end, t[-1], t[i] + tau)
    sd_f = np.where(at_end, sd[-1], sd_f)
    return t_f, sd_f, sdd[i_after], i


def open_loop_table(t: np.ndarray, tau: np.ndarray, grid_index: np.ndarray,
                    tau_before: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(times (r,), torques (r, n_act)) of the written samples with the torques just
    before each grid point after the first inserted as a row at the same time, before
    the sample's own (just after); the last sample is the one just before the end.

    Args:
        t: written sample times [s], shape (k,); tau: their torques (just after each),
            shape (k, n_act); grid_index: the grid points' rows in them, shape (n,);
        tau_before: the torques just before each grid point, shape (n, n_act) (row 0
            unused).
    """
    rows_t, rows = [], []
    left = dict(zip(grid_index[1:].tolist(), range(1, len(grid_index))))
    last = len(t) - 1
    for j in range(len(t)):
        if j in left:
            rows_t.append(t[j])
            rows.append(tau_before[left[j]])
        if j != last:
            rows_t.append(t[j])
            rows.append(tau[j])
    return np.array(rows_t), np.array(rows)
