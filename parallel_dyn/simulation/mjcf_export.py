"""Export a :class:`ParallelRobot` to MJCF, MuJoCo's model format, for an independent check.

The export is built from the Pinocchio model itself (not from the URDF), so MuJoCo
sees exactly the inertias and placements our dynamics use:

- one MuJoCo ``<body>`` per Pinocchio joint, placed at the joint's placement in its
  parent at q = 0 (``model.jointPlacements``), with the joint's inertia
  (``model.inertias``: fixed links already merged into it) as ``<inertial
  fullinertia>``;
- revolute (any axis), continuous (unbounded revolute) and prismatic (any axis)
  joints become ``hinge``/``slide`` joints with the axis of the Pinocchio motion
  subspace, spherical joints ``ball`` joints (quaternion (w, x, y, z) in MuJoCo,
  (x, y, z, w) in Pinocchio; both velocities are the child body's angular velocity in
  its own axes), a free flyer hanging from the world (the delta's platform) a
  ``freejoint``; other joint types raise :class:`ExportError`. MuJoCo's free-joint
  velocity is (linear in world axes, angular in body axes), Pinocchio's is both in
  body axes: :mod:`parallel_dyn.simulation.mujoco_engine` maps between them;
- a massless body with exactly one child (for example the intermediate slider of
  the 3-RRR's Px/Py end effector) is merged into its child: MuJoCo allows several
  joints in one body and refuses moving bodies without mass, and the merged joints
  reproduce the chain exactly (the first joint's anchor and axis are written in
  the child's frame);
- every loop-closure frame and the end-effector frame become ``<site>``s, and each
  closure the MuJoCo equalities it names itself
  (:meth:`~parallel_dyn.model.closures.base.LoopClosure.mujoco_equalities`, see
  :mod:`parallel_dyn.model.closures.equalities`), between sites (MuJoCo's body/anchor
  ``connect`` binds the points at the all-zeros reference pose, not at the start pose):

  ==============  =====================================================================
  closure         MuJoCo equalities
  ==============  =====================================================================
  point           ``connect`` (3 rows)
  planar_point    ``connect``: the out-of-plane row is identically zero when the tree
                  only moves in the plane, and MuJoCo's regularised (soft) solver
                  tolerates a zero row. The export checks that the out-of-plane
                  offset and Jacobian row vanish at the start configuration and
                  refuses the closure otherwise (a ``connect`` would then add a real
                  constraint; MuJoCo has no 2-row point constraint).
  frame           ``weld`` of the two sites (6 rows)
  revolute,       ``connect`` of the origins, and per orthogonality row a spatial
  universal       tendon between a point on frame A's axis and one on frame B's axis,
                  held at its assembled length by a ``tendon`` equality (MuJoCo's
                  tendon equality holds ``L - L0``, L0 the length at the reference
                  pose, which the export computes from the Pinocchio model)
  prismatic       an auxiliary body on body a at frame A with a ``slide`` joint along
                  the axis, ``weld``-ed to frame B; it takes half of body b's inertia
                  (in frame B), so the welded pair has body b's, and adds one MuJoCo
                  degree of freedom (:attr:`MjcfModel.auxiliary`)
  subspace        the full ``connect`` (of a point) or ``weld`` (of a frame), whose
                  dropped rows the export checks to hold at the start configuration;
                  a revolute cut (rotation about ``free_axis`` left free) two
                  ``connect``s on the axis
  ==============  =====================================================================

- a ``motor`` (gear 1, unlimited) on every actuated joint, in the order of the
  actuation set: ``data.ctrl`` is then the actuator torque [N*m] or force [N];
- gravity from ``model.gravity``; a dense constraint Jacobian; no geoms, contacts disabled, no armature,
  damping or friction, so the two engines integrate the same equations. A robot's
  joint friction (robot.yaml ``friction``) is not written: MuJoCo's ``frictionloss`` is
  a dry-friction constraint (it holds a joint at rest, where ``fc sign(v)`` with a
  deadband does not), an actuator offset has no MJCF counterpart, and ``damping`` alone
  would split the model in two; :class:`~.mujoco_engine.MujocoSimulator` applies the
  whole ``f(v)`` as ``qfrc_applied`` instead;
- what the importer needs to give back the same robot (:mod:`.mjcf_description`): the
  working modes as ``<keyframe>`` keys, the actuator limits as force ranges, and the
  closures, actuation sets, passive joints, task and modes' details as ``<custom>``
  data. The options are checked first (:func:`.mjcf_description.option_problems`).

MuJoCo is imported only where a model is compiled (:func:`compile_model`).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np
import pinocchio as pin

from ..errors import ExportError
from ..fileio import atomic_write_text
from ..model.closures.equalities import SlideWeld
from ..model.robot import ParallelRobot
from .mjcf_closures import (LEVER, AuxiliaryJoint, ClosureWriter, fmt_numbers, inertial_xml,
                            quat_wxyz)
from .mjcf_description import (check_options, custom_lines, keyframe_lines,
                               limit_attributes, limit_problems)

#: Default equality-constraint settings: a stiff reference (time constant and damping
#: ratio of solref, at most 2 steps for MuJoCo's "refsafe" unless disabled) and an
#: impedance close to 1 (solimp d0, d_width, width, midpoint, power).
STIFF_SOLIMP = (0.9999, 0.9999, 0.001, 0.5, 2.0)
#: Masses below this are treated as zero when deciding to merge bodies [kg].
MASSLESS = 1e-12
@dataclass(frozen=True)
class JointMap:
    """How one Pinocchio joint maps to MuJoCo.

    Attributes:
        name: joint name; kind: 'hinge', 'continuous' (hinge with q = (cos, sin) in
        Pinocchio), 'slide' or 'free'; idx_q, idx_v: Pinocchio indices; axis: joint
        axis in Pinocchio's joint frame, shape (3,) (zeros for 'free').
    """

    name: str
    kind: str
    idx_q: int
    idx_v: int
    axis: tuple[float, float, float]



@dataclass
class MjcfModel:
    """An exported robot: the MJCF text and the maps between the two engines.

    Attributes:
        robot_name: name of the robot; xml: MJCF text;
        joints: one :class:`JointMap` per Pinocchio joint, in Pinocchio order (MuJoCo
        joint names are the Pinocchio names; look addresses up by name after compiling);
        actuated: joint names driven by the motors, in ctrl order;
        sites: {frame name: site name}; end_effector_site: the task frame's site;
        equality: {closure name: [equality names]}; timestep: [s];
        auxiliary: the joints added for closures (MuJoCo has them, Pinocchio not).
    """

    robot_name: str
    xml: str
    joints: tuple[JointMap, ...]
    actuated: tuple[str, ...]
    sites: dict[str, str]
    end_effector_site: str
    equality: dict[str, list[str]] = field(default_factory=dict)
    timestep: float = 5e-4
    auxiliary: tuple[AuxiliaryJoint, ...] = ()

    def write(self, path: str | Path) -> Path:
        """Write the MJCF file atomically; returns its path."""
        path = Path(path)
        atomic_write_text(path, self.xml)
        return path


def _classify(model: pin.Model, j: int) -> tuple[str | None, np.ndarray, str]:
    """(kind, axis, why-unsupported) of joint j, from its motion subspace."""
    jm = model.joints[j]
    if jm.shortname() == "JointModelFreeFlyer":
        return "free", np.zeros(3), ""
    if jm.shortname() == "JointModelSpherical":
        return "ball", np.zeros(3), ""
    if jm.nv != 1 or jm.nq not in (1, 2):
        return None, np.zeros(3), f"{jm.shortname()} (nq={jm.nq}, nv={jm.nv})"
    jd = jm.createData()
    q0 = pin.neutral(model)[jm.idx_q:jm.idx_q + jm.nq]
    jm.calc(jd, q0)
    S = np.asarray(jd.S).reshape(6)
    lin, ang = S[:3], S[3:]
    if np.linalg.norm(lin) < 1e-12 and np.linalg.norm(ang) > 0:
        return ("continuous" if jm.nq == 2 else "hinge"), ang / np.linalg.norm(ang), ""
    if np.linalg.norm(ang) < 1e-12 and np.linalg.norm(lin) > 0 and jm.nq == 1:
        return "slide", lin / np.linalg.norm(lin), ""
    return None, np.zeros(3), f"{jm.shortname()} (screw motion)"


def _is_massless(I: pin.Inertia) -> bool:
    return I.mass < MASSLESS and float(np.abs(I.inertia).max()) < MASSLESS


def export_mjcf(robot: ParallelRobot, *, actuation: str | None = None,
                timestep: float = 5e-4, integrator: str = "RK4",
                solref: tuple[float, float] | None = None,
                solimp: tuple[float, ...] = STIFF_SOLIMP,
                q_check: np.ndarray | None = None) -> MjcfModel:
    """Write ``robot`` as MJCF (see the module docstring for the mapping).

    Args:
        actuation: actuation set whose joints get motors (default: the robot's first).
        timestep: MuJoCo step [s].
        integrator: MuJoCo integrator ('Euler', 'RK4', 'implicit', 'implicitfast').
        solref: equality (timeconst [s], dampratio); default (2*timestep, 1), the
            stiffest MuJoCo accepts without disabling its safety clamp.
        solimp: equality impedance (d0, dwidth, width [m], midpoint, power).
        q_check: configuration for the planar-closure check, shape (nq,) (default:
            the first working mode's guess).
    Raises:
        ExportError: options out of range (each with its valid range), unsupported
            joint types, massless bodies that cannot be merged, closure frames on a
            merged body, non-planar planar_point closures, or closure types MuJoCo
            cannot express (the closure's own reason given).
    """
    check_options(robot.name, timestep=timestep, integrator=integrator, solref=solref,
                  solimp=solimp)
    model = robot.model
    joints_act = robot.actuation(actuation)
    solref = (2.0 * timestep, 1.0) if solref is None else solref
    problems: list[str] = []
    kinds: dict[int, tuple[str, np.ndarray]] = {}
    for j in range(1, model.njoints):
        kind, axis, why = _classify(model, j)
        if kind is None:
            problems.append(f"joint '{model.names[j]}' has an unsupported type {why}; "
                            "supported: revolute, continuous, prismatic (one dof), spherical, free flyer")
        elif kind == "free" and model.parents[j] != 0:
            problems.append(f"free-flyer joint '{model.names[j]}' does not hang from the world; "
                            "MuJoCo's free joints must")
        kinds[j] = (kind, axis)
    children: dict[int, list[int]] = {j: [] for j in range(model.njoints)}
    for j in range(1, model.njoints):
        children[model.parents[j]].append(j)

    # frames that need a site: closure frames and the end effector
    site_frames = []
    for c in robot.loops.closures:
        site_frames += [c.frame_a, c.frame_b]
    task_ids = list(getattr(robot.task, "frame_ids", [robot.task.frame_id]))
    site_frames += [model.frames[f].name for f in task_ids]  # every task frame (e.g. two feet)
    site_frames = list(dict.fromkeys(site_frames))
    frames_on: dict[int, list[int]] = {}
    for name in site_frames:
        fid = model.getFrameId(name)
        frames_on.setdefault(model.frames[fid].parentJoint, []).append(fid)

    merged: set[int] = set()  # joints whose body is merged into its only child
    for j in range(1, model.njoints):
        if not _is_massless(model.inertias[j]):
            continue
        if len(children[j]) == 1 and j not in frames_on and kinds[j][0] in ("hinge", "slide") \
                and kinds[children[j][0]][0] is not None:
            merged.add(j)
        elif children[j]:
            problems.append(f"joint '{model.names[j]}' carries a massless body that MuJoCo "
                            "refuses and that cannot be merged into a single child"
                            + (" (closure or end-effector frames are attached to it)"
                               if j in frames_on else ""))
        else:
            problems.append(f"joint '{model.names[j]}' carries a massless leaf body: its "
                            "dynamics are singular")
    if q_check is None:
        q_check = robot.working_mode().q_guess
    problems += robot.loops.substitute_problems(model, robot.data, q_check)
    problems += limit_problems(robot)
    cuts = {}
    for c in robot.loops.closures:
        eqs = c.mujoco_equalities(lever=LEVER)
        if eqs is None:
            problems.append(f"closure '{c.name}' of type {c.kind}: MuJoCo cannot express it "
                            f"({c.mujoco_note})")
        elif any(isinstance(e, SlideWeld) for e in eqs) and c.joint_b == 0:
            problems.append(f"closure '{c.name}': its sliding frame_b is on the world, which has "
                            "no inertia to share with the auxiliary body; declare the slider "
                            "with frame_a on the world")
        cuts[c.name] = eqs
    if problems:
        raise ExportError(robot.name, problems)

    site_names = {name: f"site_{name}" for name in site_frames}
    cut = ClosureWriter(robot, site_names, solref, solimp)
    for c in robot.loops.closures:
        cut.add(c, cuts[c.name])
    cut.finish()
    lines: list[str] = []
    #: MuJoCo's joints in the order written (its qpos order): ('joint', id) or ('aux', closure)
    layout: list[tuple[str, object]] = []
    closures = {c.name: c for c in robot.loops.closures}

    def body(j: int, prefix: list[int], indent: str) -> None:
        """Write the body of joint j; ``prefix``: merged massless ancestors (joint, X)."""
        if j in merged:
            body(children[j][0], prefix + [j], indent)
            return
        X = pin.SE3.Identity()
        for a in prefix:
            X = X * model.jointPlacements[a]
        X = X * model.jointPlacements[j]
        lines.append(f'{indent}<body name={quoteattr("body_" + model.names[j])} '
                     f'pos="{fmt_numbers(X.translation)}" quat="{fmt_numbers(quat_wxyz(X.rotation))}">')
        # merged joints first, each written in this body's frame
        for k, a in enumerate(prefix):
            Y = pin.SE3.Identity()  # placement of this body in joint a's frame at q = 0
            for b in prefix[k + 1:]:
                Y = Y * model.jointPlacements[b]
            Y = Y * model.jointPlacements[j]
            Yi = Y.inverse()
            kind, axis = kinds[a]
            lines.append(f'{indent}  <joint name={quoteattr(model.names[a])} type="{kind}" '
                         f'pos="{fmt_numbers(Yi.translation)}" axis="{fmt_numbers(Yi.rotation @ axis)}"'
                         f'{limit_attributes(robot, model.names[a])}/>')
            layout.append(("joint", a))
        kind, axis = kinds[j]
        if kind == "free":
            lines.append(f'{indent}  <freejoint name={quoteattr(model.names[j])}/>')
        elif kind == "ball":
            lines.append(f'{indent}  <joint name={quoteattr(model.names[j])} type="ball" '
                         'pos="0 0 0"/>')
        else:
            mj_type = "hinge" if kind == "continuous" else kind
            lines.append(f'{indent}  <joint name={quoteattr(model.names[j])} type="{mj_type}" '
                         f'pos="0 0 0" axis="{fmt_numbers(axis)}"'
                         f'{limit_attributes(robot, model.names[j])}/>')
        layout.append(("joint", j))
        lines.append(indent + "  " + inertial_xml(cut.inertia(j)))
        for fid in frames_on.get(j, []):
            f = model.frames[fid]
            lines.append(f'{indent}  <site name={quoteattr(site_names[f.name])} '
                         f'pos="{fmt_numbers(f.placement.translation)}" '
                         f'quat="{fmt_numbers(quat_wxyz(f.placement.rotation))}"/>')
        for name, X in cut.sites_on.get(j, []):
            lines.append(f'{indent}  <site name={quoteattr(name)} pos="{fmt_numbers(X.translation)}" '
                         f'quat="{fmt_numbers(quat_wxyz(X.rotation))}"/>')
        for aux, name in zip(cut.bodies_on.get(j, []), cut.aux_on.get(j, [])):
            lines.extend(f"{indent}  {line}" for line in aux)
            layout.append(("aux", closures[name]))
        for c in children[j]:
            body(c, [], indent + "  ")
        lines.append(f"{indent}</body>")

    g = np.asarray(model.gravity.linear)
    lines.append(f'<mujoco model={quoteattr(robot.name)}>')
    lines.append('  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>')
    lines.append(f'  <option timestep="{timestep:.17g}" integrator="{integrator}" '
                 f'gravity="{fmt_numbers(g)}" tolerance="1e-12" jacobian="dense">')
    lines.append('    <flag contact="disable"/>')
    lines.append("  </option>")
    lines.append("  <worldbody>")
    for fid in frames_on.get(0, []):
        f = model.frames[fid]
        lines.append(f'    <site name={quoteattr(site_names[f.name])} '
                     f'pos="{fmt_numbers(f.placement.translation)}" '
                     f'quat="{fmt_numbers(quat_wxyz(f.placement.rotation))}"/>')
    for c in children[0]:
        body(c, [], "    ")
    for name, X in cut.sites_on.get(0, []):
        lines.append(f'    <site name={quoteattr(name)} pos="{fmt_numbers(X.translation)}" '
                     f'quat="{fmt_numbers(quat_wxyz(X.rotation))}"/>')
    for aux, name in zip(cut.bodies_on.get(0, []), cut.aux_on.get(0, [])):
        lines.extend(f"    {line}" for line in aux)
        layout.append(("aux", closures[name]))
    lines.append("  </worldbody>")
    if cut.tendon_lines:
        lines.append("  <tendon>")
        lines += cut.tendon_lines
        lines.append("  </tendon>")
    if cut.eq_lines:
        lines.append("  <equality>")
        lines += cut.eq_lines
        lines.append("  </equality>")
    lines.append("  <actuator>")
    for jn in joints_act:
        lines.append(f'    <motor name={quoteattr("motor_" + jn)} joint={quoteattr(jn)} gear="1"'
                     f'{limit_attributes(robot, jn, motor=True)}/>')
    lines.append("  </actuator>")
    lines += keyframe_lines(robot, layout)
    lines += custom_lines(robot, site_names, cut.auxiliary)
    lines.append("</mujoco>")

    jmaps = []
    for j in range(1, model.njoints):
        kind, axis = kinds[j]
        jm = model.joints[j]
        jmaps.append(JointMap(model.names[j], kind, jm.idx_q, jm.idx_v, tuple(map(float, axis))))
    return MjcfModel(robot.name, "\n".join(lines) + "\n", tuple(jmaps), tuple(joints_act),
                     site_names, site_names[robot.task.frame], cut.equality, timestep,
                     tuple(cut.auxiliary))


def compile_model(exported: MjcfModel):
    """Compile an exported model with MuJoCo: returns (mujoco.MjModel, mujoco.MjData).

    Raises:
        ExportError: MuJoCo is not installed, or it rejects the model (its message kept).
    """
    try:
        import mujoco  # deferred: optional (the 'mujoco' extra), slow to import
    except ImportError:
        raise ExportError(exported.robot_name, [
            "MuJoCo is not installed: pip install 'parallel-dyn[mujoco]'"]) from None
    try:
        m = mujoco.MjModel.from_xml_string(exported.xml)
    except ValueError as exc:
        raise ExportError(exported.robot_name, [f"MuJoCo rejects the model: {exc}"]) from None
    return m, mujoco.MjData(m)
