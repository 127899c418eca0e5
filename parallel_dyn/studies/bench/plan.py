"""A suite expanded into runs: robot x trajectory x samples x distribution x set x limits x workers.

Each :class:`RunSpec` has a stable ``run_id`` (a hash of what defines it, not of the
suite's name), so a rerun into the same folder skips what is done and two result
folders are compared run by run. Robots are loaded here once, in this process, to
know their actuation sets; a robot that does not load, or a combination that
cannot run, is a row at once (:func:`plan_rows`), never the end of the suite.
"""
from __future__ import annotations

import hashlib
import json
import warnings
from dataclasses import dataclass

from ...dynamics.describe import allowed_objectives
from ...trajectories.registry import builder
from ...trajectories.spec import TrajectorySpec
from .manifest import LimitSpec, ManifestError, Suite
from .robots import RobotSource
from ...errors import ParallelDynError, ResourceLimitError
from ...importers.catalog import entries
from ...resources import check_samples, robot_bytes_per_sample
from ...dynamics.pipeline import resolve_actuation


@dataclass(frozen=True)
class RunSpec:
    """One run of a suite.

    Attributes:
        suite: suite name; robot: how to load it; trajectory: canonical spec text;
        samples: requested samples (None: the trajectory's own, e.g. a file);
        distribution, actuation: objective and set name; limits; working_mode;
        engines: replays; baseline: time the naive QP; repeats; workers: chunks.
    """

    suite: str
    robot: RobotSource
    trajectory: str
    samples: int | None
    distribution: str
    actuation: str
    limits: LimitSpec
    working_mode: str | None = None
    engines: tuple = ()
    baseline: bool = False
    repeats: int = 1
    workers: int = 1
    round_trip: bool = False
    time_optimal: bool = False

    @property
    def identity(self) -> dict:
        """What defines the run (JSON-ready; the suite's name is not part of it;
        ``time_optimal`` only when on, so that earlier runs keep their ids)."""
        out = {"robot": self.robot.as_dict(), "trajectory": self.trajectory,
               "distribution": self.distribution, "actuation": self.actuation,
               "limits": self.limits.text, "working_mode": self.working_mode,
               "engines": list(self.engines), "baseline": self.baseline,
               "round_trip": self.round_trip, "repeats": self.repeats, "workers": self.workers}
        if self.time_optimal:
            out["time_optimal"] = True
        return out

    @property
    def run_id(self) -> str:
        return run_id(self.identity)


def run_id(identity: dict) -> str:
    """A 12-hex-digit hash of a run's identity."""
    text = json.dumps(identity, sort_keys=True, separators=(",", ":"))
    return hashlib.sha1(text.encode()).hexdigest()[:12]


def spec_texts(suite: Suite) -> list[tuple[str, int | None]]:
    """(canonical trajectory text, requested samples) of every trajectory x samples."""
    out = []
    for spec in suite.trajectories:
        b = builder(spec.builder)
        if "samples" in b.parameters and "samples" not in spec.params:
            for n in suite.samples:
                out.append((TrajectorySpec(spec.builder, {**spec.params, "samples": n}).text, n))
        else:
            n = spec.params.get("samples")
            out.append((spec.text, int(n) if isinstance(n, int) else None))
    return list(dict.fromkeys(out))


def base_row(suite: str, robot: RobotSource, **fields) -> dict:
    """A row's identity fields (the rest is filled by the run)."""
    row = {"suite": suite, "robot": robot.label, "robot_source": robot.kind}
    row.update(fields)
    return row


def _sources(suite: Suite) -> list[RobotSource]:
    if isinstance(suite.robots, list):
        return suite.robots
    return [RobotSource("catalog", e.name, e.name) for e in entries()]


def plan(suite: Suite) -> tuple[list[RunSpec], list[dict]]:
    """Expand a suite: (runs to execute, rows known at once).

    The rows known at once are: a robot that does not load (status 'unsupported'
    for a catalog robot, 'error' for a folder or generator), an actuation set the
    robot lacks ('error'), a run that cannot be chunked ('error'), and peak-fraction
    limits on a square set ('skipped': its unique torques exceed them by construction).
    """
    runs: list[RunSpec] = []
    rows: list[dict] = []
    too_large: list[str] = []
    texts = spec_texts(suite)
    for source in _sources(suite):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                robot = source.load()
        except ParallelDynError as exc:
            ident = {"robot": source.as_dict(), "stage": "load"}
            rows.append(base_row(suite.name, source, run_id=run_id(ident),
                                 status="unsupported" if source.kind == "catalog" else "error",
                                 error_stage="load", error_type=type(exc).__name__,
                                 error=str(exc)))
            continue
        if suite.robots == "redundant" and not any(len(v) > robot.dof
                                                   for v in robot.actuation_sets.values()):
            continue
        too_large += _memory_problems(robot, source, texts)
        for text, n in texts:
            for objective in suite.distributions:
                if suite.actuation == "allowed":
                    sets = [s for s in robot.actuation_sets
                            if objective in allowed_objectives(robot, s)]
                elif suite.actuation == "default":
                    sets = [resolve_actuation(robot, objective, None)]
                else:
                    sets = list(suite.actuation)
                for set_name in sets:
                    for limits in suite.limits:
                        for workers in suite.workers:
                            spec = RunSpec(suite.name, source, text, n, objective, set_name,
                                           limits, suite.working_mode, suite.engines,
                                           suite.baseline, suite.repeats, workers,
                                           suite.round_trip, suite.time_optimal)
                            problem = _problem(robot, spec)
                            if problem is None:
                                runs.append(spec)
                            else:
                                status, message = problem
                                rows.append(base_row(
                                    suite.name, source, run_id=spec.run_id, trajectory=text,
                                    samples=n, distribution=objective, actuation=set_name,
                                    limits=limits.text, workers=workers, status=status,
                                    error_stage="plan", error_type="", error=message))
    if too_large:
        raise ManifestError(suite.source or suite.name, too_large)
    return runs, rows


def _memory_problems(robot, source: RobotSource, texts) -> list[str]:
    """The memory estimate of each sample count on this robot (the pipeline's
    :func:`~parallel_dyn.resources.robot_bytes_per_sample`), as manifest problems."""
    out = []
    per_sample = robot_bytes_per_sample(robot)
    for text, n in texts:
        if n is None:
            continue
        try:
            check_samples(n, bytes_per_sample=per_sample,
                          what=f"robot '{source.label}' on {text}")
        except ResourceLimitError as exc:
            out.append(str(exc))
    return out


def _problem(robot, spec: RunSpec):
    if spec.actuation not in robot.actuation_sets:
        return "error", (f"robot '{robot.name}' has no actuation set '{spec.actuation}'; its "
                         f"sets: {', '.join(robot.actuation_sets)}")
    if spec.working_mode is not None and spec.working_mode not in robot.working_modes:
        return "error", (f"robot '{robot.name}' has no working mode '{spec.working_mode}'; its "
                         f"modes: {', '.join(robot.working_modes)}")
    if spec.workers > 1 and (spec.engines or spec.baseline or spec.round_trip or
                             spec.time_optimal or spec.limits.kind == "peak_fraction"):
        return "error", ("replays, the baseline, the round trip, the time-optimal law and "
                         "peak-fraction limits need the whole trajectory in one process: use "
                         "workers: 1")
    if spec.limits.kind == "peak_fraction" and len(robot.actuation(spec.actuation)) == robot.dof:
        return "skipped", ("peak-fraction limits on a square set: its unique torques exceed "
                           "limits below their peak by construction")
    return None
