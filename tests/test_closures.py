"""Every closure type: residual, Jacobian and drift against finite differences, the wrench
map against the Jacobian (virtual power), the one-configuration fast path against the
vectorised mathematics, and the registry's robot.yaml validation."""
from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from parallel_dyn.errors import UnknownNameError
from parallel_dyn.importers import load_robot
from parallel_dyn.kinematics.solvers import update_kinematics, update_motion
from parallel_dyn.model.closures import (CLOSURE_TYPES, ClosureFrames, LoopConstraints,
                                         closure_type, make_closure)
from parallel_dyn.model.frames import FrameSampler
from parallel_dyn.model.closures.equalities import Connect, Weld

RNG = np.random.default_rng(7)
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def rot(axis, angle):
    return pin.exp3(np.asarray(axis, float) * angle)


#: Every declarable type: its own fields, and frame B's pose in frame A's at the
#: assembly (a pose the closure allows, so that its residual vanishes there while the
#: frames differ as much as the type lets them: a lever for the slider, turned axes...).
TYPES = {
    "point": ({}, pin.SE3(rot([0.3, -1, 0.2], 0.7), np.zeros(3))),
    "planar_point": ({"normal": np.array([0.3, -0.2, 0.9])}, None),  # offset along normal
    "universal": ({"axis_a": np.array([1.0, 0.0, 0.0]), "axis_b": np.array([0.0, 1.0, 0.0])},
                  pin.SE3(rot([1, 0, 0], 0.4) @ rot([0, 1, 0], -0.3), np.zeros(3))),
    "revolute": ({}, pin.SE3(rot([0, 0, 1], 0.8), np.zeros(3))),
    "prismatic": ({"axis": np.array([0.2, 0.5, -0.8])}, "slide"),
    "frame": ({}, pin.SE3.Identity()),
}


def two_chain_model():
    """A 6-joint arm (frame B on its last body) and a 2-joint arm (frame A on its tip):
    8 joints between the frames, both frames moving, so that every type has full rank."""
    model = pin.buildSampleModelManipulator()
    j1 = model.addJoint(0, pin.JointModelRY(), pin.SE3(np.eye(3), np.array([0.2, -0.1, 0.3])),
                        "extra1")
    model.appendBodyToJoint(j1, pin.Inertia.Random(), pin.SE3.Identity())
    j2 = model.addJoint(j1, pin.JointModelRX(), pin.SE3(np.eye(3), np.array([0.0, 0.15, 0.0])),
                        "extra2")
    model.appendBodyToJoint(j2, pin.Inertia.Random(), pin.SE3.Identity())
    return model, j2


def closed_pair(kind, seed=0, *, coincident=False):
    """(model, data, q0, closure) with the closure's frames assembled at q0 (at the same
    point when ``coincident``)."""
    rng = np.random.default_rng(seed)
    fields, offset = TYPES[kind]
    model, ja = two_chain_model()
    data = model.createData()
    q0 = pin.randomConfiguration(model, -np.ones(model.nq), np.ones(model.nq))
    pin.forwardKinematics(model, data, q0)
    Ma = pin.SE3(rot(rng.normal(size=3), 1.0), rng.normal(size=3) * 0.1)
    model.addFrame(pin.Frame("fa", ja, 0, Ma, pin.FrameType.OP_FRAME))
    oMa = data.oMi[ja] * Ma
    if offset is None:  # planar_point: B off the plane, along its normal
        n = fields["normal"] / np.linalg.norm(fields["normal"])
        oMb = pin.SE3(rot(rng.normal(size=3), 0.5), oMa.translation + (not coincident) * 0.07 * n)
    elif isinstance(offset, str):  # prismatic: B slid along A's axis
        u = fields["axis"] / np.linalg.norm(fields["axis"])
        oMb = oMa * pin.SE3(np.eye(3), 0.09 * u)
    else:
        oMb = oMa * offset
    model.addFrame(pin.Frame("fb", 6, 0, data.oMi[6].inverse() * oMb, pin.FrameType.OP_FRAME))
    c = make_closure(kind, model, name="L", frame_a="fa", frame_b="fb", **fields)
    return model, model.createData(), q0, c


def evaluate(model, data, closure, q, v=None):
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    r, K = closure.residual(data), closure.jacobian(model, data)
    g = None
    if v is not None:
        pin.forwardKinematics(model, data, q, v, np.zeros(model.nv))
        pin.updateFramePlacements(model, data)
        g = closure.drift(model, data)
    return r, K, g


def test_every_declarable_type_is_tested():
    assert set(TYPES) == set(CLOSURE_TYPES) - {"subspace"}  # subspace: test_gepetto.py


