"""Reading YAML documents safely: the bounded, strict YAML reader of every document.

PyYAML's safe loader keeps the last of two equal keys silently, expands aliases
without bound (a 1 kB alias bomb), recurses without limit, and reads ``0_0.0`` as
0.0 and ``1:30`` as 90 (YAML 1.1's underscores and base-60 numbers); this reader
refuses each with a message naming the line. Every document the library reads
goes through it: robot.yaml (:func:`read_robot_yaml`), suite manifests and design
studies (:func:`read_yaml_document`).
"""
from __future__ import annotations

from pathlib import Path

import yaml

from ..errors import RobotDescriptionError
from ..resources import get_limit, read_limited_bytes
from ..fileio import note_input


class YamlProblem(ValueError):
    """A YAML document that cannot be read; its message names the file and line."""


class _StrictLoader(yaml.SafeLoader):
    """PyYAML's safe loader that refuses a key given twice in one mapping (PyYAML keeps
    the last silently: a duplicated ``redundant`` set would replace the first), and a
    number written with YAML 1.1's digit separators ``_`` or base-60 ``:`` (``0_0.0``
    would be 0.0, ``1:30`` 90)."""

    def construct_mapping(self, node, deep=False):
        seen: dict = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            try:
                first = seen.get(key)
            except TypeError:  # an unhashable key: PyYAML's own error follows
                break
            if first is not None:
                raise _DuplicateKey(key, first, key_node.start_mark.line + 1)
            seen[key] = key_node.start_mark.line + 1
        return super().construct_mapping(node, deep=deep)

    def _plain_number(self, node) -> None:
        text = str(node.value)
        if "_" in text or ":" in text:
            raise _OddNumber(text, node.start_mark.line + 1)

    def construct_yaml_int(self, node):
        self._plain_number(node)
        return super().construct_yaml_int(node)

    def construct_yaml_float(self, node):
        self._plain_number(node)
        return super().construct_yaml_float(node)


_StrictLoader.add_constructor("tag:yaml.org,2002:int", _StrictLoader.construct_yaml_int)
_StrictLoader.add_constructor("tag:yaml.org,2002:float", _StrictLoader.construct_yaml_float)


class _DuplicateKey(Exception):
    def __init__(self, key, first: int, line: int):
        self.key, self.first, self.line = key, first, line


class _OddNumber(Exception):
    def __init__(self, text: str, line: int):
        self.text, self.line = text, line


def _expanded_size(node, limit: float) -> float:
    """Nodes of a composed YAML document with every alias expanded (memoised on the
    shared nodes, so an alias bomb is counted in linear time); stops past ``limit``."""
    sizes: dict[int, float] = {}

    def size(n) -> float:
        key = id(n)
        if key in sizes:
            return sizes[key]
        sizes[key] = float("inf")  # a recursive alias counts as unbounded
        if isinstance(n, yaml.SequenceNode):
            total = 1.0 + sum(size(c) for c in n.value)
        elif isinstance(n, yaml.MappingNode):
            total = 1.0 + sum(size(k) + size(v) for k, v in n.value)
        else:
            total = 1.0
        sizes[key] = min(total, limit + 1)
        return sizes[key]
    return size(node)


def parse_yaml_text(text: str, source: str):
    """The YAML document in ``text`` (None for an empty one), read strictly.

    Refused (:class:`YamlProblem`, naming ``source`` and the line): a YAML syntax
    error, a key given twice in one mapping, a number written with ``_`` or ``:``, a
    document of more nodes than the ``yaml_nodes`` limit once aliases are expanded (an
    alias bomb), nesting too deep.
    """
    limit = get_limit("yaml_nodes")
    loader = None
    try:
        loader = _StrictLoader(text)  # its reader already refuses some characters
        node = loader.get_single_node()
        if node is not None and _expanded_size(node, limit) > limit:
            raise YamlProblem(
                f"{source}: the document has more than {limit:.0f} nodes once its aliases are "
                "expanded (an alias bomb?); raise the limit with --limit yaml_nodes=N if it "
                "is meant")
        return loader.construct_document(node) if node is not None else None
    except _DuplicateKey as dup:
        raise YamlProblem(
            f"{source}:{dup.line}: the key '{dup.key}' is given twice in one mapping (first at "
            f"line {dup.first}); YAML would silently keep the last: remove one") from None
    except _OddNumber as odd:
        raise YamlProblem(
            f"{source}:{odd.line}: the number '{odd.text}' is written with "
            f"{'an underscore' if '_' in odd.text else 'a colon (base 60)'}; write it with "
            "digits, a point and an exponent only (e.g. 1000, 0.5, 1e-3)") from None
    except yaml.YAMLError as exc:
        raise YamlProblem(f"{source}: YAML syntax error: {exc}") from None
    except RecursionError:
        raise YamlProblem(f"{source}: the YAML is nested too deeply") from None
    finally:
        if loader is not None:
            loader.dispose()


def read_yaml_document(path: str | Path, what: str):
    """A YAML file read within the ``file_mb`` limit and :func:`parse_yaml_text`.

    Args:
        path: the file; what: its kind in messages ('suite manifest', 'design study').
    Raises:
        YamlProblem: unreadable, not UTF-8, or refused by :func:`parse_yaml_text`;
        ResourceLimitError: larger than ``file_mb`` (a device is stopped there).
    """
    path = Path(path)
    note_input(path)
    try:
        text = read_limited_bytes(path, what).decode("utf-8-sig")
    except OSError as exc:
        raise YamlProblem(f"cannot read {path}: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise YamlProblem(f"{path} is not UTF-8 text ({exc})") from None
    return parse_yaml_text(text, str(path))


def read_robot_yaml(path: Path) -> dict:
    """A robot.yaml as a dict; RobotDescriptionError on unreadable or malformed YAML.

    Refused, each naming the line: what :func:`parse_yaml_text` refuses; a file larger
    than ``file_mb`` (ResourceLimitError). A UTF-8 byte-order mark is ignored.
    """
    where = str(Path(path).parent)
    try:
        spec = read_yaml_document(path, "robot description")
    except YamlProblem as exc:
        raise RobotDescriptionError(where, [str(exc)]) from None
    if not isinstance(spec, dict):
        raise RobotDescriptionError(where, [f"{path}: expected a mapping at the top level"])
    return spec
