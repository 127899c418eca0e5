"""docs/design.md's "Where a newcomer adds", row by row: each test adds a toy extension
from inside the test, in one place (registered here, removed after), and runs it
through the command line (``cli.main([...])`` in this process) and the pipeline; the
numbers are checked against an independent derivation.

- an objective: one ``@objective`` function (dynamics/objectives.py's registry);
- a robot family: one ``Generator`` entry (model/generators/registry.py), which
  ``generate``, bench suites and design studies all read;
- an importer: one ``Importer`` entry (importers/registry.py), which the loader (by
  robot.yaml key and by file ending) and the catalog (kind, order) read;
- a closure type: one ``LoopClosure`` subclass and its registry line
  (model/closures/registry.py), which robot.yaml, the pipeline, the compiled kernels
  (through its ``compiled_form``) and the controller read.
"""
from __future__ import annotations

import csv
import json
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import yaml

from parallel_dyn import cli
from parallel_dyn.dynamics import objectives
from parallel_dyn.dynamics.controller import InverseDynamicsController
from parallel_dyn.dynamics.pipeline import inverse_dynamics
from parallel_dyn.importers import load_robot, native
from parallel_dyn.importers import registry as importers
from parallel_dyn.importers.search_path import robots_dir
from parallel_dyn.kinematics.motions import resolve_trajectory
from parallel_dyn.model.generators import planar
from parallel_dyn.model.generators import registry as generators
from parallel_dyn.tolerances import RANK_TOL, numerical_rank
from parallel_dyn.trajectories.base import reference_spiral

REL = 1e-9


def _table(path: Path) -> tuple[list[str], np.ndarray]:
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array(rows[1:], dtype=float)


def _close(a, b, rel=REL, what=""):
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert a.shape == b.shape, what
    assert np.abs(a - b).max() <= rel * max(np.abs(b).max(), 1e-300), what


# -- an objective --------------------------------------------------------------------------
TOY_OBJECTIVE = "toy-weighted-norm"


def _weights(na: int) -> np.ndarray:
    return np.arange(1.0, na + 1.0)


@pytest.fixture
def toy_objective(monkeypatch):
    """One decorated function: min sum_i i * tau_i^2 on redundant sets; no C++ code."""
    monkeypatch.setattr(objectives, "OBJECTIVE_TYPES", dict(objectives.OBJECTIVE_TYPES))

    @objectives.objective(TOY_OBJECTIVE, needs_redundancy=True)
    def weighted(dyn, passive_joints=()):
        """Least sum of i * tau_i^2 (a test objective)."""
        n, _, na = dyn.N.shape
        H = np.broadcast_to(np.diag(_weights(na)), (n, na, na)).copy()
        return H, np.zeros((n, na)), {"weights": "i"}
    return TOY_OBJECTIVE


def test_a_new_objective_runs_through_the_cli_info_controller_and_pipeline(
        toy_objective, rrr, tmp_path, capsys):
    out = tmp_path / "id"
    assert cli.main(["inverse-dynamics", "3rrr", "--trajectory", "spiral", "--distribution",
                     toy_objective, "--no-plots", "-o", str(out)]) == 0
    header, table = _table(out / "torques.csv")
    assert header == ["t", "A1", "A2", "A3"]  # the redundant set: it needs redundancy
    # a second derivation: the weighted minimum-norm solution of N tau = r (Lagrange),
    # tau = W^-1 N^T (N W^-1 N^T)^-1 r, from the dynamics of another objective's run
    res = inverse_dynamics(rrr, reference_spiral(1000), "min-norm")
    winv = 1.0 / _weights(3)
    N, r = res.dynamics.N, res.dynamics.r
    NW = N * winv[None, None, :]
    lam = np.linalg.solve(np.einsum("kda,kea->kde", NW, N), r[..., None])[..., 0]
    expected = np.einsum("kda,kd->ka", NW, lam)
    _close(table[:, 1:], expected, what="toy objective's torques")
    assert not np.allclose(expected, res.tau)  # it is another optimum than min-norm's
    # info lists it for the redundant set only (it declares needs_redundancy)
    capsys.readouterr()
    assert cli.main(["info", "3rrr", "--no-reach", "--json"]) == 0
    sets = {s["name"]: s["objectives"] for s in json.loads(capsys.readouterr().out)["actuation_sets"]}
    assert toy_objective in sets["redundant"] and toy_objective not in sets["non_redundant"]
    # the controller asks the entry: no controller code, so the Python path, same torques
    ctl = InverseDynamicsController(rrr, toy_objective)
    assert ctl.backend == "python"
    traj = reference_spiral(1000)
    ctl.reset(res.motion.q[99])
    tau, _ = ctl(traj.x[100], traj.x_dot[100], traj.x_ddot[100])
    _close(tau, expected[100], what="controller, toy objective")
    # the bench's naive baseline is a second derivation of its own objectives: it says
    # it has no form of this one (a bench row records the error) rather than guessing
    from parallel_dyn.errors import DistributionError
    from parallel_dyn.studies.bench.baseline import naive_inverse_dynamics
    with pytest.raises(DistributionError, match=f"no form of the objective '{toy_objective}'"):
        naive_inverse_dynamics(rrr, reference_spiral(5), toy_objective, "redundant")