@pytest.mark.parametrize("kind", sorted(TYPES))
def test_closure_derivatives(kind):
    """K against central differences of phi (h = 1e-6, so differences are good to about
    1e-10 relative) and gamma against differences of K along v, at the assembly."""
    model, data, q0, c = closed_pair(kind)
    r0, K, _ = evaluate(model, data, c, q0)
    assert r0.shape == (c.rows,) == (c.ROWS,) and K.shape == (c.rows, model.nv)
    assert np.abs(r0).max() < 1e-12  # the frames are assembled at q0
    assert np.linalg.matrix_rank(K, tol=1e-9) == c.rows  # full row rank on the manifold
    h = 1e-6
    for _ in range(3):
        dq = RNG.normal(size=model.nv)
        rp, _, _ = evaluate(model, data, c, pin.integrate(model, q0, h * dq))
        rm, _, _ = evaluate(model, data, c, pin.integrate(model, q0, -h * dq))
        fd = (rp - rm) / (2 * h)
        assert np.abs(fd - K @ dq).max() < 1e-8 * max(1.0, np.abs(K @ dq).max())
    # drift: gamma = d/dt (K(q(t))) v along q(t) = q0 + t v, for any v
    v = RNG.normal(size=model.nv)
    _, _, g = evaluate(model, data, c, q0, v)
    _, Kp, _ = evaluate(model, data, c, pin.integrate(model, q0, h * v))
    _, Km, _ = evaluate(model, data, c, pin.integrate(model, q0, -h * v))
    fd = (Kp - Km) @ v / (2 * h)
    assert np.abs(fd - g).max() < 1e-6 * max(1.0, np.abs(g).max())


@pytest.mark.parametrize("kind", sorted(TYPES))
def test_wrench_map_is_the_dual_of_the_jacobian(kind):
    """Virtual power: K^T lam equals the loop wrench W lam applied on body a and its
    opposite on body b, both about frame A's origin (body b's Jacobian shifted there).

    planar_point is tested with coincident origins: its wrench map is the in-plane
    force at the common point (see docs/design.md on out-of-plane offsets)."""
    model, data, q0, c = closed_pair(kind, coincident=kind == "planar_point")
    _, K, _ = evaluate(model, data, c, q0)
    lam = RNG.normal(size=c.rows)
    w = c.wrench_map(data) @ lam  # (force, torque about frame A's origin), world axes
    Ja = pin.getFrameJacobian(model, data, c.frame_a_id, LWA)
    Jb = pin.getFrameJacobian(model, data, c.frame_b_id, LWA)
    d = data.oMf[c.frame_a_id].translation - data.oMf[c.frame_b_id].translation
    Jb_at_a = Jb.copy()
    Jb_at_a[:3] -= pin.skew(d) @ Jb[3:]  # v_b(p_a) = v_b(p_b) + w_b x (p_a - p_b)
    assert np.allclose((Ja - Jb_at_a).T @ w, K.T @ lam, rtol=0, atol=1e-12)


def test_universal_allows_exactly_its_two_rotations():
    """The rows' null space: frame B may turn relative to A about u_a and w_b, not about
    u_a x w_b, and not translate."""
    model, data, q0, c = closed_pair("universal")
    _, K, _ = evaluate(model, data, c, q0)
    ua = data.oMf[c.frame_a_id].rotation @ c.axis_a
    wb = data.oMf[c.frame_b_id].rotation @ c.axis_b
    assert abs(ua @ wb) < 1e-12
    dJ = (pin.getFrameJacobian(model, data, c.frame_b_id, LWA)
          - pin.getFrameJacobian(model, data, c.frame_a_id, LWA))  # frames coincide
    for xi, free in [(np.r_[0, 0, 0, ua], True), (np.r_[0, 0, 0, wb], True),
                     (np.r_[0, 0, 0, np.cross(ua, wb)], False), (np.r_[1.0, 0, 0, 0, 0, 0], False)]:
        dq = np.linalg.lstsq(dJ, xi, rcond=None)[0]  # B moves by xi relative to A
        assert np.allclose(dJ @ dq, xi, atol=1e-12)
        assert (np.abs(K @ dq).max() < 1e-10) == free


