"""Reading a robot.yaml safely: the bounded, strict YAML reader of every importer.

PyYAML's safe loader keeps the last of two equal keys silently, expands aliases
without bound (a 1 kB alias bomb) and recurses without limit; this reader refuses
each with a message naming the line (:func:`read_robot_yaml`).
"""
from __future__ import annotations

from pathlib import Path

import yaml

from ..errors import RobotDescriptionError


class _StrictLoader(yaml.SafeLoader):
    """PyYAML's safe loader that refuses a key given twice in one mapping (PyYAML keeps
    the last silently: a duplicated ``redundant`` set would replace the first)."""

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


class _DuplicateKey(Exception):
    def __init__(self, key, first: int, line: int):
        self.key, self.first, self.line = key, first, line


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


def read_robot_yaml(path: Path) -> dict:
    """A robot.yaml as a dict; RobotDescriptionError on unreadable or malformed YAML.

    Refused, each naming the line: a YAML syntax error, a key given twice in one
    mapping, a document of more nodes than the ``yaml_nodes`` limit once aliases are
    expanded (a 1 kB alias bomb), nesting too deep; a file larger than ``file_mb``
    (ResourceLimitError). A UTF-8 byte-order mark is ignored.
    """
    from ..fileio import note_input
    from ..resources import get_limit, read_limited_bytes
    note_input(path)
    where = str(path.parent)
    try:
        raw = read_limited_bytes(path, "robot description")
        text = raw.decode("utf-8-sig")
    except OSError as exc:
        raise RobotDescriptionError(where, [f"cannot read {path}: {exc.strerror or exc}"]) from None
    except UnicodeDecodeError as exc:
        raise RobotDescriptionError(where, [f"{path} is not UTF-8 text ({exc})"]) from None
    limit = get_limit("yaml_nodes")
    loader = None
    try:
        loader = _StrictLoader(text)  # its reader already refuses some characters
        node = loader.get_single_node()
        if node is not None and _expanded_size(node, limit) > limit:
            raise RobotDescriptionError(where, [
                f"{path}: the document has more than {limit:.0f} nodes once its aliases are "
                "expanded (an alias bomb?); raise the limit with --limit yaml_nodes=N if it "
                "is meant"])
        spec = loader.construct_document(node) if node is not None else None
    except _DuplicateKey as dup:
        raise RobotDescriptionError(where, [
            f"{path}:{dup.line}: the key '{dup.key}' is given twice in one mapping (first at "
            f"line {dup.first}); YAML would silently keep the last: remove one"]) from None
    except yaml.YAMLError as exc:
        raise RobotDescriptionError(where, [f"{path}: YAML syntax error: {exc}"]) from None
    except RecursionError:
        raise RobotDescriptionError(where, [f"{path}: the YAML is nested too deeply"]) from None
    finally:
        if loader is not None:
            loader.dispose()
    if not isinstance(spec, dict):
        raise RobotDescriptionError(where, [f"{path}: expected a mapping at the top level"])
    return spec