def test_an_objective_left_out_is_gone_again():
    """The fixture's registration did not leak: the registry is the built-in one."""
    from parallel_dyn.dynamics.distribution import OBJECTIVES
    assert TOY_OBJECTIVE not in OBJECTIVES and TOY_OBJECTIVE not in objectives.OBJECTIVE_TYPES


# -- a robot family --------------------------------------------------------------------------
@dataclass(frozen=True)
class SymmetricFiveBar:
    """A 5-bar parametrised by its base span and one link length (both links)."""

    span: float = 0.2   # distance between the two base pivots [m]
    link: float = 0.25  # proximal and distal link length [m]

    def five_bar(self) -> planar.FiveBarParameters:
        return planar.FiveBarParameters(pivots=((-self.span / 2, 0.0), (self.span / 2, 0.0)),
                                        l1=self.link, l2=self.link)


@pytest.fixture
def toy_family(monkeypatch):
    """One Generator entry: generate, bench suites and design studies all see it."""
    monkeypatch.setitem(generators.GENERATORS, "toy_5bar", generators.Generator(
        "toy_5bar", "symmetric 5-bar (span, link)", SymmetricFiveBar,
        writer=lambda folder, p: planar.write_five_bar(folder, p.five_bar()),
        urdf=lambda p: planar.five_bar_urdf(p.five_bar()),
        spec=lambda p: planar.five_bar_yaml(p.five_bar()), aliases=("sym5bar",)))
    return "toy_5bar"


def _pivot_distance(robot) -> float:
    placements = [robot.model.jointPlacements[robot.joint_id(j)].translation
                  for j in robot.actuation()]
    return float(np.linalg.norm(placements[0] - placements[1]))


def _peak(robot, text: str, objective: str = "non-redundant") -> float:
    return float(np.abs(inverse_dynamics(robot, resolve_trajectory(robot, text), objective).tau).max())


