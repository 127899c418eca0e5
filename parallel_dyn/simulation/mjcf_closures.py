"""How the loop closures are written in MJCF: sites, tendons, equalities, auxiliary bodies.

Each closure names the MuJoCo equalities that express it
(:meth:`~parallel_dyn.model.closures.base.LoopClosure.mujoco_equalities`, the
descriptions of :mod:`parallel_dyn.model.closures.equalities`); :class:`ClosureWriter`
turns them into MJCF text for :func:`parallel_dyn.simulation.mjcf_export.export_mjcf`
(see its docstring for the table of mappings).
"""
from __future__ import annotations

from dataclasses import dataclass
from xml.sax.saxutils import quoteattr

import numpy as np
import pinocchio as pin

from ..model.closures.equalities import Connect, Distance, SlideWeld, Weld
from ..model.robot import ParallelRobot

#: Length of the levers along the frames' axes of distance equalities [m]. MuJoCo's
#: soft rows hold the distance to about 1e-10 m; the angle error that leaves shrinks
#: with the lever (measured on the universal-joint test mechanism at a 1e-4 s step:
#: 2.1e-9 rad with 0.1 m, 1.2e-10 rad with 1 m).
LEVER = 1.0


@dataclass(frozen=True)
class AuxiliaryJoint:
    """A MuJoCo joint the export adds for a closure (not in the Pinocchio model).

    Attributes:
        name: MuJoCo joint name; closure: the loop's name; its coordinate and rate are
        the closure's :meth:`~parallel_dyn.model.closures.base.LoopClosure.mujoco_auxiliary`.
    """

    name: str
    closure: str


def fmt_numbers(x) -> str:
    """Numbers as MJCF text, every digit kept (17 significant digits, no -0)."""
    return " ".join(f"{float(v) + 0.0:.17g}" for v in np.ravel(x))


def quat_wxyz(R: np.ndarray) -> np.ndarray:
    """MuJoCo quaternion (w, x, y, z) of a rotation matrix."""
    c = pin.Quaternion(R).coeffs()  # (x, y, z, w)
    return np.array([c[3], c[0], c[1], c[2]])


def inertial_xml(I: pin.Inertia) -> str:
    """The ``<inertial>`` element of an inertia (about its centre of mass, body axes)."""
    Ic = I.inertia
    full = [Ic[0, 0], Ic[1, 1], Ic[2, 2], Ic[0, 1], Ic[0, 2], Ic[1, 2]]
    return f'<inertial pos="{fmt_numbers(I.lever)}" mass="{I.mass:.17g}" fullinertia="{fmt_numbers(full)}"/>'


