"""What the MJCF export writes besides the mechanism, so that the file loads back as the
same robot: working modes, limits, actuation sets, task, and the options' ranges.

MuJoCo's own elements where it has one:

- every working mode a ``<keyframe><key name=MODE qpos=.../>``: the assembled
  configuration in MuJoCo's coordinates (hinge angles, slides, ball and free joints'
  (w, x, y, z) quaternions, the auxiliary joints of :mod:`.mjcf_closures` at their
  values), so the importer starts on the same assembly branch;
- the actuator limits of :attr:`ParallelRobot.limits` as the joints'
  ``actuatorfrcrange`` (every actuated joint of every set, whether it has a motor in
  this file or not) and the motors' ``forcerange``;

and the rest in ``<custom><text name="parallel_dyn:robot" data=JSON/>`` (MuJoCo keeps it
as user data and ignores it): the closures as robot.yaml ``loops`` entries (their
frames are named after the sites that carry them, ``frames``), the actuation sets in
order, the passive joints, the end effector (frame, coordinates, reference
orientation; one entry per frame of a several-frame task), per working mode its task
point, branch requirement and declared guess, the closed-form inverse kinematics, name,
description, source and license. :mod:`parallel_dyn.importers.mjcf_description` reads
it back.
"""
from __future__ import annotations

import json
import math
from xml.sax.saxutils import quoteattr

import numpy as np
import pinocchio as pin

from ..errors import ExportError
from ..importers.mjcf_description import DESCRIPTION_NAME, DESCRIPTION_VERSION
from ..model.robot import ParallelRobot
from .mjcf_closures import fmt_numbers
from ..model.frames import FrameSampler

#: MuJoCo step accepted by the export [s]: below, the replay of a one-second motion
#: takes more than 1e6 steps per second of motion; above, MuJoCo's stiff loops (solref
#: time constant 2 steps) no longer hold a mechanism of these sizes.
TIMESTEP_RANGE = (1e-6, 1e-2)
#: MuJoCo's integrators.
INTEGRATORS = ("Euler", "RK4", "implicit", "implicitfast")


def option_problems(*, timestep: float = 5e-4, integrator: str = "RK4",
                    solref=None, solimp=None) -> list[str]:
    """Every problem of the export's options, each with its valid range (empty when valid).

    Args:
        timestep: MuJoCo step [s], within :data:`TIMESTEP_RANGE`; integrator: one of
        :data:`INTEGRATORS`; solref: (timeconst [s] >= 2 steps, dampratio > 0) or None;
        solimp: (d0, dwidth in (0, 1), width [m] > 0, midpoint in (0, 1), power >= 1).
    """
    out = []
    lo, hi = TIMESTEP_RANGE

    def number(x) -> float | None:
        try:
            v = float(x)
        except (TypeError, ValueError, OverflowError):
            return None
        return v if math.isfinite(v) else None

    dt = number(timestep)
    if dt is None or not lo <= dt <= hi:
        out.append(f"timestep {timestep!r} s is outside the valid range [{lo:g}, {hi:g}] s")
        dt = None
    if integrator not in INTEGRATORS:
        out.append(f"integrator {integrator!r}: valid integrators are {', '.join(INTEGRATORS)}")
    if solref is not None:
        vals = [number(x) for x in np.ravel(np.asarray(solref, dtype=object))]
        if len(vals) != 2 or None in vals or vals[1] <= 0 or vals[0] <= 0 or \
                (dt is not None and vals[0] < 2 * dt * (1 - 1e-12)):
            out.append(f"solref {solref!r}: give (time constant [s], at least 2 time steps"
                       f"{'' if dt is None else f' = {2 * dt:g} s'}; damping ratio > 0)")
    if solimp is not None:
        vals = [number(x) for x in np.ravel(np.asarray(solimp, dtype=object))]
        if len(vals) != 5 or None in vals or not (0 < vals[0] < 1 and 0 < vals[1] < 1
                                                  and vals[2] > 0 and 0 < vals[3] < 1
                                                  and vals[4] >= 1):
            out.append(f"solimp {solimp!r}: give (d0, dwidth in (0, 1), width > 0 [m], "
                       "midpoint in (0, 1), power >= 1)")
    return out


def check_options(robot_name: str, **options) -> None:
    """Raise :class:`ExportError` listing every problem of :func:`option_problems`."""
    problems = option_problems(**options)
    if problems:
        raise ExportError(robot_name, problems)


