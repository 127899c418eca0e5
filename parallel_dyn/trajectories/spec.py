"""Trajectory specifications: ``NAME[:KEY=VALUE,...]`` on the command line, mappings in YAML.

Command-line syntax (every command that takes ``--trajectory``)::

    circle                                  a builder with its defaults
    circle:size=0.2                         radius 20 % of the reach
    circle:radius=0.01,samples=2000         radius 1 cm [m], 2000 samples
    lissajous:coordinates=[x,rz],frequencies=[3,2]
    quintic:points=[[1,0],[1,1],[0,0]],amplitude=0.02
    path/to/file.csv                        a CSV file (``csv:file=...`` in full)
    csv:file=traj.csv,derivatives=spline    positions only, differentiated by a spline

Values are YAML flow values (numbers, words, ``[lists]``); commas inside brackets
do not split. The same keys are the mapping of a suite manifest entry
(``{builder: circle, size: 0.2}``, or ``{file: traj.csv}``).
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from ..errors import TrajectoryError
from .registry import builder_names


@dataclass(frozen=True)
class TrajectorySpec:
    """A builder name and its parameters (not yet checked against the builder).

    Attributes:
        builder: registry name; params: {name: value} as written.
    """

    builder: str
    params: dict = field(default_factory=dict)

    @property
    def text(self) -> str:
        """Canonical text (sorted keys, JSON values): equal specs give equal texts."""
        if not self.params:
            return self.builder
        items = ",".join(f"{k}={json.dumps(self.params[k], separators=(',', ':'))}"
                         for k in sorted(self.params))
        return f"{self.builder}:{items}"

    def __str__(self) -> str:
        return self.text


def _split_top(text: str) -> list[str]:
    parts, depth, cur = [], 0, []
    for ch in text:
        if ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        if ch == "," and depth == 0:
            parts.append("".join(cur))
            cur = []
        else:
            cur.append(ch)
    parts.append("".join(cur))
    return parts


def _parse_params(name: str, text: str) -> dict:
    params = {}
    for item in _split_top(text):
        if not item.strip():
            continue
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise TrajectoryError(f"trajectory '{name}': '{item}' is not KEY=VALUE "
                                  "(syntax NAME:KEY=VALUE,KEY=VALUE)")
        if key in params:
            raise TrajectoryError(f"trajectory '{name}': parameter '{key}' given twice")
        try:
            params[key] = yaml.safe_load(value) if value.strip() else ""
        except yaml.YAMLError:
            raise TrajectoryError(f"trajectory '{name}': cannot read the value of '{key}' "
                                  f"({value!r}); use a number, a word or a [list]") from None
        if _numeric(params[key]) and ("_" in value or ":" in value):  # YAML 1.1: 0_0.0, 1:30
            raise TrajectoryError(f"trajectory '{name}': the value of '{key}' ({value.strip()!r}) "
                                  "is a number written with '_' or ':'; give digits, a point "
                                  "and an exponent only (e.g. 0.5, 1e-3)")
    return params


def _numeric(value) -> bool:
    """A number, or a list holding one (a YAML list of numbers)."""
    if isinstance(value, list):
        return any(_numeric(v) for v in value)
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def parse_spec(text: str) -> TrajectorySpec:
    """A command-line trajectory argument as a spec (see the module docstring).

    A registered builder name (before any ':') wins over a file of the same name;
    write ``./NAME`` for such a file. Anything else is a CSV file path.

    Raises:
        TrajectoryError: malformed parameters, or a word that is neither a builder
        nor an existing file (the builders are listed).
    """
    text = str(text).strip()
    names = builder_names()
    head, sep, rest = text.partition(":")
    if head in names:
        return TrajectorySpec(head, _parse_params(head, rest) if sep else {})
    path = Path(text)
    if path.is_file() or path.suffix.lower() == ".csv":
        return TrajectorySpec("csv", {"file": text})
    raise TrajectoryError(f"'{text}' is neither a trajectory builder nor an existing CSV file; "
                          f"builders: {', '.join(names)} (syntax NAME:KEY=VALUE,...; see "
                          "docs/trajectories.md)")


def spec_from_mapping(entry) -> TrajectorySpec:
    """A manifest entry as a spec: a string (as on the command line), or a mapping
    ``{builder: NAME, KEY: VALUE, ...}`` or ``{file: PATH, ...}``.

    Raises:
        TrajectoryError: an entry of another type, or a mapping without 'builder'/'file'.
    """
    if isinstance(entry, str):
        return parse_spec(entry)
    if not isinstance(entry, dict):
        raise TrajectoryError(f"a trajectory is a string or a mapping with 'builder' or 'file', "
                              f"got {entry!r}")
    entry = dict(entry)
    if "builder" in entry:
        name = entry.pop("builder")
        if not isinstance(name, str):
            raise TrajectoryError(f"trajectory 'builder' must be a name, got {name!r}")
        return TrajectorySpec(name, entry)
    if "file" in entry:
        return TrajectorySpec("csv", entry)
    raise TrajectoryError(f"a trajectory mapping needs 'builder' (a builder name) or 'file' "
                          f"(a CSV path), got keys {sorted(entry)}")
