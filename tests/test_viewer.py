"""Viewing: the exported HTML renders the robot in headless Chromium, the live viewer's
server never outlives the command, motion folders are read or rejected clearly.

Screenshots use Debian's chromium (headless, software rendering); the tests
that need it skip (with the reason) when it is absent.
"""
from __future__ import annotations

import colorsys
import json
import os
import queue
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from pathlib import Path

import numpy as np
import pytest

import parallel_dyn.viewer as viewer_pkg
from parallel_dyn.errors import ViewerError
from parallel_dyn.dynamics.pipeline import inverse_dynamics
from parallel_dyn.report.tables import write_inverse_dynamics
from parallel_dyn.viewer.arrows import TORQUE_SWEEP_DEG
from parallel_dyn.viewer.colors import FORCE_RGB
from parallel_dyn.viewer.export import export_html, scene_html
from parallel_dyn.viewer.motion import ViewerMotion, load_motion

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
needs_chromium = pytest.mark.skipif(
    CHROMIUM is None, reason="Debian's chromium is not installed (.ci/run installs it: "
                             "apt-get install chromium)")
WIDTH, HEIGHT = 1280, 720


def screenshot(url: str, out: Path) -> np.ndarray:
    """Render a URL in headless Chromium; the screenshot as an RGB array (H, W, 3)."""
    from PIL import Image
    with tempfile.TemporaryDirectory() as profile:
        proc = subprocess.run(
            [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader",
             "--disable-quic", "--no-first-run", "--disable-background-networking",
             "--disable-component-update", "--disable-sync", f"--user-data-dir={profile}",
             f"--window-size={WIDTH},{HEIGHT}", "--virtual-time-budget=2000",
             f"--screenshot={out}", url],
            capture_output=True, text=True, timeout=1800)
    assert out.is_file(), f"chromium wrote no screenshot (rc {proc.returncode}): {proc.stderr[-1500:]}"
    return np.asarray(Image.open(out).convert("RGB"), dtype=np.int16)


def color_mask(img: np.ndarray, rgb, hue_tol_deg: float = 14.0) -> np.ndarray:
    """Pixels of the same hue as ``rgb`` (shading changes brightness, not hue), saturated."""
    h0, s0, _ = colorsys.rgb_to_hsv(*rgb)
    x = img.astype(float) / 255.0
    mx, mn = x.max(axis=2), x.min(axis=2)
    sat = np.where(mx > 0, (mx - mn) / np.maximum(mx, 1e-9), 0.0)
    r, g, b = x[..., 0], x[..., 1], x[..., 2]
    d = np.maximum(mx - mn, 1e-9)
    hue = np.select([mx == r, mx == g], [((g - b) / d) % 6, (b - r) / d + 2], (r - g) / d + 4) / 6.0
    dh = np.abs(hue - h0)
    dh = np.minimum(dh, 1 - dh) * 360
    return (dh < hue_tol_deg) & (sat > 0.45 * s0) & (mx > 0.25)


def central(a: np.ndarray) -> np.ndarray:
    """The central region: the middle 60 % of the width and 70 % of the height."""
    h, w = a.shape[:2]
    return a[int(0.15 * h): int(0.85 * h), int(0.2 * w): int(0.8 * w)]


@pytest.fixture(scope="module")
def rrr_motion(rrr, spiral):
    result = inverse_dynamics(rrr, spiral, "min-force")
    return result, ViewerMotion.from_result(result)


@pytest.fixture(scope="module")
def rrr_html(rrr, rrr_motion, tmp_path_factory):
    path = tmp_path_factory.mktemp("view") / "3rrr.html"
    legend = export_html(rrr, path, motion=rrr_motion[1], max_frames=60)
    return path, legend