def test_prismatic_slides_and_locks_the_rest():
    """B's origin may move along A's axis relative to body a (at that point), nothing else;
    the slide coordinate's rate is that relative velocity."""
    model, data, q0, c = closed_pair("prismatic")
    _, K, _ = evaluate(model, data, c, q0)
    Ja = pin.getFrameJacobian(model, data, c.frame_a_id, LWA)
    Jb = pin.getFrameJacobian(model, data, c.frame_b_id, LWA)
    ua = data.oMf[c.frame_a_id].rotation @ c.axis
    d = data.oMf[c.frame_a_id].translation - data.oMf[c.frame_b_id].translation
    assert np.allclose(np.cross(d, ua), 0, atol=1e-12) and np.linalg.norm(d) > 0.05
    Ja_at_b = Ja.copy()
    Ja_at_b[:3] += pin.skew(d) @ Ja[3:]  # v_a(p_b) = v_a(p_a) + w_a x (p_b - p_a)
    dJ = Jb - Ja_at_b
    fb = FrameSampler([c.frame_a_id, c.frame_b_id], rotations=True,
                      angular_velocity=False).sample_positions(model, data, q0[None])
    s, Js, _ = c.slide_batch(fb, jacobian=True)
    assert s[0] == pytest.approx(0.09, abs=1e-12)  # the slide the fixture set
    other = np.cross(ua, [1.0, 2.0, 3.0])
    for xi, free in [(np.r_[ua, 0, 0, 0], True), (np.r_[other, 0, 0, 0], False),
                     (np.r_[0, 0, 0, ua], False), (np.r_[0, 0, 0, other], False)]:
        dq = np.linalg.lstsq(dJ, xi, rcond=None)[0]
        assert np.allclose(dJ @ dq, xi, atol=1e-12)
        assert (np.abs(K @ dq).max() < 1e-10) == free
        assert Js[0] @ dq == pytest.approx(xi[:3] @ ua, abs=1e-10)


# -- the one-configuration fast path -----------------------------------------------------
def test_fast_path_equals_the_vectorised_mathematics():
    """A stack with every type (several sharing frames, in mixed order): phi, K and gamma
    read from pin.Data (one selector product for the point-like types, the others' own
    batch methods) equal the stacked batch methods, away from the manifold too."""
    model, _, _, _ = closed_pair("prismatic")
    fields = {k: v for k, (v, _) in TYPES.items()}
    kinds = ["prismatic", "point", "frame", "universal", "planar_point", "revolute", "point"]
    stack = [make_closure(kind, model, name=f"L{i}", frame_a=["fa", "fb"][i % 2],
                          frame_b=["fb", "fa"][i % 2], **fields[kind])
             for i, kind in enumerate(kinds)]
    loops = LoopConstraints(stack)
    data = model.createData()
    sampler = FrameSampler(loops.frame_ids, rotations=True, angular_velocity=True,
                           linear_velocity=True)
    rng = np.random.default_rng(3)
    # the batch methods' Python mathematics (on the compiled kernels the stack is C++,
    # src/closures.cpp, held equal to it by tests/test_closure_kernels.py)
    from parallel_dyn import kernels
    old = kernels.use("python")
    try:
        _fast_path_checks(model, loops, data, sampler, rng)
    finally:
        kernels.use(old)


def _fast_path_checks(model, loops, data, sampler, rng):
    for _ in range(3):
        q = pin.randomConfiguration(model, -np.ones(model.nq), np.ones(model.nq))
        v = rng.normal(size=model.nv)
        fb = sampler.sample_positions(model, data, q[None])
        sampler.sample_accelerations(model, data, q[None], v[None], fb)
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        assert np.abs(loops.residual_batch(fb)[0]).max() > 1e-2  # away from the manifold
        assert np.allclose(loops.residual(data), loops.residual_batch(fb)[0], rtol=0, atol=1e-15)
        assert np.allclose(loops.jacobian(model, data), loops.jacobian_batch(fb)[0], rtol=0,
                           atol=1e-14)
        work = loops.workspace(model.nv)  # the simulator's scratch arrays: the same numbers
        assert np.array_equal(loops.jacobian(model, data, work=work), loops.jacobian(model, data))
        pin.forwardKinematics(model, data, q, v, np.zeros(model.nv))
        pin.updateFramePlacements(model, data)
        assert np.allclose(loops.drift(model, data), loops.drift_batch(fb)[0], rtol=0, atol=1e-13)
        assert np.array_equal(loops.drift(model, data, work=work), loops.drift(model, data))