def test_a_new_family_serves_generate_bench_and_design(toy_family, tmp_path):
    # generate: the family's parameters by --set; the written robot has that geometry
    folder = tmp_path / "gen"
    assert cli.main(["generate", toy_family, "-o", str(folder), "--set", "span=0.18"]) == 0
    robot = load_robot(folder)
    assert _pivot_distance(robot) == pytest.approx(0.18, rel=1e-12)
    text = "circle:radius=0.01,samples=30"
    # a bench suite names it (and its alias) as a generator
    suite = tmp_path / "suite.yaml"
    suite.write_text(yaml.safe_dump({
        "schema": 1, "name": "toy", "trajectories": ["circle:radius=0.01"], "samples": 30,
        "distributions": ["non-redundant"], "actuation": "default",
        "robots": [{"generator": toy_family, "params": {"span": 0.18}, "name": "toy"},
                   {"generator": "sym5bar", "params": {"link": 0.24}, "name": "toy_alias"}]}))
    bench = tmp_path / "bench"
    assert cli.main(["bench", str(suite), "-o", str(bench), "--workers", "1", "--no-report",
                     "--no-timing"]) == 0
    rows = {r["robot"]: r for r in json.loads((bench / "results.json").read_text())["runs"]}
    assert {k: r["status"] for k, r in rows.items()} == {"toy": "ok", "toy_alias": "ok"}
    assert rows["toy"]["effort_peak"] == pytest.approx(_peak(robot, text), rel=REL)
    alias_robot = load_robot(planar.write_five_bar(tmp_path / "alias",
                                                   SymmetricFiveBar(link=0.24).five_bar()))
    assert rows["toy_alias"]["effort_peak"] == pytest.approx(_peak(alias_robot, text), rel=REL)
    # a design study: a family with no design entry gets the defaults (its float fields)
    study = tmp_path / "study.yaml"
    study.write_text(yaml.safe_dump({
        "schema": 1, "name": "toy", "family": toy_family,
        "parameters": {"vary": {"span": {"relative": 0.1}}, "fixed": {"link": 0.24}},
        "motion": {"trajectory": text}, "distribution": "non-redundant",
        "objectives": ["peak_torque"], "search": {"method": "random", "samples": 2, "seed": 1}}))
    out = tmp_path / "design"
    assert cli.main(["design", str(study), "-o", str(out), "--workers", "1", "--no-report"]) == 0
    records = [json.loads(line) for line in (out / "designs.jsonl").read_text().splitlines()]
    assert len(records) == 3 and all(r["status"] == "feasible" for r in records)
    for r in records:  # each design's value, from the folder its parameters write
        p = SymmetricFiveBar(span=r["parameters"]["span"], link=0.24)
        design = load_robot(planar.write_five_bar(tmp_path / f"d{r['id']}", p.five_bar()))
        assert _pivot_distance(design) == pytest.approx(p.span, rel=1e-12)
        assert r["objectives"]["peak_torque"] == pytest.approx(_peak(design, text), rel=REL)


def test_a_family_left_out_is_gone_again():
    from parallel_dyn.studies.design.families import find_family
    assert "toy_5bar" not in generators.GENERATORS and find_family("toy_5bar") is None
    assert generators.get_generator("five_bar").name == "5bar"  # the bench suites' spelling


# -- an importer -----------------------------------------------------------------------------
def _read_json_folder(folder: Path, spec: dict):
    """The toy format: robot.yaml says ``json_robot: FILE``, FILE is the schema-1
    description as JSON beside the URDF."""
    data = json.loads((Path(folder) / spec["json_robot"]).read_text())
    model = native.build_tree_model(Path(folder) / data.get("urdf", "robot.urdf"))
    return native.robot_from_spec(data, model, source=str(folder), folder=Path(folder))


def _read_json_file(path: Path):
    return _read_json_folder(path.parent, {"json_robot": path.name})


@pytest.fixture
def toy_importer(monkeypatch, tmp_path):
    """One Importer entry; a robot folder of that format on the search path."""
    monkeypatch.setitem(importers.IMPORTERS, "json", importers.Importer(
        "json", "json_robot", _read_json_folder, catalog_order=5, suffixes=(".robotjson",),
        read_file=_read_json_file))
    folder = tmp_path / "robots" / "toy_json"
    folder.mkdir(parents=True)
    shutil.copy(robots_dir() / "3rrr" / "robot.urdf", folder / "robot.urdf")
    spec = yaml.safe_load((robots_dir() / "3rrr" / "robot.yaml").read_text())
    (folder / "robot.robotjson").write_text(json.dumps({**spec, "name": "toy_json"}))
    (folder / "robot.yaml").write_text("json_robot: robot.robotjson\n")
    monkeypatch.setenv("PARALLEL_DYN_ROBOTS", str(tmp_path / "robots"))
    return folder


