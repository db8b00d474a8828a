"""The analyses a finished evaluation adds to its leaderboards: paired comparisons, per-axis robustness, profiles.

[`analyses`][] computes them from the merged records and the leaderboard rows (pure: no files);
[`write`][] writes each as Markdown beside ``leaderboard.md`` and draws its figure:

* ``paired_<suite>.md`` / ``.png``: P(X better than Y) and ΔIQM for the top [`evaluation.paired.TOP`][]
  policies of every suite (and the pairs asked for with ``--compare``), [`evaluation.paired`][];
* ``robustness_scores.md``, ``robustness_success.png``: the per-axis robustness table of the robustness
  suite and the success curves it summarizes, [`evaluation.robustness_scores`][];
* ``profile_<suite>.png``: performance profiles ([`evaluation.figures.performance_profiles`][]).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from common.io import atomic_write_text
from evaluation import figures, paired, robustness_scores
from evaluation.palette import Palette
from evaluation.suites import ROBUSTNESS_GRID
from evaluation.tasks import get_scoring


def file_stem(board: str) -> str:
    """A leaderboard's name as a file-name part: ``heldout``, ``scenarios (episode set 2)`` → ``scenarios_set2``."""
    return board.replace(" (episode set ", "_set").rstrip(")")


def analyses(records: list[dict[str, Any]], boards: dict[str, list[dict[str, Any]]],
             tolerances: dict[str, float | None], compare: list[tuple[str, str]] | None = None) -> dict[str, Any]:
    """``{"paired": {board: [comparison, …]}, "robustness_scores": [row, …]}`` of a finished evaluation."""
    out: dict[str, Any] = {"paired": {}, "robustness_scores": []}
    for board, rows in boards.items():
        suite = board.split(" (episode set ")[0]
        names = [r["policy"] for r in rows]
        chosen = [r for r in records if r["suite"] == suite and r["policy"] in names]
        comparisons = paired.matrix(chosen, suite, paired.top_policies(rows))
        for x, y in compare or []:
            if x in names and y in names and not any({c["x"], c["y"]} == {x, y} for c in comparisons):
                comparisons.append(paired.compare(chosen, suite, x, y))
        comparisons = [c for c in comparisons if c["episodes"] >= paired.MIN_EPISODES]
        if comparisons:
            out["paired"][board] = comparisons
    robust = boards.get("robustness")
    if robust:
        kinds = {r["policy"]: r["kind"] for r in robust}
        chosen = [r for r in records if r["suite"] == "robustness" and r["policy"] in kinds]
        out["robustness_scores"] = robustness_scores.table(chosen, kinds, ROBUSTNESS_GRID,
                                                           tolerances.get("robustness"),
                                                           {r["policy"]: r["rank"] for r in robust})
    return out


def write(out: Path, result: dict[str, Any], records: list[dict[str, Any]], boards: dict[str, list[dict[str, Any]]],
          tolerances: dict[str, float | None], source: str, wrote: Callable[[list[Path]], None],
          palette: Palette | None = None) -> None:
    """Write the analyses' files into ``out`` (``wrote`` lists each in the folder's manifest first).

    The figures draw each policy in ``palette``'s style (default: one of every policy in ``records``), so
    that it reads alike in every figure of the run.
    """
    palette = palette or Palette.of_records(records)
    for board, rows in boards.items():
        if not rows:
            continue
        suite = board.split(" (episode set ")[0]
        stem = file_stem(board)
        units = get_scoring(rows[0].get("task", "wheel_speed")).unit
        comparisons = result["paired"].get(board)
        if comparisons:
            wrote([out / f"paired_{stem}.md", out / f"paired_{stem}.png"])
            atomic_write_text(out / f"paired_{stem}.md", paired.markdown(comparisons, board, units))
            figures.paired_matrix(comparisons, board, out / f"paired_{stem}.png")
        names = [r["policy"] for r in rows]
        chosen = [r for r in records if r["suite"] == suite and r["policy"] in names]
        wrote([out / f"profile_{stem}.png"])
        figures.performance_profiles(chosen, suite, out / f"profile_{stem}.png", names, palette)
    if result["robustness_scores"]:
        wrote([out / "robustness_scores.md", out / "robustness_success.png"])
        atomic_write_text(out / "robustness_scores.md",
                          robustness_scores.markdown(result["robustness_scores"], ROBUSTNESS_GRID, source,
                                                     ranked=True))
        names = [r["policy"] for r in boards["robustness"]]
        figures.robustness_success(records, out / "robustness_success.png", ROBUSTNESS_GRID, names,
                                   tolerances.get("robustness"), palette)