# ---------------------------------------------------------------------------------------
# Screenshots in headless Chromium
# ---------------------------------------------------------------------------------------
@needs_chromium
def test_html_shows_the_3rrr_at_two_instants(rrr, rrr_html, tmp_path):
    path, legend = rrr_html
    chain_rgb = [rgb for label, rgb in legend.chains if label.startswith("chain")]
    assert len(chain_rgb) == 3 and len(set(chain_rgb)) == 3
    shots = {}
    for t in (0.1, 0.4):
        img = screenshot(f"{path.as_uri()}#t={t}", tmp_path / f"3rrr_t{t}.png")
        shots[t] = img
        # not blank, not uniform
        assert img.std() > 8.0, f"t={t}: the image is nearly uniform (std {img.std():.2f})"
        assert len(np.unique(img.reshape(-1, 3), axis=0)) > 200
        # every chain's colour in the central region, and the robot not cut by the border
        for rgb in chain_rgb:
            n = int(central(color_mask(img, rgb)).sum())
            assert n > 400, f"t={t}: chain colour {rgb} covers only {n} px of the central region"
        robot = np.any([color_mask(img, rgb) for rgb in chain_rgb], axis=0)
        rows, cols = np.nonzero(robot)
        assert rows.min() > 5 and cols.min() > 5 and rows.max() < HEIGHT - 5 and cols.max() < WIDTH - 5, \
            f"t={t}: the robot touches the border of the view (camera too close)"
        assert rows.max() - rows.min() > 0.3 * HEIGHT, f"t={t}: the robot is tiny (camera too far)"
    # arrows are drawn where the motion loads the joints: at t = 0.4 s min-force still
    # loads B2 (0.44 N, a 5 cm arrow) and A2, A3 (0.1 N*m, 90 deg curved arrows)
    magenta = int(central(color_mask(shots[0.4], FORCE_RGB)).sum())
    assert magenta > 150, f"no force arrow in view ({magenta} px)"
    a, b = central(shots[0.1]), central(shots[0.4])
    changed = np.any(np.abs(a - b) > 40, axis=2)
    assert changed.sum() > 2000, f"the two instants look the same ({changed.sum()} pixels differ)"
    # the chains moved: the centroid of chain 2's colour is elsewhere
    c = [np.argwhere(color_mask(s, chain_rgb[1])).mean(axis=0) for s in (shots[0.1], shots[0.4])]
    assert np.linalg.norm(c[0] - c[1]) > 5.0


@needs_chromium
def test_html_of_the_5bar_without_motion(fivebar, tmp_path):
    path = tmp_path / "5bar.html"
    legend = export_html(fivebar, path)
    img = screenshot(path.as_uri(), tmp_path / "5bar.png")
    assert img.std() > 8.0
    for label, rgb in legend.chains:
        if label.startswith("chain"):
            assert central(color_mask(img, rgb)).sum() > 400, label


@needs_chromium
def test_live_page_shows_the_robot_and_legend(rrr, rrr_motion, tmp_path):
    import json
    import urllib.request

    from parallel_dyn.viewer.live import LiveViewer
    with LiveViewer(rrr) as viewer:
        legend = viewer.play(rrr_motion[1], max_frames=40)
        with urllib.request.urlopen(viewer.url + "legend.json", timeout=120) as reply:
            assert json.loads(reply.read())["html"] == legend.html()
        img = screenshot(f"{viewer.url}#t=0.3", tmp_path / "live.png")
        pid = viewer.server_pid
    for label, rgb in legend.chains:
        if label.startswith("chain"):
            assert central(color_mask(img, rgb)).sum() > 400, label
    assert color_mask(img[:260, :560], FORCE_RGB).sum() > 40, "no legend swatch in the page"
    assert not Path(f"/proc/{pid}").exists() or b"zmqserver" not in Path(f"/proc/{pid}/cmdline").read_bytes()


# ---------------------------------------------------------------------------------------
# The HTML file itself
# ---------------------------------------------------------------------------------------
def test_html_is_self_contained_with_legend(rrr_html, rrr_motion):
    path, legend = rrr_html
    text = path.read_text(encoding="utf-8")
    head = text.split("<script>")[0]
    assert "MeshCat.Viewer" in text and "src=" not in head and "href=" not in head
    assert 'id="pd-legend"' in text and "reaction force at B1, B2, B3" in text
    assert "actuator torque at A1, A2, A3" in text
    # one scale per kind, fitted to the motion's peaks
    result, motion = rrr_motion
    peak = max(float(np.linalg.norm(f, axis=1).max()) for f in motion.joint_forces.values())
    force = legend.arrows[0]
    assert force.kind == "force" and force.peak == pytest.approx(peak, rel=1e-12)
    assert legend.torque_scale * np.abs(result.tau).max() == pytest.approx(TORQUE_SWEEP_DEG)


def test_fixed_scales_are_kept(rrr, rrr_motion):
    _, legend = scene_html(rrr, motion=rrr_motion[1], max_frames=5, force_scale=0.05,
                           torque_scale=0.2)
    assert legend.force_scale == 0.05 and legend.torque_scale == 0.2
    _, legend = scene_html(rrr, motion=rrr_motion[1], max_frames=5, arrows=False)
    assert legend.arrows == []