def test_a_new_importer_is_loaded_listed_and_run(toy_importer, tmp_path):
    from parallel_dyn.importers.catalog import entries
    listing = entries()  # what `parallel-dyn list` lists (without loading every robot)
    kinds = [e.kind for e in listing]
    assert kinds[[e.name for e in listing].index("toy_json")] == "json"
    ranks = [importers.catalog_rank(k) for k in kinds]
    assert ranks == sorted(ranks)  # by catalog_order: builtin, json, mjcf, sdf, gepetto
    # by name (folder + robot.yaml key), and by file ending, the same robot as the 3-RRR
    for source in ("toy_json", str(toy_importer / "robot.robotjson")):
        robot = load_robot(source)
        assert robot.name == "toy_json" and robot.meta["limit_sources"] == \
            load_robot("3rrr").meta["limit_sources"]
    for name in ("3rrr", "toy_json"):
        assert cli.main(["inverse-dynamics", name, "--trajectory", "spiral:samples=200",
                         "--distribution", "min-force", "--no-plots",
                         "-o", str(tmp_path / name)]) == 0
    ref, toy = _table(tmp_path / "3rrr" / "torques.csv"), _table(tmp_path / "toy_json" / "torques.csv")
    assert ref[0] == toy[0]
    _close(toy[1], ref[1], 1e-12, "the 3-RRR read by the toy importer")


def test_an_importer_left_out_is_gone_again():
    assert "json" not in importers.IMPORTERS
    with pytest.raises(Exception, match="catalog kind"):
        importers.catalog_rank("json")


# -- a closure type --------------------------------------------------------------------------
from parallel_dyn.model.closures import registry as closures  # noqa: E402
from parallel_dyn.model.closures.base import LoopClosure  # noqa: E402

_XY = np.array([[1.0, 0, 0, 0, 0, 0], [0, 1.0, 0, 0, 0, 0]])


class ToyXYClosure(LoopClosure):
    """Test type ``toy_xy``: the x and y components of the two origins coincide (2 rows,
    a constant selector: the base class derives residual, Jacobian, drift and wrench
    map from it); the compiled kernels know it as their planar-point code with the
    world xy basis."""

    type_name = "toy_xy"
    ROWS = 2
    linear_residual = True
    mujoco_note = "a test type"

    @property
    def selector(self):
        return _XY

    def compiled_form(self):
        return 0, _XY[:, :3].T, 0, None


class ToyXYPythonClosure(ToyXYClosure):
    """The same rows with no compiled form (a type added without C++)."""

    type_name = "toy_xy_python"

    def compiled_form(self):
        return None


@pytest.fixture
def toy_closures(monkeypatch, tmp_path):
    """Two registry lines; the 3-RRR's folder with its planar_point loops written as each
    toy type (a search path of two robots)."""
    for cls in (ToyXYClosure, ToyXYPythonClosure):
        monkeypatch.setitem(closures.CLOSURE_TYPES, cls.type_name, cls)
    from parallel_dyn import kernels
    if kernels.BACKEND == "compiled":
        from parallel_dyn.kernels import compiled
        monkeypatch.setattr(compiled, "_reported", set())
    spec = yaml.safe_load((robots_dir() / "3rrr" / "robot.yaml").read_text())
    for kind in ("toy_xy", "toy_xy_python"):
        folder = tmp_path / "robots" / kind
        folder.mkdir(parents=True)
        shutil.copy(robots_dir() / "3rrr" / "robot.urdf", folder / "robot.urdf")
        loops = [{"name": lp["name"], "frame_a": lp["frame_a"], "frame_b": lp["frame_b"],
                  "type": kind} for lp in spec["loops"]]
        assert all(lp["type"] == "planar_point" and lp.get("normal", [0, 0, 1]) == [0, 0, 1]
                   for lp in spec["loops"])  # the toy's plane is the 3-RRR's
        (folder / "robot.yaml").write_text(yaml.safe_dump({**spec, "name": kind, "loops": loops}))
    monkeypatch.setenv("PARALLEL_DYN_ROBOTS", str(tmp_path / "robots"))
    return tmp_path / "robots"