@pytest.mark.parametrize("name", ["3rrr", "delta"])
def test_fast_path_derivatives_on_library_robots(name):
    """The path the simulator and the solvers use, against central differences of itself."""
    robot = load_robot(name)
    model, data = robot.model, robot.data
    rng = np.random.default_rng(2)
    q = pin.randomConfiguration(model, -np.ones(model.nq), np.ones(model.nq))
    update_kinematics(robot, q)
    K = robot.loops.jacobian(model, data)
    h = 1e-6
    dq = rng.normal(size=model.nv)
    update_kinematics(robot, pin.integrate(model, q, h * dq))
    rp = robot.loops.residual(data)
    update_kinematics(robot, pin.integrate(model, q, -h * dq))
    rm = robot.loops.residual(data)
    assert np.abs((rp - rm) / (2 * h) - K @ dq).max() < 1e-8 * max(1.0, np.abs(K @ dq).max())
    v = rng.normal(size=model.nv)
    update_motion(robot, q, v)
    g = robot.loops.drift(model, data)
    update_kinematics(robot, pin.integrate(model, q, h * v))
    Kp = robot.loops.jacobian(model, data)
    update_kinematics(robot, pin.integrate(model, q, -h * v))
    Km = robot.loops.jacobian(model, data)
    assert np.abs((Kp - Km) @ v / (2 * h) - g).max() < 1e-6 * max(1.0, np.abs(g).max())


# -- registry and robot.yaml fields ------------------------------------------------------
def test_unknown_type_lists_the_valid_ones():
    with pytest.raises(UnknownNameError, match="unknown closure type 'hinge'") as err:
        closure_type("hinge")
    assert all(k in str(err.value) for k in CLOSURE_TYPES)


@pytest.mark.parametrize("kind,spec,message", [
    ("universal", {"axis_a": [1, 0, 0]}, "a universal closure needs 'axis_b'"),
    ("universal", {"axis_a": [0, 0, 0], "axis_b": [0, 1, 0]}, "'axis_a' must be a non-zero 3-vector"),
    ("prismatic", {"axis": [1, 2]}, "'axis' must be a non-zero 3-vector"),
    ("planar_point", {"normal": "up"}, "'normal' must be a non-zero 3-vector"),
    ("subspace", {"of": "point", "basis": [[1, 0, 0], [1, 0, 0]]}, "must be orthonormal"),
    ("subspace", {"of": "ball", "basis": [[1, 0, 0]]}, "needs 'of: point' or 'of: frame'"),
])
def test_from_spec_names_the_bad_field(kind, spec, message):
    frames = ClosureFrames("L", "fa", "fb", 1, 2, 1, 2)
    closure, problems = closure_type(kind).from_spec(spec, frames)
    assert closure is None and len(problems) == 1
    assert problems[0].startswith("loop 'L': ") and message in problems[0]


def test_from_spec_defaults():
    frames = ClosureFrames("L", "fa", "fb", 1, 2, 1, 2)
    c, problems = closure_type("prismatic").from_spec({}, frames)
    assert not problems and np.allclose(c.axis, [0, 0, 1]) and c.rows == 5
    c, problems = closure_type("universal").from_spec({"axis_a": [0, 0, 2], "axis_b": [3, 0, 0]},
                                                      frames)
    assert not problems and np.allclose(c.axis_a, [0, 0, 1]) and np.allclose(c.axis_b, [1, 0, 0])
    c, problems = closure_type("subspace").from_spec(
        {"of": "frame", "basis": [[1, 0, 0, 0, 0, 0], [0, 0, 0, 0, 0, 1]]}, frames)
    assert not problems and c.rows == 2 and c.basis.shape == (6, 2)


def test_capabilities_not_names():
    """What the engines ask: the point-like types may become a 3-D point, every type has
    MuJoCo equalities (subspace: its full point or weld, a revolute cut two connects),
    and the frame batch needs follow the type."""
    as_point = {k for k, cls in CLOSURE_TYPES.items() if cls.as_point}
    assert as_point == {"point", "planar_point"}
    model, _, _, c = closed_pair("prismatic")
    assert c.needs_linear_velocity and c.needs_angular_velocity and c.needs_rotations
    for kind in TYPES:
        _, _, _, c = closed_pair(kind)
        assert c.mujoco_equalities(lever=0.1)
    sub = make_closure("subspace", model, name="S", frame_a="fa", frame_b="fb",
                       basis=np.eye(3), parent_kind="point")
    assert sub.mujoco_equalities(lever=0.1) == [Connect()]
    weld = make_closure("subspace", model, name="W", frame_a="fa", frame_b="fb",
                        basis=np.eye(6)[:, :5], parent_kind="frame")
    assert weld.mujoco_equalities(lever=0.1) == [Weld()]
    weld.free_axis = np.array([0.0, 0.0, 1.0])
    assert weld.mujoco_equalities(lever=0.1) == [Connect(), Connect((0, 0, 0.1), (0, 0, 0.1))]