def test_bad_playback_arguments(rrr, rrr_motion):
    with pytest.raises(ViewerError, match="speed"):
        scene_html(rrr, motion=rrr_motion[1], speed=0.0)
    with pytest.raises(ViewerError, match="geometry style"):
        scene_html(rrr, geometry="wireframe")


def test_viewer_import_is_light():
    """Importing the package, every module of it and the command imports neither meshcat
    nor pinocchio.visualize; the package's names load on first use."""
    modules = sorted(p.stem for p in Path(viewer_pkg.__file__).parent.glob("*.py")
                     if p.stem not in ("__init__", "server_boot"))
    assert {"motion", "geometry", "arrows", "scene", "export", "live"} <= set(modules)
    code = ("import sys, importlib, parallel_dyn.viewer as v, parallel_dyn.cli.view; "
            f"[importlib.import_module('parallel_dyn.viewer.' + m) for m in {modules!r}]; "
            "names = [getattr(v, n) for n in v.__all__]; "
            "bad = [m for m in ('meshcat', 'pinocchio.visualize') if m in sys.modules]; "
            "sys.exit(1 if bad else 0)")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0
    # the command's parser (what --help builds) needs no NumPy or Pinocchio
    code = ("import sys, argparse, parallel_dyn.cli.view as view; "
            "view.add_parser(argparse.ArgumentParser().add_subparsers()); "
            "sys.exit(1 if 'pinocchio' in sys.modules or 'numpy' in sys.modules else 0)")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


def test_no_module_of_the_package_is_long():
    for path in Path(viewer_pkg.__file__).parent.glob("*.py"):
        n = len(path.read_text(encoding="utf-8").splitlines())
        assert n <= 500, f"{path.name} has {n} lines (one concept per module, about 500 at most)"


def _scene_data(page: str) -> list:
    """The scene commands embedded in a page, decoded, with Meshcat's random uuids
    replaced by their order of appearance (two exports of one view compare equal)."""
    import base64
    import json
    import re

    import umsgpack
    blobs = json.loads(re.search(r"var commands = (\[.*?\]);", page, re.S).group(1))
    uuid_re = re.compile(r"^[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}$")
    seen: dict[str, str] = {}

    def norm(x):
        if isinstance(x, dict):
            return {k: norm(v) for k, v in x.items()}
        if isinstance(x, (list, tuple)):
            return [norm(v) for v in x]
        if isinstance(x, str) and uuid_re.match(x):
            return seen.setdefault(x, f"uuid{len(seen)}")
        return x
    return norm([umsgpack.unpackb(base64.b64decode(b)) for b in blobs])


def test_scene_data_is_reproducible_and_arrows_follow_the_motion(rrr, rrr_motion):
    """Two exports of one view embed the same scene (what makes a before/after
    comparison of the export possible); the arrows are in it, and the page differs
    from one of another motion."""
    page1, _ = scene_html(rrr, motion=rrr_motion[1], max_frames=5)
    page2, _ = scene_html(rrr, motion=rrr_motion[1], max_frames=5)
    data = _scene_data(page1)
    assert data == _scene_data(page2)
    paths = {c.get("path", "") for c in data}
    assert any("/arrows/force_B1/" in p for p in paths) and any("/arrows/torque_A1/arc0" in p for p in paths)
    page3, _ = scene_html(rrr, motion=rrr_motion[1], max_frames=5, arrows=False)
    assert not any("/arrows/" in c.get("path", "") for c in _scene_data(page3))


def test_live_scene_drops_the_arrows_of_an_earlier_motion(rrr, rrr_motion):
    """A live view that plays a motion with arrows, then one without (or a pose), keeps
    no arrows of the first (the scene tree is what the browser gets)."""
    import meshcat

    from parallel_dyn.viewer.export import RecordingWindow
    from parallel_dyn.viewer.scene import Scene, prepare
    window = RecordingWindow()
    scene = Scene(meshcat.Visualizer(window=window), rrr)
    prepare(scene, rrr_motion[1])
    assert "arrows" in window.tree["meshcat"]["parallel_dyn"]
    prepare(scene, rrr_motion[1], arrows=False)
    assert "arrows" not in window.tree["meshcat"]["parallel_dyn"] and scene.arrows is None
    prepare(scene, rrr_motion[1])
    prepare(scene, None)
    assert "arrows" not in window.tree["meshcat"]["parallel_dyn"]


