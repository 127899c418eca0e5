"""The two cut joints added as one module each: ``universal`` and ``prismatic``.

Each on a small spatial mechanism written here (URDF + robot.yaml in a temporary
folder) whose cut is naturally that joint:

- RSUR: a crank (actuated), a spherical joint, a coupler and a rocker, the coupler
  bound to the rocker by a universal joint (one axis normal to the coupler, one along
  the rocker's axis), mobility 1;
- RSUP: a crank (actuated), a spherical joint, a coupler, a universal joint and a
  block that slides on a rail fixed to the base: the cut is the slider, mobility 1.

The same two mechanisms are also modelled with that joint inside the tree (Pinocchio's
own revolute or prismatic joints) and the cut elsewhere: the RSUR cut at the rocker's
bearing (``revolute``) or with the rocker split in two welded bodies (``frame``), the
RSUP with the slider in the tree and the block split (``frame``). One mechanism, one
motion: the actuator torques must be the same whatever the model, which checks the
new types against Pinocchio's joints (and exercises the revolute and frame closures).

Checked besides: the loader's rank and mobility, the finite-difference and inverse-
then-forward checks of ``parallel-dyn check``, and the replay of the torques in our
simulator and in MuJoCo (a connect and distance tendons for universal and revolute,
a weld for frame, an auxiliary sliding body welded to the block for prismatic)
against the plan, with MuJoCo's own closed-loop dynamics against our torques.
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
import yaml

from parallel_dyn.dynamics.pipeline import inverse_dynamics
from parallel_dyn.errors import RobotDescriptionError
from parallel_dyn.importers import load_robot
from parallel_dyn.studies.checks import physics_problems
from parallel_dyn.trajectories.base import TaskTrajectory

#: Targets of the verification (issue 3): end effector 1e-3 mm, loop residual 1e-9 m.
EE_TARGET = 1e-6
LOOP_TARGET = 1e-9
#: The models, the closure type of their cut, and their rows.
MODELS = {"universal": ("universal", 4), "universal_as_revolute": ("revolute", 5),
          "universal_as_frame": ("frame", 6), "prismatic": ("prismatic", 5),
          "prismatic_as_frame": ("frame", 6)}



S = np.array([0.1, 0.0, 0.0])                    # crank pin at q = 0
B = np.array([0.05, 0.3, 0.0])                   # rocker bearing (axis x)
U = B + np.array([0.0, 0.0, 0.15])               # rocker tip: the universal joint's centre
P = np.array([0.13, 0.25, 0.08])                 # rail origin (axis y): the block at q = 0
ROCKER = (0.25, 0.075, (5e-4, 5e-4, 1e-4))       # mass [kg], COM from B along z [m], inertia
BLOCK = (0.5, (2e-4, 3e-4, 3e-4))
Y90 = (0.0, np.pi / 2, 0.0)                      # rpy taking z to x


def link(name, mass=0.0, com=(0, 0, 0), inertia=(0, 0, 0)):
    if mass == 0:
        return f'  <link name="{name}"/>'
    ixx, iyy, izz = inertia
    return (f'  <link name="{name}"><inertial><origin xyz="{" ".join(f"{v:.17g}" for v in com)}"/>'
            f'<mass value="{mass:.17g}"/><inertia ixx="{ixx:.17g}" iyy="{iyy:.17g}" izz="{izz:.17g}" '
            'ixy="0" ixz="0" iyz="0"/></inertial></link>')


def joint(name, kind, parent, child, xyz, axis=(0, 0, 1), rpy=(0, 0, 0)):
    lim = ('<limit effort="100" velocity="100" lower="-3.14" upper="3.14"/>'
           if kind in ("revolute", "prismatic") else "")
    ax = f'<axis xyz="{" ".join(map(str, axis))}"/>' if kind != "fixed" else ""
    return (f'  <joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{" ".join(f"{v:.17g}" for v in xyz)}" '
            f'rpy="{" ".join(f"{v:.17g}" for v in rpy)}"/>{ax}{lim}</joint>')


def crank_and_spherical(end):
    """base -A-> crank -Sx,Sy,Sz-> coupler, the coupler pointing from S to ``end``."""
    d = end - S
    m = 0.2 + np.linalg.norm(d)
    i = m * d @ d / 12 + 1e-4
    links = [link("base"), link("crank", 0.3, (0.05, 0, 0), (1e-4, 6e-4, 6e-4)), link("s1"),
             link("s2"), link("coupler", m, d / 2, (i, i, i))]
    joints = [joint("A", "revolute", "base", "crank", (0, 0, 0), (0, 0, 1)),
              joint("Sx", "revolute", "crank", "s1", S, (1, 0, 0)),
              joint("Sy", "revolute", "s1", "s2", (0, 0, 0), (0, 1, 0)),
              joint("Sz", "revolute", "s2", "coupler", (0, 0, 0), (0, 0, 1))]
    return links, joints, d


def universal_axes():
    d = U - S
    w = np.array([1.0, 0.0, 0.0])               # along the rocker's axis, fixed in the rocker
    u = np.cross(d, w)
    return u / np.linalg.norm(u), w             # normal to the coupler, fixed in it


def variant(name):
    """(links, joints, loops, end effector, task at q = 0) of one model."""
    rm, rc, ri = ROCKER
    if name in ("universal", "universal_as_revolute", "universal_as_frame"):
        links, joints, d = crank_and_spherical(U)
        u, w = universal_axes()
        ee = {"frame": "rocker_tip", "coordinates": ["y"]}
        if name == "universal":  # the cut is the universal joint
            links += [link("coupler_tip"), link("rocker", rm, (0, 0, rc), ri), link("rocker_tip")]
            joints += [joint("coupler_end", "fixed", "coupler", "coupler_tip", d),
                       joint("R", "revolute", "base", "rocker", B, (1, 0, 0)),
                       joint("rocker_end", "fixed", "rocker", "rocker_tip", U - B)]
            loops = [{"name": "U", "frame_a": "coupler_tip", "frame_b": "rocker_tip",
                      "type": "universal", "axis_a": u.tolist(), "axis_b": w.tolist()}]
        else:  # the universal joint in the tree: coupler -u-> cross -w-> rocker end
            links += [link("cross")]
            joints += [joint("Uu", "revolute", "coupler", "cross", d, u),
                       joint("Uw", "revolute", "cross", "rocker_tip", (0, 0, 0), w)]
            if name == "universal_as_revolute":  # ... and the cut is the rocker's bearing
                links += [link("rocker_tip", rm, (0, 0, rc - (U - B)[2]), ri), link("bearing_b"),
                          link("bearing_a")]
                joints += [joint("bearing_on_rocker", "fixed", "rocker_tip", "bearing_b", B - U,
                                 rpy=Y90),
                           joint("bearing_on_base", "fixed", "base", "bearing_a", B, rpy=Y90)]
                loops = [{"name": "R", "frame_a": "bearing_a", "frame_b": "bearing_b",
                          "type": "revolute"}]
            else:  # ... and the rocker split in two bodies welded together (mass 0.6 / 0.4)
                links += [link("rocker_tip", 0.4 * rm, (0, 0, rc - (U - B)[2]), tuple(0.4 * np.array(ri))),
                          link("rocker", 0.6 * rm, (0, 0, rc), tuple(0.6 * np.array(ri))),
                          link("rocker_weld")]
                joints += [joint("R", "revolute", "base", "rocker", B, (1, 0, 0)),
                           joint("rocker_end", "fixed", "rocker", "rocker_weld", U - B)]
                loops = [{"name": "W", "frame_a": "rocker_weld", "frame_b": "rocker_tip",
                          "type": "frame"}]
        task = [float(U[1])]
    else:
        links, joints, d = crank_and_spherical(P)
        bm, bi = BLOCK
        links += [link("u1")]
        joints += [joint("U1", "revolute", "coupler", "u1", d, (0, 0, 1))]
        ee = {"frame": "block", "coordinates": ["y"]}
        if name == "prismatic":  # the cut is the slider
            links += [link("block", bm, (0, 0, 0), bi), link("rail")]
            joints += [joint("U2", "revolute", "u1", "block", (0, 0, 0), (0, 1, 0)),
                       joint("rail_mount", "fixed", "base", "rail", P)]
            loops = [{"name": "slider", "frame_a": "rail", "frame_b": "block",
                      "type": "prismatic", "axis": [0.0, 1.0, 0.0]}]
        else:  # the slider in the tree, the block split in two welded bodies (0.6 / 0.4)
            links += [link("block", 0.6 * bm, (0, 0, 0), tuple(0.6 * np.array(bi))),
                      link("carrier", 0.4 * bm, (0, 0, 0), tuple(0.4 * np.array(bi)))]
            joints += [joint("U2", "revolute", "u1", "block", (0, 0, 0), (0, 1, 0)),
                       joint("Y", "prismatic", "base", "carrier", P, (0, 1, 0))]
            loops = [{"name": "W", "frame_a": "carrier", "frame_b": "block", "type": "frame"}]
        task = [float(P[1])]
    return links, joints, loops, ee, task


def write_mechanism(folder, name):
    """Write robot.urdf and robot.yaml of one model into ``folder``; returns the folder."""
    folder.mkdir(parents=True, exist_ok=True)
    links, joints, loops, ee, task = variant(name)
    urdf = ['<?xml version="1.0"?>', f'<robot name="{name}">', *links, *joints, "</robot>"]
    (folder / "robot.urdf").write_text("\n".join(urdf) + "\n")
    spec = {"schema": 1, "name": name, "urdf": "robot.urdf", "gravity": [0, 0, -9.81],
            "loops": loops, "actuation": {"crank": ["A"]}, "end_effector": ee,
            "working_modes": {"start": {"configuration": {}, "task": task}}}
    (folder / "robot.yaml").write_text(yaml.safe_dump(spec, sort_keys=False))
    return folder


def quintic_motion(robot, amplitude: float, duration: float = 0.5, n: int = 101):
    """The end effector's one coordinate moved by ``amplitude`` [m], rest to rest."""
    x0 = robot.working_mode().task
    t = np.linspace(0.0, duration, n)
    u = t / duration
    s = 10 * u**3 - 15 * u**4 + 6 * u**5
    ds = (30 * u**2 - 60 * u**3 + 30 * u**4) / duration
    dds = (60 * u - 180 * u**2 + 120 * u**3) / duration**2
    return TaskTrajectory(t, x0 + amplitude * s[:, None], amplitude * ds[:, None],
                          amplitude * dds[:, None], coordinates=tuple(robot.task.coordinates))


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    """{model name: (robot, non-redundant inverse dynamics of its quintic motion)}."""
    out = {}
    for name in MODELS:
        robot = load_robot(write_mechanism(tmp_path_factory.mktemp(name), name))
        amplitude = 0.02 if name.startswith("prismatic") else 0.01
        out[name] = robot, inverse_dynamics(robot, quintic_motion(robot, amplitude), "non-redundant")
    return out


