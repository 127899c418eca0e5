"""Quality figures of one inverse-dynamics result, mergeable over chunks of samples.

A run's samples may be computed in chunks on several workers, so the figures are
built from sufficient statistics (:class:`Stats`: peaks, sums of squares, counts)
that merge exactly: a run in one chunk and the same run in several give the same
figures up to the distribution QP's tolerance.

Figures (SI units, named with their unit in results.csv, except the actuators'
efforts, whose unit depends on the joint: ``effort_unit`` names it):

- ``effort_peak`` / ``effort_rms``: the largest, over actuated joints, of max |tau_i|
  and of the RMS of tau_i over samples (per joint in results.json), in
  ``effort_unit``: N*m when the actuators are revolute (torques), N when they are
  prismatic (forces), 'N*m or N' when they mix;
- ``passive_force_peak_N``: max over samples and passive joints of |F_j| (the
  reaction force a passive joint transmits); ``passive_force_rss_peak_N``: max over
  samples of sqrt(sum_j |F_j|^2), the square root of what min-force minimises at
  each sample (so min-force's is never above another set's on the same motion);
- ``power_peak_W``: max over samples of |sum_i tau_i alphadot_i| (the actuators' net
  power, which every distribution shares: it equals v^T b, the power of the tree's
  Newton-Euler terms, since K v = 0); ``power_abs_peak_W``: max of sum_i |tau_i
  alphadot_i| (what redundant actuators spend against each other shows here);
- ``loop_residual_max``: max |phi(q)| of the planned motion [m, or rad for
  rotation rows]; ``task_residual_max``: max |x(q) - x_plan| [m or rad] (task-space
  trajectories);
- ``min_singular_value_N``: smallest singular value of N over the motion (type II
  measure of the actuation set);
- with ``round_trip``: ``round_trip_acceleration`` and ``round_trip_loop_forces``, the
  relative disagreement when the torques are fed to Pinocchio's constrained forward
  dynamics sample by sample (:func:`parallel_dyn.studies.checks.round_trip`), an
  independent check of the inverse dynamics.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ...units import common_unit


@dataclass
class Stats:
    """Sufficient statistics of a result's figures over some samples.

    Attributes:
        actuated, passive: joint names; n: samples; tau_peak, tau_sq: per actuated
        joint max |tau| [N*m or N] and sum tau^2; force_peak: per passive joint max |F| [N];
        rss_peak [N]; power_peak, power_abs_peak [W]; loop_max, task_max [m or rad];
        sigma_min; det_signs: sign of det [K; J] at the first and last sample;
        effort_units: per actuated joint, 'N*m' (revolute) or 'N' (prismatic).
    """

    actuated: tuple
    passive: tuple
    n: int = 0
    tau_peak: np.ndarray = None
    tau_sq: np.ndarray = None
    force_peak: np.ndarray = None
    rss_peak: float = 0.0
    power_peak: float = 0.0
    power_abs_peak: float = 0.0
    loop_max: float = 0.0
    task_max: float = float("nan")
    sigma_min: float = float("inf")
    det_signs: tuple = field(default_factory=tuple)
    effort_units: tuple = ()

    def merge(self, other: "Stats") -> "Stats":
        """The statistics of both sample sets together."""
        return Stats(self.actuated, self.passive, self.n + other.n,
                     np.maximum(self.tau_peak, other.tau_peak), self.tau_sq + other.tau_sq,
                     np.maximum(self.force_peak, other.force_peak),
                     max(self.rss_peak, other.rss_peak), max(self.power_peak, other.power_peak),
                     max(self.power_abs_peak, other.power_abs_peak),
                     max(self.loop_max, other.loop_max), np.fmax(self.task_max, other.task_max),
                     min(self.sigma_min, other.sigma_min), self.det_signs + other.det_signs,
                     self.effort_units or other.effort_units)


def result_stats(robot, result, *, task_trajectory: bool) -> Stats:
    """Statistics of an :class:`~parallel_dyn.dynamics.pipeline.InverseDynamicsResult`."""
    tau = result.tau
    F = np.array([np.linalg.norm(result.joint_force(j), axis=1) for j in result.passive_joints])
    F = F.reshape(len(result.passive_joints), len(result.t))
    p = tau * result.dynamics.actuated_rates
    motion = result.motion
    fb = motion.frames
    if fb is None or fb.p is None:
        fb = robot.frame_sampler.sample_positions(robot.model, robot.data, motion.q)
    loop = float(np.abs(robot.loops.residual_batch(fb)).max(initial=0.0))
    task = float("nan")
    if task_trajectory:
        task = float(np.abs(robot.task.error_batch(fb, motion.x)).max(initial=0.0))
    det = np.sign(motion.det_A[[0, -1]]) if motion.det_A is not None else ()
    return Stats(tuple(result.actuated), tuple(result.passive_joints), len(result.t),
                 np.abs(tau).max(axis=0), np.sum(tau**2, axis=0),
                 F.max(axis=1) if F.size else np.zeros(0),
                 float(np.sqrt(np.sum(F**2, axis=0)).max(initial=0.0)),
                 float(np.abs(p.sum(axis=1)).max(initial=0.0)),
                 float(np.abs(p).sum(axis=1).max(initial=0.0)), loop, task,
                 float(result.dynamics.sigma_N.min()), tuple(float(s) for s in det),
                 tuple(robot.effort_units(result.actuated).values()))


def figures(stats: Stats) -> dict:
    """The row fields of the quality figures (see the module docstring)."""
    rms = np.sqrt(stats.tau_sq / max(stats.n, 1))
    return {
        "effort_peak": float(stats.tau_peak.max(initial=0.0)),
        "effort_rms": float(rms.max(initial=0.0)),
        "effort_unit": common_unit(stats.effort_units) if stats.effort_units else None,
        "passive_force_peak_N": float(stats.force_peak.max(initial=0.0)),
        "passive_force_rss_peak_N": stats.rss_peak,
        "power_peak_W": stats.power_peak,
        "power_abs_peak_W": stats.power_abs_peak,
        "loop_residual_max": stats.loop_max,
        "task_residual_max": None if np.isnan(stats.task_max) else float(stats.task_max),
        "min_singular_value_N": stats.sigma_min,
        "per_joint": {
            "effort_peak": dict(zip(stats.actuated, map(float, stats.tau_peak))),
            "effort_rms": dict(zip(stats.actuated, map(float, rms))),
            "effort_units": dict(zip(stats.actuated, stats.effort_units)),
            "passive_force_peak_N": dict(zip(stats.passive, map(float, stats.force_peak))),
        },
    }