# ---------------------------------------------------------------------------------------
# Templates: package data files, rendered strictly
# ---------------------------------------------------------------------------------------
def test_templates_are_package_data():
    """Every template file is read through importlib.resources, is not excluded from
    the wheel by pyproject.toml (so wheels carry it), and is used."""
    import fnmatch
    from importlib import resources

    from parallel_dyn.viewer import pages
    folder = Path(pages.__file__).parent / "templates"
    on_disk = sorted(p.name for p in folder.iterdir() if p.is_file())
    assert on_disk == sorted(pages.TEMPLATES)
    for name in pages.TEMPLATES:
        text = resources.files("parallel_dyn.viewer").joinpath("templates", name).read_text("utf-8")
        assert pages.template(name) == text == (folder / name).read_text(encoding="utf-8")
    tomllib = pytest.importorskip("tomllib")
    pyproject = Path(__file__).resolve().parents[1] / "pyproject.toml"
    # scikit-build-core puts every file of the package folder in the wheel, except the
    # sdist.exclude / wheel.exclude patterns
    config = tomllib.loads(pyproject.read_text(encoding="utf-8"))["tool"]["scikit-build"]
    assert "parallel_dyn" in config["wheel"]["packages"]
    patterns = config.get("sdist", {}).get("exclude", []) + config["wheel"].get("exclude", [])
    for name in on_disk:
        assert not any(fnmatch.fnmatch(f"parallel_dyn/viewer/templates/{name}", p)
                       for p in patterns), f"templates/{name} is excluded from the wheel: {patterns}"


def test_pages_fill_every_placeholder(rrr_html):
    from parallel_dyn.viewer import pages
    text = rrr_html[0].read_text(encoding="utf-8")
    js = pages.viewer_js()
    assert text.count(js) == 1
    rest = text.replace(js, "")
    assert "{{" not in rest and "{#" not in rest
    assert pages.template("timing.js") in rest and pages.template("style.css") in rest
    live = pages.live_page(title="parallel_dyn: <x>")
    assert "{{" not in live and "{#" not in live and "<title>parallel_dyn: &lt;x&gt;</title>" in live
    assert 'src="main.min.js"' in live and pages.template("timing.js") in live


def test_render_refuses_missing_and_unused_values():
    from parallel_dyn.viewer.pages import render, template
    assert render("{# note #}\na{{ x }}b{{y}}", {"x": "{{ y }}", "y": "2"}) == "a{{ y }}b2"
    with pytest.raises(ViewerError, match=r"no value for \['y'\]"):
        render("{{ x }}{{ y }}", {"x": "1"})
    with pytest.raises(ViewerError, match=r"no placeholder for \['z'\]"):
        render("{{ x }}", {"x": "1", "z": "2"})
    with pytest.raises(ViewerError, match="unknown viewer template 'nope.html'; templates: page.html"):
        template("nope.html")


# ---------------------------------------------------------------------------------------
# Motion folders
# ---------------------------------------------------------------------------------------
def _write_joints(robot, result, path: Path) -> None:
    from parallel_dyn.report.tables import write_csv
    motion = result.motion
    header, cols = ["t"], [motion.t]
    for n in robot.joint_names:
        j = robot.joint_id(n)
        header += [f"{n}_q", f"{n}_v", f"{n}_a"]
        i = robot.model.joints[j].idx_v
        cols += [motion.q[:, robot.model.joints[j].idx_q], motion.v[:, i], motion.a[:, i]]
    write_csv(path, header, np.column_stack(cols))


def test_load_motion_paper_layout(rrr, rrr_motion, tmp_path):
    result, _ = rrr_motion
    mode = tmp_path / "modes" / "min-force"
    write_inverse_dynamics(result, mode, plots=False)
    _write_joints(rrr, result, tmp_path / "joints.csv")
    m = load_motion(rrr, mode)
    assert m.label == "min-force"
    np.testing.assert_allclose(m.q, result.motion.q, atol=1e-12)
    np.testing.assert_allclose(m.tau, result.tau, atol=1e-12)
    np.testing.assert_allclose(m.joint_forces["B2"], result.joint_force("B2"), atol=1e-12)
    top = load_motion(rrr, tmp_path)  # joints only: no arrows
    assert top.tau is None and top.joint_forces == {}