@pytest.mark.parametrize("name", MODELS)
def test_loads_with_full_rank_rows(models, name):
    robot, _ = models[name]
    kind, rows = MODELS[name]
    assert [c.kind for c in robot.loops.closures] == [kind] and robot.loops.rows == rows
    assert robot.model.nv - rows == robot.dof == 1


@pytest.mark.parametrize("name", MODELS)
def test_check_physics(models, name):
    """What ``parallel-dyn check`` runs: loop and task derivatives against central
    differences (< 1e-6 relative) and the inverse-then-forward round trip (< 1e-8)."""
    robot, _ = models[name]
    problems, out = physics_problems(robot)
    assert problems == [], problems
    assert out["round_trip"]["acceleration"] < 1e-10 and out["finite_differences"]["K"] < 1e-8


@pytest.mark.parametrize("name,other", [("universal", "universal_as_revolute"),
                                        ("universal", "universal_as_frame"),
                                        ("prismatic", "prismatic_as_frame")])
def test_one_mechanism_one_torque(models, name, other):
    """The cut joint as a closure and as Pinocchio's tree joints: the same torques (both
    solved by Newton to 1e-12, hence 1e-10 relative)."""
    tau, tau_other = models[name][1].tau, models[other][1].tau
    assert np.abs(tau).max() > 1e-2  # gravity and motion: a real load
    assert np.abs(tau - tau_other).max() <= 1e-10 * np.abs(tau).max()


