"""One palette for every figure of a run: each policy keeps its colour, marker and line style across figures.

A [`Palette`][] deals the styles from the run's *sorted* policy list, so two figures of one run (the
leaderboard dots, the performance profiles, the per-axis curves, the success curves) that draw the same
policy draw it alike, whichever subset of the policies each one shows and in whatever order.  The
colours are matplotlib's tab20 with its ten dark hues first and its ten light ones after
([`COLORS`][]), so that neighbours in the sorted list (``neurorobust``, ``neurorobust-lp``, …) differ
in hue and not only in shade; the markers ([`MARKERS`][], seven: a number prime to twenty) cycle
beside them, so the first 140 policies of a run get distinct (colour, marker) pairs and the 21st policy,
which shares the first one's colour, is told apart by its marker.  The line style says what a policy is
([`line_style`][]): learned policies dashed, the oracle (it reads ground truth) dotted, the rest solid.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from typing import Any

from common.kinds import is_learned
from evaluation.leaderboard import reads_truth

#: tab20's dark hues, then its light ones (the order a run's sorted policies are given them in).
COLORS: tuple[str, ...] = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
                           "#bcbd22", "#17becf", "#aec7e8", "#ffbb78", "#98df8a", "#ff9896", "#c5b0d5", "#c49c94",
                           "#f7b6d2", "#c7c7c7", "#dbdb8d", "#9edae5")
#: Matplotlib markers dealt beside the colours (seven, prime to the twenty colours).
MARKERS: tuple[str, ...] = ("o", "s", "^", "D", "v", "P", "X")


@dataclasses.dataclass(frozen=True)
class Style:
    """How one policy is drawn: a colour (hex) and a marker (a matplotlib marker code)."""

    color: str
    marker: str


class Palette:
    """The style of every policy of a run, dealt in sorted name order (see the module's docstring).

    Args:
        policies: every policy the run's figures may draw (repeats and order do not matter).
    """

    def __init__(self, policies: Iterable[str]) -> None:
        self._styles = {p: Style(COLORS[i % len(COLORS)], MARKERS[i % len(MARKERS)])
                        for i, p in enumerate(sorted(set(policies)))}

    @classmethod
    def of_records(cls, records: Iterable[dict[str, Any]]) -> Palette:
        """The palette of every policy in ``records`` (episode records or table rows: their ``policy``)."""
        return cls(r["policy"] for r in records)

    @property
    def policies(self) -> list[str]:
        """The policies, in the (sorted) order their styles were dealt."""
        return list(self._styles)

    def __contains__(self, policy: object) -> bool:
        return policy in self._styles

    def __getitem__(self, policy: str) -> Style:
        """The style of ``policy``; ``KeyError`` for a policy the run did not list (its colour would be a guess)."""
        try:
            return self._styles[policy]
        except KeyError:
            raise KeyError(f"{policy!r} is not among the palette's {len(self._styles)} policies") from None

    def color(self, policy: str) -> str:
        """The colour of ``policy`` (hex)."""
        return self[policy].color

    def marker(self, policy: str) -> str:
        """The marker of ``policy``."""
        return self[policy].marker


def line_style(policy: str, kind: str = "") -> str:
    """The line style that says what ``policy`` is: ``"--"`` learned (``kind``), ``":"`` the oracle, else ``"-"``."""
    if reads_truth(policy):
        return ":"
    return "--" if is_learned(kind) else "-"


def label(policy: str) -> str:
    """A policy's name in a legend or on an axis: starred when it reads ground truth, as in the tables."""
    return policy + ("*" if reads_truth(policy) else "")
