"""How a suite manifest names a robot: a catalog name, a folder, or a generator call.

A generator is a family of :mod:`parallel_dyn.model.generators.registry` (the names
``generate`` and design studies use; the older ``planar_rrr``, ``five_bar`` and
``platform_rrr`` are its aliases, kept as the manifest wrote them in the results).

Robots are loaded on the worker that runs them, once per process (memoised by
their description), never pickled with every task.
"""
from __future__ import annotations

import dataclasses
import functools
import json
import tempfile
import typing
import warnings
from dataclasses import dataclass
from pathlib import Path

from ...model.generators.registry import GENERATORS, canonical_name, get_generator
from ...importers import load_robot
from ...errors import RobotDescriptionError


def _generator(name: str):
    g = get_generator(name)
    return g.parameters, g.writer


def generator_problems(name: str, params) -> list[str]:
    """Every problem of a generator call (unknown family, unknown or mistyped parameters)."""
    if canonical_name(name) is None:
        return [f"unknown generator '{name}'; valid: {', '.join(sorted(GENERATORS))}"]
    if not isinstance(params, dict):
        return [f"generator '{name}': 'params' must be a mapping, got {params!r}"]
    cls, _ = _generator(name)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    hints = typing.get_type_hints(cls)
    problems = []
    for k, v in params.items():
        if k not in fields:
            problems.append(f"generator '{name}': unknown parameter '{k}'; valid: {', '.join(fields)}")
            continue
        try:
            _convert(v, hints[k])
        except (TypeError, ValueError):
            problems.append(f"generator '{name}': parameter '{k}' must be {_describe(hints[k])}, "
                            f"got {v!r}")
    return problems


def _describe(hint) -> str:
    origin = typing.get_origin(hint)
    if origin is tuple:
        return "a list"
    if hint is float or float in typing.get_args(hint):
        return "a number"
    return str(hint)


def _convert(value, hint):
    """A manifest value converted to the dataclass field's type (lists -> tuples)."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", typing.Union)):
        if value is None and type(None) in args:
            return None
        for a in args:
            if a is not type(None):
                try:
                    return _convert(value, a)
                except (TypeError, ValueError):
                    pass
        raise ValueError(value)
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise TypeError(value)
        inner = args[0] if args else float
        if len(args) > 1 and args[-1] is not Ellipsis:
            if len(value) != len(args):
                raise ValueError(value)
            return tuple(_convert(v, a) for v, a in zip(value, args))
        return tuple(_convert(v, inner) for v in value)
    if hint in (float, int):
        if isinstance(value, bool):
            raise TypeError(value)
        if isinstance(value, str):
            value = float(value)
        if not isinstance(value, (int, float)):
            raise TypeError(value)
        return hint(value) if hint is float or float(value).is_integer() else float(value)
    return value


@dataclass(frozen=True)
class RobotSource:
    """A robot as a manifest names it.

    Attributes:
        kind: 'catalog', 'folder' or 'generator'; label: the name in the results;
        ref: catalog name, folder path (absolute), or generator family;
        params: the generator's parameters as canonical JSON ('' otherwise).
    """

    kind: str
    label: str
    ref: str
    params: str = ""

    def as_dict(self) -> dict:
        out = {"kind": self.kind, "label": self.label, "ref": self.ref}
        if self.params:
            out["params"] = json.loads(self.params)
        return out

    def load(self):
        """The ParallelRobot (memoised per process)."""
        return _load(self)


#: Generated robot folders of this process (temporary; removed at exit).
_FOLDERS: list = []


@functools.lru_cache(maxsize=32)
def _load(source: RobotSource):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # model simplifications are in the robot's metadata
        if source.kind == "generator":
            cls, write = _generator(source.ref)
            hints = typing.get_type_hints(cls)
            params = {k: _convert(v, hints[k]) for k, v in json.loads(source.params).items()}
            tmp = tempfile.TemporaryDirectory(prefix="parallel_dyn-bench-robot-")
            _FOLDERS.append(tmp)  # removed when the process ends
            folder = Path(tmp.name)
            try:
                path = write(folder / source.label.replace("/", "_"), cls(**params))
            except ValueError as exc:
                raise RobotDescriptionError(source.label, [f"the generator's parameters do not "
                                                           f"assemble: {exc}"]) from None
            return dataclasses.replace(load_robot(path), name=source.label)
        robot = load_robot(source.ref)
        if source.kind == "folder":
            robot = dataclasses.replace(robot, name=source.label)
        return robot
