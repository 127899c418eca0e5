"""The package's face: ``import parallel_dyn as pd`` is light, and its names work."""
from __future__ import annotations

import subprocess
import sys

import pytest

import parallel_dyn as pd


def test_import_is_light():
    """Importing the package loads neither Pinocchio nor NumPy-heavy modules."""
    code = ("import sys, parallel_dyn; "
            "print(','.join(m for m in ('pinocchio', 'proxsuite', 'mujoco', 'matplotlib', "
            "'numpy') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


@pytest.mark.parametrize("name", sorted(set(pd.__all__) - {"__version__"}))
def test_every_public_name_resolves(name):
    assert getattr(pd, name) is not None


def test_unknown_name_lists_the_public_ones():
    with pytest.raises(AttributeError, match="load_robot"):
        pd.no_such_thing  # noqa: B018


def test_the_docstring_example_runs():
    """The example at the top of parallel_dyn/__init__.py, run as written."""
    example = pd.__doc__.split("::", 1)[1].split("\n\n")[1]
    exec(compile("\n".join(line[4:] for line in example.splitlines()), "example", "exec"), {})


def test_results_convert_to_a_dataframe(rrr, spiral):
    """Optional pandas: the DataFrame holds the same numbers as the arrays."""
    pandas = pytest.importorskip("pandas", reason="pandas is optional (not installed)")
    res = pd.inverse_dynamics(rrr, spiral, "min-force")
    df = res.to_dataframe()
    assert isinstance(df, pandas.DataFrame) and len(df) == len(res.t)
    assert (df["tau_A3 [N*m]"].to_numpy() == res.tau[:, 2]).all()
    assert (df[f"{res.passive_joints[0]}_fy [N]"].to_numpy()
            == res.joint_force(res.passive_joints[0])[:, 1]).all()


def test_trajectory_csv_keeps_every_task_column(tmp_path, rrr):
    """Columns are never dropped silently: the header gives the coordinates, and a file
    with a coordinate the robot lacks is refused naming it."""
    from parallel_dyn.errors import TrajectoryError
    path = tmp_path / "traj.csv"
    header, table = pd.reference_spiral(20).to_csv_rows()
    import numpy as np
    extra = np.column_stack([table, np.zeros((len(table), 3))])
    np.savetxt(path, extra, delimiter=",", header=",".join(header + ["rz", "vrz", "arz"]),
               comments="")
    assert pd.load_trajectory_csv(path).coordinates == ("x", "y", "rz")
    with pytest.raises(TrajectoryError, match=r"\['rz'\].*would be ignored"):
        pd.load_trajectory_csv(path, robot=rrr)
    np.savetxt(path, table, delimiter=",", header=",".join(header), comments="")
    traj = pd.load_trajectory_csv(path, robot=rrr)
    assert traj.coordinates == ("x", "y") and np.array_equal(traj.x, table[:, 1:3])


def test_the_package_is_typed_and_wheels_carry_the_marker():
    """PEP 561: parallel_dyn/py.typed is in the package folder, which the wheel copies
    whole (scikit-build-core's wheel.packages) unless a pattern of pyproject.toml
    excludes it."""
    import fnmatch
    from pathlib import Path
    tomllib = pytest.importorskip("tomllib")
    assert (Path(pd.__file__).parent / "py.typed").is_file()
    pyproject = Path(__file__).resolve().parents[1] / "pyproject.toml"
    data = tomllib.loads(pyproject.read_text(encoding="utf-8"))
    config = data["tool"]["scikit-build"]
    assert config["wheel"]["packages"]["parallel_dyn"] == "parallel_dyn"
    patterns = config.get("sdist", {}).get("exclude", []) + config["wheel"].get("exclude", [])
    assert not any(fnmatch.fnmatch("parallel_dyn/py.typed", p) for p in patterns)
    assert "Typing :: Typed" in data["project"]["classifiers"]


@pytest.mark.parametrize("name", ["load_robot", "reference_spiral", "load_trajectory_csv",
                                  "track", "workspace_map", "inverse_dynamics", "simulate",
                                  "verify"])
def test_public_functions_are_annotated(name):
    """Every parameter and the return of the face's functions have type hints, and the
    hints resolve (typing.get_type_hints evaluates them)."""
    import inspect
    import typing
    f = getattr(pd, name)
    hints = typing.get_type_hints(f)
    params = [p for p, v in inspect.signature(f).parameters.items()
              if v.kind not in (v.VAR_POSITIONAL, v.VAR_KEYWORD)]
    assert [p for p in params if p not in hints] == [] and "return" in hints, name