class ClosureWriter:
    """MJCF elements of the closures' equalities: extra sites, tendons, equality lines,
    auxiliary bodies, and the inertia each body keeps."""

    def __init__(self, robot: ParallelRobot, site_names: dict[str, str], solref, solimp):
        self.robot = robot
        self.model = robot.model
        self.site_names = site_names
        self.sr, self.si = fmt_numbers(solref), fmt_numbers(solimp)
        self.sites_on: dict[int, list[tuple[str, pin.SE3]]] = {}
        self.bodies_on: dict[int, list[list[str]]] = {}
        self.aux_on: dict[int, list[str]] = {}   # body -> closures of its auxiliary bodies
        self.tendon_lines: list[str] = []
        self.eq_lines: list[str] = []
        self.equality: dict[str, list[str]] = {}
        self.auxiliary: list[AuxiliaryJoint] = []
        self._share: dict[int, int] = {}   # body -> auxiliary bodies sharing its inertia
        self._pending: list[tuple[list[str], pin.Inertia, int]] = []
        self._neutral = None

    def inertia(self, j: int) -> pin.Inertia:
        """The inertia body j keeps after sharing with auxiliary bodies."""
        I = self.model.inertias[j]
        k = self._share.get(j, 0)
        return I if k == 0 else _scaled(I, 1.0 / (k + 1))

    def _site(self, c, side: str, offset, tag: str) -> str:
        """The site of frame A or B (side 'a' / 'b'), moved by ``offset`` in its axes."""
        frame = c.frame_a if side == "a" else c.frame_b
        if not np.any(offset):
            return self.site_names[frame]
        f = self.model.frames[c.frame_a_id if side == "a" else c.frame_b_id]
        name = f"site_{c.name}_{tag}{side}"
        X = f.placement * pin.SE3(np.eye(3), np.asarray(offset, float))
        self.sites_on.setdefault(f.parentJoint, []).append((name, X))
        return name

    def _point(self, fid: int, offset) -> np.ndarray:
        """World position at the reference pose (all MuJoCo qpos zero) of a frame's point."""
        if self._neutral is None:
            self._neutral = self.model.createData()
            pin.framesForwardKinematics(self.model, self._neutral, pin.neutral(self.model))
        return self._neutral.oMf[fid].act(np.asarray(offset, float))

    def add(self, c, eqs) -> None:
        names = []
        sr, si = self.sr, self.si
        for k, e in enumerate(eqs):
            name = f"loop_{c.name}" if k == 0 else f"loop_{c.name}_{k}"
            names.append(name)
            if isinstance(e, Connect):
                sa, sb = self._site(c, "a", e.offset_a, k), self._site(c, "b", e.offset_b, k)
                self.eq_lines.append(f'    <connect name={quoteattr(name)} site1={quoteattr(sa)} '
                                     f'site2={quoteattr(sb)} solref="{sr}" solimp="{si}"/>')
            elif isinstance(e, Weld):
                sa, sb = self.site_names[c.frame_a], self.site_names[c.frame_b]
                self.eq_lines.append(f'    <weld name={quoteattr(name)} site1={quoteattr(sa)} '
                                     f'site2={quoteattr(sb)} solref="{sr}" solimp="{si}"/>')
            elif isinstance(e, Distance):
                sa, sb = self._site(c, "a", e.offset_a, k), self._site(c, "b", e.offset_b, k)
                tendon = f"tendon_{c.name}_{k}"
                self.tendon_lines += [f'    <spatial name={quoteattr(tendon)}>',
                                      f'      <site site={quoteattr(sa)}/>',
                                      f'      <site site={quoteattr(sb)}/>', "    </spatial>"]
                length0 = float(np.linalg.norm(self._point(c.frame_a_id, e.offset_a)
                                               - self._point(c.frame_b_id, e.offset_b)))
                self.eq_lines.append(
                    f'    <tendon name={quoteattr(name)} tendon1={quoteattr(tendon)} '
                    f'polycoef="{fmt_numbers([e.length - length0, 0, 0, 0, 0])}" solref="{sr}" '
                    f'solimp="{si}"/>')
            elif isinstance(e, SlideWeld):
                self._slide(c, e, name, k)
            else:  # pragma: no cover - a closure type returned an unknown description
                raise TypeError(f"closure '{c.name}': unknown MuJoCo equality {e!r}")
        self.equality[c.name] = names

    def _slide(self, c, e: SlideWeld, name: str, k: int) -> None:
        """An auxiliary body on body a at frame A, sliding along the axis, welded to B."""
        model = self.model
        fa, fb = model.frames[c.frame_a_id], model.frames[c.frame_b_id]
        jb = fb.parentJoint
        self._share[jb] = self._share.get(jb, 0) + 1
        # on the manifold the auxiliary body's frame is frame B's
        full = fb.placement.actInv(model.inertias[jb])
        joint = f"aux_{c.name}_{k}_slide"
        site = f"site_aux_{c.name}_{k}"
        X = fa.placement
        self.bodies_on.setdefault(fa.parentJoint, []).append([
            f'<body name={quoteattr(f"aux_{c.name}_{k}")} pos="{fmt_numbers(X.translation)}" '
            f'quat="{fmt_numbers(quat_wxyz(X.rotation))}">',
            f'  <joint name={quoteattr(joint)} type="slide" pos="0 0 0" axis="{fmt_numbers(e.axis)}"/>',
            "",                          # its inertial: see finish()
            f'  <site name={quoteattr(site)} pos="0 0 0" quat="1 0 0 0"/>',
            "</body>"])
        self.aux_on.setdefault(fa.parentJoint, []).append(c.name)
        self._pending.append((self.bodies_on[fa.parentJoint][-1], full, jb))
        self.eq_lines.append(f'    <weld name={quoteattr(name)} site1={quoteattr(site)} '
                             f'site2={quoteattr(self.site_names[c.frame_b])} solref="{self.sr}" '
                             f'solimp="{self.si}"/>')
        self.auxiliary.append(AuxiliaryJoint(joint, c.name))

    def finish(self) -> None:
        """Give each auxiliary body its share of its body b's inertia."""
        for lines, full, jb in self._pending:
            lines[2] = "  " + inertial_xml(_scaled(full, 1.0 / (self._share[jb] + 1)))


def _scaled(I: pin.Inertia, f: float) -> pin.Inertia:
    """The inertia of the same shape with f times the mass (and rotational inertia)."""
    return pin.Inertia(f * I.mass, I.lever.copy(), f * I.inertia)