@pytest.mark.parametrize("name", MODELS)
def test_replay_in_both_engines(models, name):
    """The torques, replayed open loop under gravity, reproduce the planned motion in our
    simulator and in MuJoCo; MuJoCo's projected dynamics balance them."""
    pytest.importorskip("mujoco")
    from parallel_dyn.studies.verify import replay
    robot, res = models[name]
    mode = replay(robot, res, id_samples=3)
    ours, mj = mode.runs["pinocchio"], mode.runs["mujoco"]
    assert np.abs(ours.x - res.motion.x).max() <= EE_TARGET
    assert np.abs(mj.x - res.motion.x).max() <= EE_TARGET
    assert np.abs(mj.x - ours.x).max() <= EE_TARGET
    assert ours.max_loop_residual <= 1e-13
    assert mj.max_loop_residual <= LOOP_TARGET
    assert mode.id_check["meets_target"] and mode.id_check["relative_residual_max"] < 1e-10


@pytest.mark.parametrize("name", MODELS)
def test_mujoco_model_is_assembled_where_ours_is(models, name):
    """At states of the motion: MuJoCo's equality rows vanish (the tendons' reference
    lengths and the auxiliary slide follow our state), its sites are our frames, our
    admissible velocity keeps its loops closed, and its mass matrix restricted to the
    admissible motions is ours (the auxiliary body carries half of the block's inertia,
    so only there)."""
    mujoco = pytest.importorskip("mujoco")
    from parallel_dyn.simulation.mujoco_engine import MujocoSimulator
    robot, res = models[name]
    sim = MujocoSimulator(robot)
    m, d = sim.model, sim.data
    assert m.nv == robot.model.nv + (name == "prismatic")
    model, data = robot.model, robot.data
    for k in (0, 40, 100):
        q, v = res.motion.q[k], res.motion.v[k]
        sim.set_state(q, v)
        mujoco.mj_forward(m, d)
        assert sim.constraint_violation() < 1e-12
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        for frame, site in sim.exported.sites.items():
            sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, site)
            assert np.allclose(d.site_xpos[sid], data.oMf[model.getFrameId(frame)].translation,
                               atol=1e-13)
        G = np.linalg.svd(robot.loops.jacobian(model, data))[2][robot.loops.rows:].T
        T, _ = sim.velocity_map(q, v)
        eq = np.asarray(d.efc_type) == mujoco.mjtConstraint.mjCNSTR_EQUALITY
        J = np.asarray(d.efc_J).reshape(d.nefc, m.nv)[eq]
        assert np.abs(J @ T @ G).max() < 1e-10
        M = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, M)
        M_pin = pin.crba(model, data, q)
        M_pin = np.triu(M_pin) + np.triu(M_pin, 1).T
        assert np.allclose(G.T @ T.T @ M @ T @ G, G.T @ M_pin @ G, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("name,change,message", [
    ("universal", {"axis_b": None}, "a universal closure needs 'axis_b'"),
    ("universal", {"axis": [0, 0, 1]}, "unknown key(s) ['axis'] for a universal closure"),
    ("prismatic", {"axis": [0, 0, 0]}, "'axis' must be a non-zero 3-vector"),
])
def test_bad_fields_are_named(tmp_path, name, change, message):
    folder = write_mechanism(tmp_path / name, name)
    spec = yaml.safe_load((folder / "robot.yaml").read_text())
    for key, value in change.items():
        if value is None:
            spec["loops"][0].pop(key)
        else:
            spec["loops"][0][key] = value
    (folder / "robot.yaml").write_text(yaml.safe_dump(spec))
    with pytest.raises(RobotDescriptionError) as err:
        load_robot(folder)
    assert any(message in p for p in err.value.problems), err.value.problems