def test_joints_csv_multi_coordinate_joints(tmp_path):
    """The delta's free-flyer platform (7 coordinates) is read back from the
    <joint>_q0.._q6 columns that inverse-dynamics writes; without them the file is
    refused, naming the columns (a neutral platform would be drawn at the origin)."""
    import csv

    from parallel_dyn.importers import load_robot
    from parallel_dyn.studies.checks import actuated_motion
    from parallel_dyn.report.tables import write_csv
    from parallel_dyn.viewer.motion import read_joints_csv
    robot = load_robot("delta")
    motion = actuated_motion(robot, amplitude=0.05, samples=5)
    result = inverse_dynamics(robot, motion, "non-redundant")
    write_inverse_dynamics(result, tmp_path, plots=False, robot=robot)
    t, q = read_joints_csv(robot, tmp_path / "joints.csv")
    np.testing.assert_array_equal(t, motion.t)
    np.testing.assert_allclose(q, motion.q, rtol=0, atol=1e-15)
    jm = robot.model.joints[robot.joint_id("platform_joint")]
    assert jm.nq == 7 and np.ptp(q[:, jm.idx_q:jm.idx_q + 3], axis=0).max() > 1e-3  # it moves
    with open(tmp_path / "joints.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    keep = [i for i, h in enumerate(rows[0]) if h not in ("platform_joint_q3", "platform_joint_q6")]
    write_csv(tmp_path / "partial.csv", [rows[0][i] for i in keep],
              np.array([[float(r[i]) for i in keep] for r in rows[1:]]))
    with pytest.raises(ViewerError, match=r"\['platform_joint_q3', 'platform_joint_q6'\]"):
        read_joints_csv(robot, tmp_path / "partial.csv")


def test_load_motion_torques_only(rrr, rrr_motion, tmp_path):
    result, _ = rrr_motion
    write_inverse_dynamics(result, tmp_path, plots=False)
    with pytest.raises(ViewerError, match="--trajectory"):
        load_motion(rrr, tmp_path)
    m = load_motion(rrr, tmp_path, trajectory="spiral")
    np.testing.assert_allclose(m.q, result.motion.q, atol=1e-9)
    # a trajectory.csv beside the results is tracked again, and must share their times
    from parallel_dyn.report.tables import write_csv
    from parallel_dyn.trajectories.base import reference_spiral
    write_csv(tmp_path / "trajectory.csv", *reference_spiral(len(result.t)).to_csv_rows())
    np.testing.assert_allclose(load_motion(rrr, tmp_path).q, result.motion.q, atol=1e-9)
    write_csv(tmp_path / "trajectory.csv", *reference_spiral(len(result.t) + 1).to_csv_rows())
    with pytest.raises(ViewerError, match="share the time column"):
        load_motion(rrr, tmp_path)


def test_load_motion_rejects_mismatches(rrr, fivebar, rrr_motion, tmp_path):
    result, _ = rrr_motion
    write_inverse_dynamics(result, tmp_path, plots=False)
    _write_joints(rrr, result, tmp_path / "joints.csv")
    with pytest.raises(ViewerError, match="robot '3rrr', not of '5bar'"):
        load_motion(fivebar, tmp_path)
    (tmp_path / "joints.csv").write_text("t,A1_q\n0,0\n0.1,0\n", encoding="utf-8")
    with pytest.raises(ViewerError, match="lacks column"):
        load_motion(rrr, tmp_path)
    with pytest.raises(ViewerError, match="does not exist"):
        load_motion(rrr, tmp_path / "nowhere")


def test_motion_files_go_through_the_one_csv_reader(rrr, rrr_motion, tmp_path, monkeypatch):
    """joints.csv, torques.csv and joint_forces.csv are read by fileio.read_time_table
    (its messages: file, line and column named; blank lines skipped); the viewer
    only picks the columns, and refuses a column named twice."""
    import parallel_dyn.fileio as fileio
    import parallel_dyn.viewer.motion as motion_module
    result, _ = rrr_motion
    write_inverse_dynamics(result, tmp_path, plots=False)
    _write_joints(rrr, result, tmp_path / "joints.csv")
    read = []

    def spy(path, what, error, select):
        read.append(Path(path).name)
        return fileio.read_time_table(path, what, error, select)
    monkeypatch.setattr(motion_module, "read_time_table", spy)
    m = load_motion(rrr, tmp_path)
    assert sorted(read) == ["joint_forces.csv", "joints.csv", "torques.csv"]
    np.testing.assert_allclose(m.q, result.motion.q, atol=1e-12)
    lines = (tmp_path / "torques.csv").read_text().splitlines()
    (tmp_path / "torques.csv").write_text("\n".join([lines[0], "", *lines[1:], ""]) + "\n")
    np.testing.assert_array_equal(load_motion(rrr, tmp_path).tau, m.tau)  # blank lines skipped
    bad = lines[:]
    bad[3] = ",".join(v if k != 2 else "x" for k, v in enumerate(bad[3].split(",")))
    (tmp_path / "torques.csv").write_text("\n".join(bad) + "\n")
    with pytest.raises(ViewerError, match=r"torques.csv, line 4: column 'A2' is not a number"):
        load_motion(rrr, tmp_path)
    (tmp_path / "torques.csv").write_text("\n".join([lines[0] + ",A1", *(r + ",0" for r in lines[1:])]) + "\n")
    with pytest.raises(ViewerError, match=r"column\(s\) \['A1'\] appear more than once"):
        load_motion(rrr, tmp_path)
    (tmp_path / "torques.csv").write_text("\n".join(lines[:2]) + "\n")
    with pytest.raises(ViewerError, match="has 1 row"):
        load_motion(rrr, tmp_path)


# ---------------------------------------------------------------------------------------
# The command: stdout clean, the live server never outlives it
# ---------------------------------------------------------------------------------------
def test_view_html_command_stdout_policy(tmp_path):
    """stdout carries data only: nothing by default, the written file with --json."""
    out = tmp_path / "v.html"
    proc = subprocess.run([sys.executable, "-m", "parallel_dyn", "view", "5bar", "--html", str(out)],
                          capture_output=True, text=True, timeout=1800)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == "" and out.is_file()
    assert "chain 1" in proc.stderr and str(out) in proc.stderr
    proc = subprocess.run([sys.executable, "-m", "parallel_dyn", "view", "5bar", "--html", str(out),
                           "--force", "--json"], capture_output=True, text=True, timeout=1800)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout) == {"output": str(out)}


