"""Reading the YAML and JSON files a user hands us: bounded in size and depth, safe types, no aliases, no duplicates.

``yaml.safe_load`` still expands aliases, so a few hundred bytes of nested ``*a`` references
(a "billion laughs" file) grow to gigabytes when the document is walked or printed.  No file of
this project needs aliases, so [`load_yaml`][] refuses them before anything is built: the
document's size is then bounded by the text's.

The other limits, each a one-line ``ValueError`` naming the file:

* a file is at most [`MAX_FILE_BYTES`][] (16 MiB) long, checked before it is read
  ([`read_text`][]): a multi-gigabyte (or sparse) file is never loaded into memory;
* a document nests at most [`MAX_DEPTH`][] (64) mappings and lists deep, checked while it is
  parsed (YAML) or right after (JSON): no ``RecursionError``;
* a mapping names each key once: a second ``duration:`` is refused, naming the key (and the line
  in YAML), instead of silently replacing the first.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import yaml

#: Largest YAML or JSON file read [bytes]: 16 MiB (the largest shipped one is a few kB).
MAX_FILE_BYTES = 16 * 1024**2

#: Deepest nesting of mappings and lists accepted in a YAML or JSON document.
MAX_DEPTH = 64


class _NoAliasLoader(yaml.SafeLoader):
    """``SafeLoader`` that raises at the first alias, past [`MAX_DEPTH`][] and at a repeated key."""

    _depth = 0

    def compose_node(self, parent: Any, index: Any) -> Any:  # noqa: D102
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            raise yaml.composer.ComposerError(None, None, f"YAML aliases (*{event.anchor}) are not accepted",
                                              event.start_mark)
        if self.check_event(yaml.ScalarEvent):
            return super().compose_node(parent, index)
        if self._depth >= MAX_DEPTH:
            raise yaml.composer.ComposerError(None, None, f"nested more than {MAX_DEPTH} levels deep",
                                              self.peek_event().start_mark)
        self._depth += 1
        try:
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_mapping(self, node: Any, deep: bool = False) -> Any:  # noqa: D102
        if isinstance(node, yaml.MappingNode):
            seen: set[Any] = set()
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue
                key = self.construct_object(key_node, deep=True)
                try:
                    repeated = key in seen
                except TypeError:  # an unhashable key: the base class names it
                    continue
                if repeated:
                    raise yaml.constructor.ConstructorError(None, None, f"duplicate key {key!r}", key_node.start_mark)
                seen.add(key)
        return super().construct_mapping(node, deep=deep)


def load_yaml(text: str, where: str) -> Any:
    """Parse ``text``; ``ValueError`` naming ``where`` for invalid YAML, an alias, a repeated key or deep nesting."""
    try:
        return yaml.load(text, Loader=_NoAliasLoader)  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        problem = getattr(err, "problem", None) or str(err).splitlines()[0]
        at = f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
        raise ValueError(f"{where}: not valid YAML: {problem}{at}") from None
    except (ValueError, OverflowError) as err:  # a scalar its constructor refuses (an int of 5 000 digits)
        raise ValueError(f"{where}: not valid YAML: {str(err).splitlines()[0]}") from None


def unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    """A JSON object's pairs as a dict (``json.loads``' ``object_pairs_hook``); ``ValueError`` for a repeated key."""
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise ValueError(f"duplicate key {key!r}")
        out[key] = value
    return out


def _depth(document: Any) -> int:
    """How deeply ``document`` nests dicts and lists (a scalar: 0), walked without recursion."""
    deepest, stack = 0, [(document, 1)]
    while stack:
        node, level = stack.pop()
        children = node.values() if isinstance(node, dict) else node if isinstance(node, list) else None
        if children is None:
            continue
        deepest = max(deepest, level)
        if level <= MAX_DEPTH:
            stack.extend((child, level + 1) for child in children)
    return deepest


def load_json(text: str, where: str) -> Any:
    """Parse ``text`` as JSON; ``ValueError`` naming ``where`` if invalid, with a repeated key or nested too deep."""
    try:
        document = json.loads(text, object_pairs_hook=unique_keys)
    except RecursionError:
        raise ValueError(f"{where}: not valid JSON: nested more than {MAX_DEPTH} levels deep") from None
    except ValueError as err:
        raise ValueError(f"{where}: not valid JSON: {err}") from None
    if _depth(document) > MAX_DEPTH:
        raise ValueError(f"{where}: not valid JSON: nested more than {MAX_DEPTH} levels deep")
    return document


def read_text(path: str | Path, limit: int = MAX_FILE_BYTES) -> str:
    """The text of file ``path`` (UTF-8), refused with ``ValueError`` naming it if larger than ``limit`` bytes.

    The size is checked before anything is read, and at most ``limit + 1`` bytes are ever read (a file
    growing meanwhile is refused too).
    """
    path = Path(path)
    try:
        if not path.is_file():
            raise ValueError(f"{path}: not a file")
        size = path.stat().st_size
        if size > limit:
            raise ValueError(f"{path}: {_size(size)}, larger than the {_size(limit)} a YAML or JSON file may be")
        with path.open("rb") as handle:
            data = handle.read(limit + 1)
    except OSError as err:
        raise ValueError(f"{path}: cannot be read ({err.strerror or err})") from None
    if len(data) > limit:
        raise ValueError(f"{path}: larger than the {_size(limit)} a YAML or JSON file may be")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ValueError(f"{path}: cannot be read (not UTF-8 text: {err.reason} at byte {err.start})") from None


def load_file(path: str | Path) -> Any:
    """The document of a ``.json`` file (JSON) or any other (YAML), with every check of this module."""
    text = read_text(path)
    return load_json(text, str(path)) if Path(path).suffix.lower() == ".json" else load_yaml(text, str(path))


def _size(n: int) -> str:
    if n >= 1024**3:
        return f"{n / 1024**3:.1f} GiB"
    return f"{n / 1024**2:.0f} MiB" if n >= 1024**2 else f"{n:,} bytes"