def qpos_of(robot: ParallelRobot, q: np.ndarray, layout: list[tuple[str, object]]) -> np.ndarray:
    """MuJoCo's qpos of a Pinocchio configuration q (nq,), joint by joint in ``layout``
    (the order the export wrote them: ('joint', Pinocchio joint id) or ('aux', closure))."""
    model = robot.model
    out: list[float] = []
    fb = None
    for kind, item in layout:
        if kind == "aux":
            if fb is None:
                ids = [f for k, c in layout if k == "aux" for f in (c.frame_a_id, c.frame_b_id)]
                sampler = FrameSampler(ids, rotations=True, angular_velocity=True,
                                       linear_velocity=True)
                fb = sampler.sample_positions(model, model.createData(), np.asarray(q)[None])
            out += [float(v) for v in item.mujoco_auxiliary(fb)[0][0]]
            continue
        jm = model.joints[item]
        qj = np.asarray(q[jm.idx_q: jm.idx_q + jm.nq], float)
        name = jm.shortname()
        if name == "JointModelFreeFlyer":
            M = model.jointPlacements[item] * pin.XYZQUATToSE3(qj)
            c = pin.Quaternion(M.rotation).coeffs()
            out += [*M.translation, c[3], c[0], c[1], c[2]]
        elif name == "JointModelSpherical":
            out += [qj[3], qj[0], qj[1], qj[2]]
        elif jm.nq == 2:  # continuous: (cos, sin)
            out.append(float(np.arctan2(qj[1], qj[0])))
        else:
            out.append(float(qj[0]))
    return np.array(out)


def keyframe_lines(robot: ParallelRobot, layout) -> list[str]:
    """The ``<keyframe>`` element: one key per working mode at its configuration."""
    lines = ["  <keyframe>"]
    for mode in robot.working_modes.values():
        lines.append(f'    <key name={_attr(mode.name)} '
                     f'qpos="{fmt_numbers(qpos_of(robot, mode.q_guess, layout))}"/>')
    return lines + ["  </keyframe>"]


def _task_entries(robot: ParallelRobot):
    """The end effector as robot.yaml writes it (a dict, or a list for several frames)."""
    task = robot.task

    def entry(frame, coords, ref):
        e = {"frame": frame, "coordinates": list(coords)}
        if ref is not None and np.abs(np.asarray(ref) - np.eye(3)).max() > 0:
            e["reference"] = pin.rpy.matrixToRpy(np.asarray(ref, float)).tolist()
        return e

    maps = getattr(task, "maps", None)
    if maps is not None:
        return [entry(m.frame, m.coordinates, m.reference) for m in maps]
    return entry(task.frame, task.coordinates, task.reference)


def _joint_values(robot: ParallelRobot, q: np.ndarray) -> dict[str, list[float]]:
    """{joint: its Pinocchio coordinates} of a configuration (nq,)."""
    model = robot.model
    return {model.names[j]: [float(v) for v in q[model.joints[j].idx_q:
                                                  model.joints[j].idx_q + model.joints[j].nq]]
            for j in range(1, model.njoints)}


def description(robot: ParallelRobot, site_names: dict[str, str], auxiliary=()) -> dict:
    """The parts of the robot MuJoCo has no element for (module docstring), as JSON data."""
    modes = {}
    for mode in robot.working_modes.values():
        modes[mode.name] = {
            "task": None if mode.task is None else np.asarray(mode.task, float).tolist(),
            "branch": None if mode.branch is None else json.loads(json.dumps(mode.branch)),
            "guess": None if mode.guess is None else _joint_values(robot, mode.guess)}
    meta = robot.meta
    return {"version": DESCRIPTION_VERSION, "name": robot.name,
            "description": str(meta.get("description", "")),
            "source": str(meta.get("source", "")), "license": str(meta.get("license", "")),
            "frames": dict(site_names),
            "auxiliary": {a.name: a.closure for a in auxiliary},
            "loops": [c.to_spec() for c in robot.loops.closures],
            "actuation": {k: list(v) for k, v in robot.actuation_sets.items()},
            "passive_joints": list(robot.passive_joints),
            "end_effector": _task_entries(robot),
            "working_modes": modes,
            "analytic_ik": robot.analytic_ik}


def custom_lines(robot: ParallelRobot, site_names: dict[str, str], auxiliary=()) -> list[str]:
    """The ``<custom>`` element holding :func:`description`.

    Raises:
        ExportError: a part that JSON cannot hold (named).
    """
    try:
        text = json.dumps(description(robot, site_names, auxiliary), allow_nan=False, sort_keys=False)
    except (TypeError, ValueError) as exc:
        raise ExportError(robot.name, [f"the robot's description cannot be written as MJCF "
                                       f"custom data: {exc}"]) from None
    return ["  <custom>", f"    <text name={_attr(DESCRIPTION_NAME)} data={_attr(text)}/>",
            "  </custom>"]


def limit_problems(robot: ParallelRobot) -> list[str]:
    """Actuator limits MuJoCo's force ranges cannot hold (they must be finite)."""
    return [f"joint '{j}': its actuator limits {tuple(map(float, lim))} [N*m or N] are not "
            "finite; MuJoCo's force ranges are (give finite limits, or none)"
            for j, lim in robot.limits.items() if not np.all(np.isfinite(lim))]


def limit_attributes(robot: ParallelRobot, joint: str, *, motor: bool = False) -> str:
    """The joint's ``actuatorfrcrange`` (``forcerange`` for a motor) attribute text, or ''."""
    lim = robot.limits.get(joint)
    if lim is None:
        return ""
    key = "forcerange" if motor else "actuatorfrcrange"
    return f' {key}="{fmt_numbers(lim)}"'


def _attr(text: str) -> str:
    return quoteattr(text, {"\n": "&#10;", "\r": "&#13;", "\t": "&#9;"})