def test_view_html_target_checked_before_any_work(fivebar, tmp_path, capsys, monkeypatch):
    """A folder, or a file in a missing folder, as --html: one message, exit status 2,
    before the motion is loaded (which here would need a tracking of the spiral)."""
    from parallel_dyn.cli import main
    _no_motion_loading(monkeypatch)
    folder = tmp_path / "somedir"
    folder.mkdir()
    for target, match in ((folder, "it is a folder; give a file path"),
                          (tmp_path / "missing" / "v.html", "does not exist")):
        assert main(["view", "3rrr", "--motion", str(tmp_path), "--trajectory", "spiral",
                     "--html", str(target)]) == 2
        err = capsys.readouterr().err
        assert match in err and str(target) in err and "Traceback" not in err
    assert list(folder.iterdir()) == []
    with pytest.raises(ViewerError, match="it is a folder"):
        export_html(fivebar, folder)


def _no_motion_loading(monkeypatch):
    import parallel_dyn.viewer.motion as motion_module

    def no_work(*a, **k):
        raise AssertionError("the motion was loaded before the --html target was checked")
    monkeypatch.setattr(motion_module, "load_motion", no_work)


def test_view_html_refuses_an_existing_file_without_force(rrr_motion, tmp_path, capsys, monkeypatch):
    """An existing FILE: one message naming it and --force, exit status 2, before the
    motion is loaded, and the file untouched; with --force it is replaced."""
    from parallel_dyn.cli import main
    result, _ = rrr_motion
    write_inverse_dynamics(result, tmp_path / "mf", plots=False)
    target = tmp_path / "notes.html"
    target.write_bytes(b"my own notes\n")
    before = target.stat()
    with monkeypatch.context() as m:
        _no_motion_loading(m)
        assert main(["view", "3rrr", "--motion", str(tmp_path / "mf"), "--trajectory", "spiral",
                     "--html", str(target)]) == 2
    err = capsys.readouterr().err
    assert str(target) in err and "exists" in err and "--force" in err and "Traceback" not in err
    assert target.read_bytes() == b"my own notes\n" and target.stat().st_mtime_ns == before.st_mtime_ns
    with pytest.raises(ViewerError, match="the file exists; give --force"):
        export_html(_load("3rrr"), target)
    assert target.read_bytes() == b"my own notes\n"
    assert main(["view", "5bar", "--html", str(target), "--force"]) == 0
    assert target.read_text(encoding="utf-8").startswith("<!DOCTYPE html>")
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == [], "a temporary file was left"
    assert main(["view", "5bar", "--force"]) == 2
    assert "--force only applies with --html" in capsys.readouterr().err


def _load(name_or_folder):
    from parallel_dyn.importers import load_robot
    return load_robot(name_or_folder)


