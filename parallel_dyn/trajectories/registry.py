"""The registry of trajectory builders: a name, a function, its typed parameters.

A builder is a function ``fn(context, *, samples=..., duration=..., ...)`` of a
:class:`~parallel_dyn.trajectories.context.BuildContext` and keyword-only
parameters with type hints and defaults, returning a
:class:`~parallel_dyn.trajectories.base.TaskTrajectory` (task space) or a
:class:`~parallel_dyn.kinematics.solvers.KinematicTrajectory` (joint space).
Adding one is one file with a function decorated by ``@register("name")`` and one
import line in :mod:`parallel_dyn.trajectories.builders`.

Parameters are checked against the hints before any work (unknown names, wrong
types: every problem at once), by the command line and by suite manifests alike.
Supported hints: ``int``, ``float``, ``bool``, ``str``, ``list[...]`` of those (or of
lists), and ``X | None``. A float may be written as an int or as a string such as
``1e-2`` (YAML 1.1 reads those as strings).
"""
from __future__ import annotations

import inspect
import types
import typing
from collections.abc import Callable
from dataclasses import dataclass, field

from ..errors import TrajectoryError, UnknownNameError


@dataclass(frozen=True)
class Parameter:
    """One builder parameter: its name, type hint, default and help text."""

    name: str
    hint: object
    default: object
    help: str = ""

    @property
    def type_name(self) -> str:
        return type_name(self.hint)


@dataclass(frozen=True)
class Builder:
    """A registered builder.

    Attributes:
        name: registry name; function: the builder; kind: 'task', 'joint', 'auto' or 'file';
        summary: one line; parameters: {name: Parameter}, in signature order. (kind 'auto':
        task or joint space, the builder decides.)
    """

    name: str
    function: Callable
    kind: str
    summary: str
    parameters: dict = field(default_factory=dict)

    def __call__(self, context, **params):
        return self.function(context, **check_parameters(self.name, params))


#: Every registered builder, by name (filled by :mod:`parallel_dyn.trajectories.builders`).
BUILDERS: dict[str, Builder] = {}


def _param_help(doc: str) -> dict[str, str]:
    """'name: text' lines of a Google docstring's Args section."""
    out, cur = {}, None
    in_args = False
    for raw in (doc or "").splitlines():
        line = raw.strip()
        if line in ("Args:", "Parameters:"):
            in_args = True
            continue
        if in_args and line.endswith(":") and " " not in line:
            break
        if not in_args or not line:
            continue
        head, sep, text = line.partition(":")
        if sep and head.replace("_", "").isalnum() and " " not in head:
            cur = head
            out[cur] = text.strip()
        elif cur:
            out[cur] += " " + line
    return out


def register(name: str, *, kind: str = "task") -> Callable:
    """Decorator: add a builder function to :data:`BUILDERS` under ``name``."""
    def deco(fn: Callable) -> Callable:
        if name in BUILDERS:
            raise ValueError(f"trajectory builder '{name}' is registered twice")
        hints = typing.get_type_hints(fn)
        helps = _param_help(fn.__doc__ or "")
        params = {}
        for p in list(inspect.signature(fn).parameters.values())[1:]:
            if p.kind is not inspect.Parameter.KEYWORD_ONLY or p.default is inspect.Parameter.empty:
                raise ValueError(f"builder '{name}': parameter '{p.name}' must be keyword-only "
                                 "with a default")
            params[p.name] = Parameter(p.name, hints[p.name], p.default, helps.get(p.name, ""))
        summary = (fn.__doc__ or "").strip().splitlines()[0] if fn.__doc__ else ""
        BUILDERS[name] = Builder(name, fn, kind, summary, params)
        return fn
    return deco


def builder(name: str) -> Builder:
    """The builder of a name; raises UnknownNameError listing the valid ones."""
    if name not in BUILDERS:
        raise UnknownNameError("trajectory builder", name, BUILDERS)
    return BUILDERS[name]


def builder_names() -> list[str]:
    """Registered builder names, sorted."""
    return sorted(BUILDERS)


def type_name(hint) -> str:
    """Readable name of a supported hint ('float', 'list[str]', 'float or none')."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        return " or ".join("none" if a is type(None) else type_name(a) for a in args)
    if origin is list:
        return f"list[{type_name(args[0])}]" if args else "list"
    return getattr(hint, "__name__", str(hint))


def coerce(value, hint):
    """``value`` converted to ``hint``, or raise ValueError saying what was expected."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        wanted = []
        for a in args:
            if a is type(None):
                continue
            try:
                return coerce(value, a)
            except ValueError as exc:
                wanted.append(str(exc))
        raise ValueError(" or ".join(wanted))
    if origin is list:
        if isinstance(value, (str, bytes, dict)) or not hasattr(value, "__iter__"):
            raise ValueError(type_name(hint))
        return [coerce(v, args[0]) for v in value] if args else list(value)
    if hint is bool:
        if isinstance(value, bool):
            return value
        raise ValueError("bool (true or false)")
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError("whole number")
        return int(value)
    if hint is float:
        if isinstance(value, bool):
            raise ValueError("number")
        if isinstance(value, str):
            try:
                return float(value)
            except ValueError:
                raise ValueError("number") from None
        if isinstance(value, (int, float)):
            return float(value)
        raise ValueError("number")
    if hint is str:
        if isinstance(value, str):
            return value
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return str(value)
        raise ValueError("text")
    raise ValueError(type_name(hint))  # pragma: no cover - unsupported hint


def parameter_problems(name: str, params: dict) -> list[str]:
    """Every problem of a builder name and its parameters (empty when valid)."""
    if name not in BUILDERS:
        return [f"unknown trajectory builder '{name}'; valid: {', '.join(sorted(BUILDERS))}"]
    b = BUILDERS[name]
    problems = []
    for key, value in params.items():
        if key not in b.parameters:
            problems.append(f"trajectory '{name}': unknown parameter '{key}'; valid: "
                            f"{', '.join(b.parameters)}")
            continue
        try:
            coerce(value, b.parameters[key].hint)
        except ValueError as exc:
            problems.append(f"trajectory '{name}': parameter '{key}' must be a {exc}, "
                            f"got {value!r}")
    return problems


def check_parameters(name: str, params: dict) -> dict:
    """The parameters converted to their types; TrajectoryError listing every problem."""
    problems = parameter_problems(name, params)
    if problems:
        raise TrajectoryError("; ".join(problems))
    b = BUILDERS[name]
    return {k: coerce(v, b.parameters[k].hint) for k, v in params.items()}
