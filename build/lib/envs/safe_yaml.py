"""YAML for files a user hands us: safe types only, and no aliases.

``yaml.safe_load`` still expands aliases, so a few hundred bytes of nested ``*a`` references
(a "billion laughs" file) grow to gigabytes when the document is walked or printed.  No file of
this project needs aliases, so :func:`load_yaml` refuses them before anything is built: the
document's size is then bounded by the text's.
"""

from __future__ import annotations

from typing import Any

import yaml


class _NoAliasLoader(yaml.SafeLoader):
    """``SafeLoader`` that raises at the first alias instead of sharing the anchored node."""

    def compose_node(self, parent: Any, index: Any) -> Any:  # noqa: D102
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            raise yaml.composer.ComposerError(None, None, f"YAML aliases (*{event.anchor}) are not accepted",
                                              event.start_mark)
        return super().compose_node(parent, index)


def load_yaml(text: str, where: str) -> Any:
    """Parse ``text``; ``ValueError`` naming ``where`` for invalid YAML or any alias."""
    try:
        return yaml.load(text, Loader=_NoAliasLoader)  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        problem = getattr(err, "problem", None) or str(err).splitlines()[0]
        at = f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
        raise ValueError(f"{where}: not valid YAML: {problem}{at}") from None