def test_view_html_never_writes_over_an_input(rrr, rrr_motion, tmp_path, capsys):
    """Not even with --force: the robot's robot.urdf and robot.yaml (a folder, or a
    built-in robot), a link to one of them, the motion CSVs being read."""
    from parallel_dyn.cli import main
    from parallel_dyn.importers.native import robots_dir
    from parallel_dyn.viewer.export import protected_inputs
    folder = tmp_path / "bar5"
    shutil.copytree(robots_dir() / "5bar", folder)
    (tmp_path / "link.html").symlink_to(folder / "robot.urdf")
    result, _ = rrr_motion
    mode = tmp_path / "mf"
    write_inverse_dynamics(result, mode, plots=False)
    _write_joints(rrr, result, tmp_path / "joints.csv")
    snapshot = {p: p.read_bytes() for p in [*folder.rglob("*"), *mode.iterdir(), tmp_path / "joints.csv"]
                if p.is_file()}
    cases = [(["view", str(folder)], folder / "robot.urdf", "one of the files of robot"),
             (["view", str(folder)], folder / "robot.yaml", "one of the files of robot"),
             (["view", str(folder)], tmp_path / "link.html", "one of the files of robot"),
             (["view", "3rrr", "--motion", str(mode)], mode / "torques.csv", "a motion file being read"),
             (["view", "3rrr", "--motion", str(mode)], mode / "joint_forces.csv", "a motion file being read"),
             (["view", "3rrr", "--motion", str(mode)], tmp_path / "joints.csv", "a motion file being read"),
             (["view", "3rrr", "--motion", str(mode)], mode / "summary.json", "a motion file being read")]
    for argv, target, role in cases:
        for force in ([], ["--force"]):
            assert main([*argv, "--html", str(target), *force]) == 2, (argv, target, force)
            err = capsys.readouterr().err
            assert str(target) in err and "Traceback" not in err, err
            assert role in err and "never written over, even with --force" in err, err
    assert {p: p.read_bytes() for p in snapshot} == snapshot
    # the library checks again once robot and motion are loaded (a catalog name is
    # not a path the command can check first): the built-in robot's own files
    inputs = protected_inputs(rrr)
    assert robots_dir() / "3rrr" / "robot.urdf" in inputs and robots_dir() / "3rrr" / "robot.yaml" in inputs
    robot = _load(folder)
    with pytest.raises(ViewerError, match="never written over"):
        export_html(robot, folder / "robot.urdf", force=True)
    motion = load_motion(rrr, mode)
    assert set(motion.sources) == {mode / "summary.json", mode / "torques.csv",
                                   mode / "joint_forces.csv", tmp_path / "joints.csv"}
    with pytest.raises(ViewerError, match="a motion file being read"):
        export_html(rrr, mode / "torques.csv", motion=motion, force=True)
    assert {p: p.read_bytes() for p in snapshot} == snapshot


def test_a_file_that_appears_meanwhile_is_not_replaced(tmp_path):
    """Without --force the page is published in one step that fails if the name is
    taken (checked first, but another program may write it during the export)."""
    from parallel_dyn.output_file import write_output_file

    def _write_new(path, text):  # as export_html publishes its page without --force
        write_output_file(path, text, force=False, what="the HTML view", error=ViewerError)
    target = tmp_path / "v.html"
    _write_new(target, "<p>one</p>")
    assert target.read_text() == "<p>one</p>"
    with pytest.raises(ViewerError, match="the file exists; give --force"):
        _write_new(target, "<p>two</p>")
    assert target.read_text() == "<p>one</p>" and sorted(p.name for p in tmp_path.iterdir()) == ["v.html"]


def _marked_processes(marker: bytes) -> list[int]:
    """Pids of processes whose environment carries the marker."""
    pids = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            if marker in (d / "environ").read_bytes():
                pids.append(int(d.name))
        except OSError:
            continue
    return pids


#: ``python -m parallel_dyn view 3rrr`` with Ctrl-C's default handling: a test run started in
#: the background by a non-interactive shell (``pytest &``, nohup) inherits SIGINT ignored,
#: and Python then leaves it ignored, so the SIGINT case would wait for nothing.
_VIEW_WITH_SIGINT = ("import runpy, signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
                     "sys.argv = ['parallel_dyn', 'view', '3rrr']; "
                     "runpy.run_module('parallel_dyn', run_name='__main__', alter_sys=True)")