def test_a_new_closure_type_runs_through_the_cli_kernels_and_controller(toy_closures, tmp_path):
    import warnings

    from parallel_dyn import kernels
    compiled_kernels = kernels.BACKEND == "compiled"
    ref = inverse_dynamics(load_robot("3rrr"), reference_spiral(200), "min-force")
    for kind, has_form in (("toy_xy", True), ("toy_xy_python", False)):
        with warnings.catch_warnings(record=True) as seen:
            warnings.simplefilter("always")
            robot = load_robot(kind)
            assert [type(c) for c in robot.loops.closures] == [closures.CLOSURE_TYPES[kind]] * 3
            assert cli.main(["inverse-dynamics", kind, "--trajectory", "spiral:samples=200",
                             "--distribution", "min-force", "--no-plots",
                             "-o", str(tmp_path / kind)]) == 0
            ctl = InverseDynamicsController(robot, "min-force")
        header, table = _table(tmp_path / kind / "torques.csv")
        assert header == ["t", "A1", "A2", "A3"]
        # the same constraint as the 3-RRR's planar_point loops (that robot's torques are
        # held to an independent Newton-Euler derivation in test_paper_reference.py)
        _close(table[:, 1:], ref.tau, 1e-10, f"{kind}: torques")
        said = [w for w in seen if issubclass(w.category, kernels.KernelsWarning)]
        if compiled_kernels:
            from parallel_dyn.kernels import compiled
            spec = compiled.closure_spec(robot.loops)
            assert (spec is not None) == has_form
            assert ctl.backend == ("compiled" if has_form else "python")
            # said once (per type, not per call), naming the type, when it has no form
            assert len(said) == (0 if has_form else 1), [str(w.message) for w in said]
            if not has_form:
                assert "toy_xy_python" in str(said[0].message)
        traj = reference_spiral(200)
        ctl.reset(ref.motion.q[49])
        tau, _ = ctl(traj.x[50], traj.x_dot[50], traj.x_ddot[50])
        _close(tau, ref.tau[50], 1e-10, f"{kind}: controller")


def test_a_closure_type_left_out_is_gone_again():
    from parallel_dyn.errors import UnknownNameError
    assert "toy_xy" not in closures.CLOSURE_TYPES
    with pytest.raises(UnknownNameError, match="toy_xy"):
        closures.closure_type("toy_xy")


# -- one loader, one rank test ----------------------------------------------------------------
def test_a_design_in_memory_is_the_folder_the_generator_writes(tmp_path):
    """studies.design.evaluate builds in memory through native.robot_from_spec: the
    same robot (limit sources included) as loading the written folder."""
    from parallel_dyn.studies.design.evaluate import robot_from_description
    p = planar.PlanarRRRParameters(l1=0.26)
    mem = robot_from_description(planar.planar_rrr_urdf(p), planar.planar_rrr_yaml(p))
    disk = load_robot(planar.write_planar_rrr(tmp_path / "r", p))
    assert mem.meta["limit_sources"] == disk.meta["limit_sources"]
    assert (mem.actuation_sets, mem.limits) == (disk.actuation_sets, disk.limits)
    traj = reference_spiral(50)
    _close(inverse_dynamics(mem, traj, "min-force").tau, inverse_dynamics(disk, traj, "min-force").tau,
           1e-12, "in memory vs folder")


def test_numerical_rank_agrees_with_numpy():
    """The one rank test against numpy.linalg.matrix_rank with the same threshold."""
    rng = np.random.default_rng(3)
    for rank in range(0, 5):
        A = rng.standard_normal((6, rank)) @ rng.standard_normal((rank, 5)) if rank else \
            np.zeros((6, 5))
        s = np.linalg.svd(A, compute_uv=False)
        assert numerical_rank(s) == np.linalg.matrix_rank(A, tol=RANK_TOL * max(s.max(), 1e-300))
        assert numerical_rank(s) == rank
    assert numerical_rank(np.array([1e-3, 1e-13]), 1.0) == 1  # an absolute scale
    assert numerical_rank(np.zeros(0)) == 0
