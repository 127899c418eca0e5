"""Design studies (in-process): manifest validation, objectives against the pipeline and
the CLI, the optimiser against the paper's geometry, resume, Pareto front."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from parallel_dyn.cli import main
from parallel_dyn.dynamics.pipeline import inverse_dynamics
from parallel_dyn.importers.native import load_robot
from parallel_dyn.kinematics import singularity
from parallel_dyn.kinematics.solvers import track
from parallel_dyn.studies.design import StudyError, load_study, run_study
from parallel_dyn.studies.design.evaluate import design_trajectory, evaluate_design, prepared
from parallel_dyn.studies.design.families import FAMILIES, Family, register_family
from parallel_dyn.studies.design.objectives import (conditioning_along, dynamic_objective,
                                                     dynamic_objectives, min_type_II_along,
                                                     type_II_along, type_II_lower_bound)
from parallel_dyn.studies.design.table import choose, pareto_mask
from parallel_dyn.trajectories.base import reference_spiral


def small_study(**changes) -> dict:
    """The worked example made small: 100-sample spiral, a few NSGA-II generations."""
    d = {
        "schema": 1, "name": "small", "family": "3rrr",
        "parameters": {"vary": {"pivot_radius": {"relative": 0.3}, "l1": {"relative": 0.3},
                                "l2": {"relative": 0.3}}},
        "working_mode": "paper",
        "motion": {"trajectory": {"type": "spiral", "samples": 100}},
        "distribution": "min-force",
        "objectives": ["peak_torque", "peak_passive_force"],
        "constraints": {"reachable": True, "type_II": {"min": 0.07}},
        "search": {"method": "nsga2", "population": 8, "generations": 4, "seed": 1},
        "report": {"best": 2, "workspace_resolution": 7},
    }
    d.update(changes)
    return d


# -- the manifest ------------------------------------------------------------------------
def test_bad_study_lists_every_problem():
    bad = small_study(
        parameters={"vary": {"l1": [0.3, 0.2], "l3": [0.1, 0.2], "pivot_radius": [-0.1, 0.3],
                             "l2": {"relative": 0.3}},
                    "fixed": {"section": -1e-5}},
        objectives=["peak_torque", "peak_jerk", {"name": "rms_torque", "mode": "min-speed"}],
        constraints={"type_II": {"min": 2}, "stiffness": {"min": 1}},
        search={"method": "annealing"})
    with pytest.raises(StudyError) as err:
        load_study(bad)
    text = "\n".join(err.value.problems)
    for piece in ("l1: bounds out of order", "unknown parameter 'l3'",
                  "'pivot_radius' is a length [m] and must be positive",
                  "'section' is a value [m^2] and must be positive",
                  "unknown objective 'peak_jerk'", "'min-speed'",
                  "type_II.min must be a number in (0, 1)", "unknown key(s) ['stiffness']",
                  "unknown search method 'annealing'"):
        assert piece in text, piece
    assert len(err.value.problems) >= 9


def test_unknown_family_and_what_a_family_cannot_compute():
    with pytest.raises(StudyError, match="unknown robot family 'hexapod'.*valid families: .*3rrr"):
        load_study(small_study(family="hexapod"))
    # the 5-bar has no redundant actuation: min-force torques are not its to compute
    five = small_study(family="5bar", parameters={"vary": {"l1": [0.18, 0.22]}},
                       working_mode=None, distribution="non-redundant",
                       objectives=[{"name": "peak_torque", "mode": "min-force"}], constraints={})
    with pytest.raises(StudyError, match="cannot compute the distribution 'min-force'"):
        load_study(five)
    # a family registered with fewer objectives refuses the others
    register_family(Family(name="3rrr_no_energy", description="test", parameters=FAMILIES[
        "3rrr"].parameters, writer=FAMILIES["3rrr"].writer, variables=FAMILIES["3rrr"].variables,
        objectives=("peak_torque",), modes=FAMILIES["3rrr"].modes,
        urdf=FAMILIES["3rrr"].urdf, spec=FAMILIES["3rrr"].spec))
    try:
        with pytest.raises(StudyError, match="cannot compute the objective 'energy'"):
            load_study(small_study(family="3rrr_no_energy", objectives=["energy"]))
    finally:
        FAMILIES.pop("3rrr_no_energy")
    # torque objectives need a trajectory; a region alone cannot give them
    with pytest.raises(StudyError, match="needs a trajectory"):
        load_study(small_study(motion={"region": {"x": [-0.01, 0.01], "y": [-0.01, 0.01]}},
                               constraints={}))


def test_bad_study_on_the_cli_exits_2_before_any_work(tmp_path, capsys):
    study = tmp_path / "bad.yaml"
    study.write_text("schema: 1\nfamily: 3rrr\nparameters: {vary: {l1: [0.3, 0.1]}}\n"
                     "motion: {trajectory: spiral}\nobjectives: [peak_torque]\n"
                     "search: {method: grid, levels: 2}\n")
    out = tmp_path / "out"
    assert main(["design", str(study), "-o", str(out), "--workers", "1"]) == 2
    err = capsys.readouterr().err
    assert "bounds out of order" in err and "Traceback" not in err
    assert not out.exists()


# -- objectives --------------------------------------------------------------------------
def test_objectives_against_the_pipeline_and_physics():
    study = load_study(small_study(
        objectives=["peak_torque", "rms_torque", "peak_passive_force", "peak_power", "energy",
                    {"name": "conditioning", "actuation": "non_redundant"}, "moving_mass"]))
    values = {"pivot_radius": 0.3, "l1": 0.23, "l2": 0.26}
    rec, det = evaluate_design(study, values, keep=True)
    assert rec["status"] == "feasible", rec["reason"]
    robot, motion, res = det["robot"], det["motion"], det["results"]["min-force"]
    tau, rate = res.tau, res.dynamics.actuated_rates
    o = rec["objectives"]
    assert o["peak_torque"] == np.abs(tau).max()
    assert o["rms_torque"] == pytest.approx(max(np.sqrt(np.mean(tau**2, axis=0))), rel=1e-14)
    forces = [np.linalg.norm(res.joint_force(j), axis=1).max() for j in res.passive_joints]
    assert o["peak_passive_force"] == max(forces)
    # virtual power: the actuators' net work equals the kinetic energy gained (zero: the
    # spiral starts and ends at rest), so the energy spent is all |tau qdot|
    p = np.sum(tau * rate, axis=1)
    net = np.sum(0.5 * (p[1:] + p[:-1]) * np.diff(res.t))
    assert abs(net) < 1e-3 * o["energy"]
    assert o["peak_power"] == pytest.approx(np.abs(tau * rate).sum(axis=1).max(), rel=1e-14)
    # moving mass: three chains of two bars plus the point mass (one proximal bar's mass)
    bar = 2700.0 * 40e-6
    assert o["moving_mass"] == pytest.approx(3 * bar * (0.23 + 0.26) + bar * 0.23, rel=1e-12)
    # batched measures equal the per-configuration functions of kinematics.singularity
    ref = singularity.along(robot, motion.q)
    for s in robot.actuation_sets:
        joints = robot.actuation(s)
        np.testing.assert_allclose(type_II_along(robot, motion, joints), ref["type_II"][s],
                                   rtol=1e-10, atol=1e-14)
        np.testing.assert_allclose(conditioning_along(robot, motion, joints),
                                   ref["conditioning"][s], rtol=1e-10, atol=1e-14)
    assert o["conditioning_non_redundant"] == pytest.approx(
        ref["conditioning"]["non_redundant"].min(), rel=1e-12)
    assert rec["margins"]["type_II"] == pytest.approx(ref["type_II"]["redundant"].min() - 0.07,
                                                      abs=1e-14)


@pytest.mark.parametrize("family,vary", [("3rrr_platform", {"l1": [0.18, 0.22]}),
                                         ("delta", {"rod_length": [0.43, 0.47]})])
def test_other_families_build_in_memory_like_their_folders(tmp_path, family, vary):
    study = load_study(small_study(family=family, parameters={"vary": vary}, working_mode=None,
                                   distribution="non-redundant",
                                   motion={"trajectory": {"type": "spiral", "samples": 30}},
                                   constraints={}))
    rec, det = evaluate_design(study, study.start_values(), keep=True)
    assert rec["status"] == "feasible", rec["reason"]
    fam = FAMILIES[family]
    folder = fam.writer(tmp_path / family, det["parameters"])
    robot = load_robot(folder)
    traj = design_trajectory(prepared(study), robot)
    assert np.allclose(traj.x[0], robot.working_mode().task)  # the spiral starts there
    res = inverse_dynamics(robot, traj, "non-redundant")
    assert rec["objectives"]["peak_torque"] == dynamic_objective("peak_torque", res)
    assert rec["objectives"]["peak_passive_force"] == dynamic_objective("peak_passive_force", res)


def test_the_evaluation_s_shortcuts_give_the_full_computations_numbers_to_the_bit():
    """The type II constraint's minimum from a Gram-eigenvalue screen and SVDs at a few
    samples equals the minimum of the SVD at every sample, and the torque objectives
    computed once per result equal report.tables.peaks (inverse-dynamics's summary),
    on designs across the bounds and on a stack made nearly singular at two samples."""
    from types import SimpleNamespace

    from parallel_dyn.report.tables import peaks
    study = load_study(small_study(motion={"trajectory": {"type": "spiral", "samples": 300}}))
    rng = np.random.default_rng(5)
    designs = [study.start_values()] + [{b.name: float(rng.uniform(b.low, b.high))
                                         for b in study.vary} for _ in range(12)]
    checked = 0
    for values in designs:
        rec, det = evaluate_design(study, values, keep=True)
        if "motion" not in det:
            continue
        robot, motion = det["robot"], det["motion"]
        A = motion.A.copy()  # a passive joint's column of K made tiny at two samples:
        c, m = robot.v_index(robot.passive_joints[0]), robot.loops.rows  # [K; S] singular
        A[40, :m, c] *= 1e-9
        A[41, :m, c] *= 3e-7
        for stack in (motion, SimpleNamespace(A=A)):
            for s in robot.actuation_sets:
                joints = robot.actuation(s)
                full = type_II_along(robot, stack, joints)
                assert np.all(type_II_lower_bound(robot, stack.A, joints) <= full)
                assert min_type_II_along(robot, stack, joints) == full.min()
        assert type_II_along(robot, SimpleNamespace(A=A), ("A1", "A2", "A3")).min() < 1e-6
        for res in det.get("results", {}).values():
            p = peaks(res)
            got = dynamic_objectives(("peak_torque", "peak_passive_force", "energy"), res)
            assert got["peak_torque"] == p["max_effort_peak"]
            assert got["peak_passive_force"] == p["max_passive_force_peak_N"]
            assert got["energy"] == dynamic_objective("energy", res)
        checked += 1
    assert checked >= 8


def test_infeasible_designs_are_rows_with_their_reason():
    study = load_study(small_study(search={"method": "grid", "levels": 1},
                                   constraints={"torque_limit": {"effort": 0.25}}))
    # the chains cannot reach the origin: the generator refuses
    r = evaluate_design(study, {"pivot_radius": 0.37, "l1": 0.18, "l2": 0.18})
    assert r["status"] == "infeasible" and r["reason"].startswith("unassemblable")
    # they reach the origin but not the whole spiral
    r = evaluate_design(study, {"pivot_radius": 0.355, "l1": 0.2047, "l2": 0.1779})
    assert r["status"] == "infeasible" and r["reason"].startswith("unreachable")
    assert r["margins"]["reachable"] < 0 and r["objectives"]["peak_torque"] is None
    # the paper's geometry needs about 0.34 N*m
    r = evaluate_design(study, study.start_values())
    assert r["status"] == "infeasible" and r["reason"].startswith("torque limit exceeded")
    assert r["margins"]["torque_limit"] == pytest.approx(0.25 - r["objectives"]["peak_torque"])


# -- a study through the CLI, then inverse-dynamics on the folders it wrote --------------
def test_table_equals_inverse_dynamics_on_the_written_robot_folders(tmp_path):
    study = small_study(motion={"trajectory": {"type": "spiral", "samples": 1000}},
                        search={"method": "random", "samples": 3, "seed": 4})
    path = tmp_path / "study.yaml"
    import yaml
    path.write_text(yaml.safe_dump(study))
    out = tmp_path / "out"
    assert main(["design", str(path), "-o", str(out), "--workers", "1", "--no-report"]) in (0, 3)
    rows = {int(r["id"]): r for r in _csv_rows(out / "designs.csv")}
    summary = json.loads((out / "summary.json").read_text())
    assert summary["designs"] == 4 and not (out / "report.md").exists()
    picks = {"start": 0} | {k: v["id"] for k, v in summary["chosen"].items()}
    for label, did in picks.items():
        res_dir = tmp_path / f"id_{label}"
        assert main(["inverse-dynamics", str(out / "robots" / label), "--trajectory", "spiral",
                     "--distribution", "min-force", "--no-plots", "-o", str(res_dir)]) == 0
        ref = json.loads((res_dir / "summary.json").read_text())
        assert abs(float(rows[did]["peak_torque"]) - ref["max_effort_peak"]) <= 1e-12
        assert abs(float(rows[did]["peak_passive_force"]) - ref["max_passive_force_peak_N"]) <= 1e-12


def _csv_rows(path: Path) -> list[dict]:
    import csv
    with path.open() as fh:
        return list(csv.DictReader(fh))


# -- the worked example, small --------------------------------------------------------------
def test_optimiser_beats_the_paper_geometry_and_meets_every_constraint(tmp_path):
    study = small_study(report={"best": 1, "modes": ["min-force"], "workspace_resolution": 5})
    table = run_study(study, output=tmp_path / "out", workers=1)
    md, html = ((tmp_path / "out" / f"report.{x}").read_text() for x in ("md", "html"))
    assert "| start | 0 |" in md and "report/type_II.png" in md
    assert "data:image/png;base64," in html and 'src="report/' not in html  # self-contained
    start = table.row(0)
    best = min((table.row(int(i)) for i in table.ids[table.feasible]),
               key=lambda r: r["peak_torque"])
    assert best["peak_torque"] < start["peak_torque"]
    # re-check independently: the folder the study wrote, the per-sample measures
    label = next(k for k, v in table.chosen.items() if v == best["id"]) \
        if best["id"] in table.chosen.values() else None
    if label is None:  # write it ourselves with the generator
        fam = FAMILIES["3rrr"]
        study = load_study(small_study())
        values = {n: best[n] for n in table.parameter_names}
        folder = fam.writer(tmp_path / "best", fam.apply(study.base_parameters(), values))
    else:
        folder = tmp_path / "out" / "robots" / label
    robot = load_robot(folder)
    motion = track(robot, reference_spiral(100))          # every sample reachable
    meas = singularity.along(robot, motion.q, ["redundant"])
    assert meas["type_II"]["redundant"].min() >= 0.07     # the type II bound
    res = inverse_dynamics(robot, motion, "min-force")
    assert np.abs(res.tau).max() == pytest.approx(best["peak_torque"], rel=1e-12)


def test_interrupted_nsga2_resumes_to_the_same_table(tmp_path):
    study = small_study(search={"method": "nsga2", "population": 6, "generations": 3, "seed": 2},
                        motion={"trajectory": {"type": "spiral", "samples": 40}})
    whole = run_study(study)

    def stop_after(k):
        def progress(i):
            if i + 1 >= k:
                raise KeyboardInterrupt
        return progress

    out = tmp_path / "out"
    with pytest.raises(KeyboardInterrupt):
        run_study(study, output=out, progress=stop_after(9), report=False)
    lines = (out / "designs.jsonl").read_text().splitlines()
    assert 9 <= len(lines) < len(whole)
    (out / "designs.jsonl").write_text("\n".join(lines) + "\n" + lines[-1][:20])  # a cut line
    again = run_study(study, output=out, report=False)
    ids = [json.loads(x)["id"] for x in (out / "designs.jsonl").read_text().splitlines()]
    assert sorted(ids) == list(range(len(whole)))        # none lost, none twice
    np.testing.assert_array_equal(again.X, whole.X)
    np.testing.assert_array_equal(again.F, whole.F)
    with pytest.raises(Exception, match="another study"):
        run_study(small_study(), output=out)


def test_region_study_and_grid(tmp_path):
    study = {
        "schema": 1, "family": "5bar", "parameters": {"vary": {"l1": [0.18, 0.22]}},
        "motion": {"region": {"x": [-0.02, 0.02], "y": [0.28, 0.32], "resolution": 5}},
        "distribution": "non-redundant",
        "objectives": [{"name": "conditioning", "over": "region"}, "moving_mass"],
        "constraints": {"type_II": {"min": 0.01, "over": "region"}},
        "search": {"method": "grid", "levels": 3}, "report": {"best": 1}}
    table = run_study(study)
    assert list(table["l1"]) == [0.2, 0.18, 0.2, 0.22]
    assert np.all(table.feasible) and np.all(table["margin_region"] == 0)
    from parallel_dyn.kinematics.workspace import workspace_map
    rec, det = evaluate_design(load_study(study), {"l1": 0.18}, keep=True)
    w = workspace_map(det["robot"], axes=("x", "y"), u_range=(-0.02, 0.02),
                      v_range=(0.28, 0.32), resolution=5)
    assert table["conditioning_region"][1] == np.nanmin(w.conditioning["non_redundant"])


def test_pareto_front_and_choice():
    F = np.array([[1, 5], [2, 2], [5, 1], [3, 3], [2, 2], [0, 9], [np.nan, 0]], float)
    ok = np.array([1, 1, 1, 1, 1, 0, 1], bool)
    mask = pareto_mask(F, ok)
    # brute force: not dominated by any other candidate
    for i in range(len(F)):
        dom = any(ok[j] and np.all(F[j] <= F[i]) and np.any(F[j] < F[i])
                  for j in range(len(F)) if j != i)
        assert mask[i] == (ok[i] and np.all(np.isfinite(F[i])) and not dom)
    table = run_study(small_study(search={"method": "random", "samples": 6, "seed": 1},
                                  motion={"trajectory": {"type": "spiral", "samples": 30}}))
    picks = choose(table, 3)
    assert set(picks.values()) <= set(table.ids[table.pareto])
    assert list(picks)[0] == "compromise"
    assert table.columns[:2] == ["id", "origin"] and len(table["peak_torque"]) == len(table)
    try:
        import pandas  # noqa: F401
    except ImportError:
        with pytest.raises(ImportError, match="pandas"):
            table.to_dataframe()
    else:
        assert list(table.to_dataframe().columns) == table.columns


def test_the_documented_study_file_and_the_built_in_example_are_valid():
    import re

    import yaml
    text = (Path(__file__).resolve().parents[1] / "docs" / "design-studies.md").read_text()
    block = re.search(r"```yaml\n(.*?)```", text, re.S).group(1)
    study = load_study(yaml.safe_load(block))
    assert [o.label for o in study.objectives] == ["peak_torque", "peak_passive_force",
                                                   "conditioning_region_non_redundant"]
    example = load_study("3rrr_paper")
    assert example.start_values() == {"pivot_radius": 0.289, "l1": 0.244, "l2": 0.244}
    assert [(b.low, b.high) for b in example.vary][1] == pytest.approx((0.1708, 0.3172))


def test_a_family_with_only_a_writer_is_built_in_a_temporary_folder():
    fam = FAMILIES["3rrr"]
    register_family(Family(name="3rrr_files", description="writer only",
                           parameters=fam.parameters, writer=fam.writer,
                           variables=fam.variables, modes=fam.modes))
    try:
        values = {"pivot_radius": 0.3, "l1": 0.23, "l2": 0.26}
        files = evaluate_design(load_study(small_study(family="3rrr_files")), values)
        memory = evaluate_design(load_study(small_study()), values)
    finally:
        FAMILIES.pop("3rrr_files")
    from parallel_dyn.studies.design.evaluate import _TMP
    assert (_TMP["dir"] / "robot" / "robot.urdf").is_file()   # this process's folder
    assert files["objectives"] == memory["objectives"] and files["margins"] == memory["margins"]


def test_a_trajectory_builder_as_the_required_motion():
    from parallel_dyn.kinematics.motions import resolve_trajectory
    study = load_study(small_study(motion={"trajectory": {"builder": "circle", "radius": 0.01,
                                                          "samples": 60}}))
    assert study.trajectory.kind == "builder"
    values = {"pivot_radius": 0.3, "l1": 0.23, "l2": 0.26}
    rec, det = evaluate_design(study, values, keep=True)
    assert rec["status"] == "feasible", rec["reason"]
    traj = resolve_trajectory(det["robot"], "circle:radius=0.01,samples=60")
    res = inverse_dynamics(det["robot"], traj, "min-force")
    assert rec["objectives"]["peak_torque"] == dynamic_objective("peak_torque", res)
    with pytest.raises(StudyError) as err:
        load_study(small_study(motion={"trajectory": "circle:radius=0.01,spokes=3"},
                               parameters={"vary": {"l1": [0.3, 0.2]}}))
    text = "\n".join(err.value.problems)
    assert "unknown parameter 'spokes'" in text and "bounds out of order" in text


def test_a_csv_trajectory_gives_the_spiral_s_numbers(tmp_path):
    from parallel_dyn.report.tables import write_csv
    write_csv(tmp_path / "spiral.csv", *reference_spiral(100).to_csv_rows())
    values = {"pivot_radius": 0.3, "l1": 0.23, "l2": 0.26}
    csv = load_study(small_study(motion={"trajectory": "spiral.csv"}), base_dir=tmp_path)
    assert csv.trajectory.kind == "csv" and csv.trajectory.samples == 100
    a = evaluate_design(csv, values)
    b = evaluate_design(load_study(small_study()), values)
    assert a["objectives"] == b["objectives"] and a["margins"] == b["margins"]
    with pytest.raises(StudyError, match="lacks column"):
        (tmp_path / "bad.csv").write_text("t,x\n0,0\n1,1\n")
        load_study(small_study(motion={"trajectory": "bad.csv"}), base_dir=tmp_path)


def test_the_study_folder_follows_the_output_policy(tmp_path):
    from parallel_dyn.errors import OutputError
    study = small_study(search={"method": "random", "samples": 2, "seed": 1},
                        motion={"trajectory": {"type": "spiral", "samples": 20}})
    out = tmp_path / "out"
    run_study(study, output=out, report=False)
    assert json.loads((out / "study.json").read_text())["status"] == "complete"
    run_study(study, output=out, report=False)          # complete: nothing to redo, same folder
    (out / "notes.txt").write_text("mine")
    with pytest.raises(OutputError, match="notes.txt"):  # a file it did not write: refused
        run_study(study, output=out, report=False)
    (out / "notes.txt").unlink()
    import yaml
    inside = out / "study.yaml"
    inside.write_text(yaml.safe_dump(study))
    with pytest.raises(OutputError):                    # never replaces a folder holding its input
        run_study(str(inside), output=out, restart=True, report=False)
    inside.unlink()
    gen = tmp_path / "gen"
    assert main(["generate", "3rrr", "-o", str(gen)]) == 0
    run_study(study, output=gen, report=False)          # another command's output is replaced
    assert not (gen / "robot.urdf").exists() and (gen / "designs.csv").is_file()