def _start_live_view(marker: str):
    env = dict(os.environ, PARALLEL_DYN_VIEW_TEST=marker)
    proc = subprocess.Popen([sys.executable, "-c", _VIEW_WITH_SIGINT],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
    lines: queue.Queue = queue.Queue()
    threading.Thread(target=lambda: [lines.put(s.decode()) for s in proc.stderr], daemon=True).start()
    deadline = time.monotonic() + 300  # a hang guard: the URL line is the event
    url = None
    seen = []
    while time.monotonic() < deadline and url is None:
        try:
            line = lines.get(timeout=0.5)
        except queue.Empty:
            assert proc.poll() is None, f"view exited early: {''.join(seen)}"
            continue
        seen.append(line)
        if line.startswith("meshcat: open "):
            url = line.split()[2]
    assert url is not None, f"no URL on stderr: {''.join(seen)}"
    return proc, url


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 128 + signal.SIGTERM), (signal.SIGINT, 130),
                                       (signal.SIGKILL, -signal.SIGKILL)])
def test_live_viewer_leaves_no_server(sig, code):
    import urllib.request
    marker = uuid.uuid4().hex
    proc, url = _start_live_view(marker)
    try:
        servers = [p for p in _marked_processes(marker.encode()) if p != proc.pid]
        assert len(servers) == 1, f"expected one meshcat server, found {servers}"
        argv = Path(f"/proc/{servers[0]}/cmdline").read_bytes().split(b"\0")
        page_dir = Path(argv[argv.index(str(proc.pid).encode()) + 1].decode())
        assert (page_dir / "index.html").is_file()
        with urllib.request.urlopen(url, timeout=120) as page:
            assert page.status == 200 and b"MeshCat" in page.read()
        proc.send_signal(sig)
        proc.wait(timeout=300)  # a hang guard only: the exit is the event waited for
        assert proc.returncode == code
        assert proc.stdout.read() == b"", "stdout must stay clean"
        deadline = time.monotonic() + 120  # SIGKILL: the kernel's parent-death signal (hang guard)
        while _marked_processes(marker.encode()) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert _marked_processes(marker.encode()) == [], "a meshcat server outlived the command"
        assert not page_dir.exists(), "the live page's temporary folder was left behind"
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        for pid in _marked_processes(marker.encode()):
            os.kill(pid, signal.SIGKILL)


def test_image_checks_reject_a_robotless_view():
    """The screenshot checks above fail on what a broken render shows: the background."""
    from parallel_dyn.viewer.colors import BACKGROUND_RGB, CHAIN_PALETTE
    top, bottom = (np.array(c) * 255 for c in BACKGROUND_RGB)
    ramp = np.linspace(0, 1, HEIGHT)[:, None, None]
    img = np.broadcast_to(top + (bottom - top) * ramp, (HEIGHT, WIDTH, 3)).astype(np.int16)
    assert len(np.unique(img.reshape(-1, 3), axis=0)) < 200
    for rgb in CHAIN_PALETTE:
        assert central(color_mask(img, rgb)).sum() == 0


def test_mesh_visuals_are_kept(tmp_path):
    """A robot whose URDF has a mesh is drawn with its description's visuals (auto style)."""
    import re

    from parallel_dyn.importers import load_robot
    from parallel_dyn.importers.native import robots_dir
    from parallel_dyn.viewer.geometry import visual_model
    folder = tmp_path / "meshbar"
    shutil.copytree(robots_dir() / "5bar", folder)
    (folder / "meshes").mkdir()
    v = [(0, 0, 0), (0.2, 0, 0), (0, 0.02, 0), (0, 0, 0.02)]  # a tetrahedron [m]
    facets = "".join("facet normal 0 0 0\nouter loop\n" + "".join(f"vertex {x} {y} {z}\n" for x, y, z in
                     (v[a], v[b], v[c])) + "endloop\nendfacet\n"
                     for a, b, c in [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)])
    (folder / "meshes" / "bar.stl").write_text(f"solid bar\n{facets}endsolid bar\n")
    urdf = (folder / "robot.urdf").read_text()
    meshed = re.sub(r'<geometry><cylinder [^>]*/></geometry>',
                    '<geometry><mesh filename="meshes/bar.stl"/></geometry>', urdf, count=1)
    assert meshed != urdf
    (folder / "robot.urdf").write_text(meshed)
    robot = load_robot(folder)
    gm, style = visual_model(robot)
    assert style == "description" and gm.geometryObjects[0].meshPath.endswith("bar.stl")
    assert visual_model(robot, "primitives")[1] == "primitives"
    page, _ = scene_html(robot)
    assert "_meshfile" in page
