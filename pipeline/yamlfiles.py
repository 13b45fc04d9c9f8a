"""YAML documents given as a path or a built-in name (layouts, protocols, the gesture library).

They are parsed by a stricter safe loader: hri's documents are small hand-written data, so
what only an attack needs is refused rather than expanded. No aliases or anchors (a
kilobyte of nested aliases expands to gigabytes), no key given twice (YAML would keep the
last one silently), nesting at most ``MAX_DEPTH`` deep and integers of at most
``MAX_DIGITS`` digits.
"""

from __future__ import annotations

import math
from importlib import resources
from pathlib import Path
from typing import Any

import yaml
from yaml.composer import ComposerError
from yaml.constructor import ConstructorError
from yaml.events import AliasEvent, CollectionStartEvent
from yaml.nodes import MappingNode, Node, ScalarNode

from pipeline.errors import UserError, clip, quote

MAX_DEPTH = 32  # hri's deepest document (a layout) nests 5 levels
MAX_DIGITS = 30  # any count or seed hri takes fits in 20


class StrictLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` without aliases, anchors or duplicate keys, and with bounded nesting."""

    def __init__(self, stream: str):
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent: Node | None, index: object) -> Node:
        event = self.peek_event()
        if isinstance(event, AliasEvent) or getattr(event, "anchor", None) is not None:
            raise ComposerError(None, None, "aliases and anchors (*name, &name) are not allowed", event.start_mark)
        self._depth += isinstance(event, CollectionStartEvent)
        if self._depth > MAX_DEPTH:
            raise ComposerError(None, None, f"nested more than {MAX_DEPTH} levels deep", event.start_mark)
        try:
            return super().compose_node(parent, index)
        finally:
            self._depth -= isinstance(event, CollectionStartEvent)

    def construct_mapping(self, node: MappingNode, deep: bool = False) -> dict:
        seen: set = set()
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge" or not isinstance(key_node, ScalarNode):
                continue  # merges and unhashable keys: the base loader's own rules
            key = self.construct_object(key_node)
            if key in seen:
                raise ConstructorError(None, None, f"the key {quote(key)} is given twice", key_node.start_mark)
            seen.add(key)
        return super().construct_mapping(node, deep)

    def construct_yaml_int(self, node: ScalarNode) -> int:
        if sum(ch.isdigit() for ch in node.value) > MAX_DIGITS:
            raise ConstructorError(None, None, f"an integer of more than {MAX_DIGITS} digits", node.start_mark)
        return super().construct_yaml_int(node)


StrictLoader.add_constructor("tag:yaml.org,2002:int", StrictLoader.construct_yaml_int)


def builtin_names(folder: str) -> list[str]:
    """The built-in documents in ``pipeline/data/<folder>/``, without their ``.yaml``."""
    root = resources.files("pipeline") / "data" / folder
    return sorted(p.name.removesuffix(".yaml") for p in root.iterdir() if p.name.endswith(".yaml"))


def parse(text: str, source: str) -> Any:
    """The YAML document ``text``; any problem is one ``UserError`` naming ``source`` and the line."""
    try:
        loader = StrictLoader(text)  # what yaml.load does, with a loader that is a SafeLoader
        try:
            return loader.get_single_data()
        finally:
            loader.dispose()
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark else ""
        problem = getattr(exc, "problem", None)
        raise UserError(f"{source}: not valid YAML{where}" + (f" ({clip(problem)})" if problem else "")) from None


def read_file(path: str | Path, what: str) -> tuple[Any, str]:
    path = Path(path)
    if not path.is_file():
        raise UserError(f"{what} file not found: {path}")
    try:
        text = path.read_text()
    except UnicodeDecodeError:
        raise UserError(f"{path}: not a YAML {what} (not UTF-8 text)") from None
    return parse(text, str(path)), str(path)


def load(spec: str | Path, folder: str, what: str) -> tuple[Any, str]:
    """(data, source name) of a YAML path, or of the built-in ``pipeline/data/<folder>/<spec>.yaml``."""
    path = Path(spec)
    if path.suffix in (".yaml", ".yml") or path.exists():
        return read_file(path, what)
    builtin = resources.files("pipeline") / "data" / folder / f"{spec}.yaml"
    if not builtin.is_file():
        raise UserError(f"unknown {what} {str(spec)!r}: not a file, and not a built-in ({', '.join(builtin_names(folder))})")
    return parse(builtin.read_text(), f"{what} {spec}"), f"{what} {spec}"


def finite(value: Any) -> float | None:
    """A document's number as a finite float; None for a bool, a non-number, NaN, +-Inf or an
    integer too large for a float (``math.isfinite`` raises on one)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    try:
        x = float(value)
    except OverflowError:
        return None
    return x if math.isfinite(x) else None
