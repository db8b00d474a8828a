"""An output folder's result files from its records: leaderboards, analyses, figures and the records file.

Everything here is a function of the records and a [`Context`][] (what a table needs beside the
records: the suites' order, the policies' kinds and training budgets, the success tolerances, the
pairs to compare, the provenance line), so an evaluation ([`harness.runner.Runner`][], after every
batch) and a recomputation from a committed records file ([`harness.recompute`][]) write the same
bytes from the same records.  The context travels in the records file's header
([`harness.records`][]).
"""

from __future__ import annotations

import dataclasses
import json
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from common.io import json_default
from evaluation import analysis, figures
from evaluation.leaderboard import csv_text, episode_sets, markdown, table
from evaluation.palette import Palette
from evaluation.suites import ROBUSTNESS_GRID
from harness import outfolder
from harness import records as records_file


@dataclasses.dataclass(frozen=True)
class Context:
    """What an output folder's tables need beside its records (written in the records file's header)."""

    suites: tuple[str, ...]
    """The run's suites in order: their tables come first, the folder's other suites after them by name."""
    policies: tuple[str, ...]
    """The run's policies in order (which episode set of a suite is its main table, on a tie)."""
    kinds: dict[str, str]
    """Every policy's kind (the tables' ``kind`` column)."""
    training: dict[str, str]
    """Every policy's training budget (the ``training`` column; '' for none)."""
    tolerances: dict[str, float | None]
    """Each suite's success tolerance (a fraction, [`evaluation.success`][]; None: its task's default)."""
    compare: tuple[tuple[str, str], ...]
    """Pairs compared paired beside the top five (``--compare``)."""
    seeds: int
    """Noise seeds per noisy scenario (the tables' provenance line)."""
    commit: str
    """The git commit that simulated the records."""
    updated: str
    """When the files were written (``%Y-%m-%dT%H:%M:%S``; the tables print its date)."""
    complete: bool
    """Whether the run had finished (only a finished run's folder gets the analyses and figures)."""

    @property
    def source(self) -> str:
        """The provenance the tables print: commit, date and seeds."""
        return f"(commit {self.commit[:12]}, {self.updated[:10]}, seeds per noisy scenario: {self.seeds})"

    def as_dict(self) -> dict[str, Any]:
        """JSON form (the records file's ``tables``)."""
        return {**dataclasses.asdict(self), "suites": list(self.suites), "policies": list(self.policies),
                "compare": [list(p) for p in self.compare]}

    @classmethod
    def from_dict(cls, data: Any, where: str) -> Context:
        """The context of [`as_dict`][]'s form; ``ValueError`` naming ``where`` for any other shape."""
        def strings(x: Any) -> bool:
            return isinstance(x, list) and all(isinstance(s, str) for s in x)

        def mapping(x: Any, ok: Callable[[Any], bool]) -> bool:
            return isinstance(x, dict) and all(isinstance(k, str) and ok(v) for k, v in x.items())

        checks: dict[str, Callable[[Any], bool]] = {
            "suites": strings, "policies": strings,
            "kinds": lambda x: mapping(x, lambda v: isinstance(v, str)),
            "training": lambda x: mapping(x, lambda v: isinstance(v, str)),
            "tolerances": lambda x: mapping(x, lambda v: v is None or (isinstance(v, int | float)
                                                                        and not isinstance(v, bool) and v > 0)),
            "compare": lambda x: isinstance(x, list) and all(strings(p) and len(p) == 2 for p in x),
            "seeds": lambda x: isinstance(x, int) and not isinstance(x, bool) and x >= 1,
            "commit": lambda x: isinstance(x, str), "updated": lambda x: isinstance(x, str),
            "complete": lambda x: isinstance(x, bool)}
        if not isinstance(data, dict) or set(data) != set(checks):
            raise ValueError(f"{where}: its tables context needs exactly the fields {', '.join(checks)}")
        bad = [k for k, ok in checks.items() if not ok(data[k])]
        if bad:
            raise ValueError(f"{where}: its tables context's {', '.join(bad)} {'is' if len(bad) == 1 else 'are'} "
                             f"of the wrong shape")
        return cls(tuple(data["suites"]), tuple(data["policies"]), dict(data["kinds"]), dict(data["training"]),
                   dict(data["tolerances"]), tuple((x, y) for x, y in data["compare"]), data["seeds"],
                   data["commit"], data["updated"], data["complete"])


def board_names(records: list[dict[str, Any]], suites: Sequence[str]) -> list[str]:
    """The suites with a table: the run's ``suites`` first, then the folder's others by name."""
    names = list(suites)
    return names + sorted({r["suite"] for r in records} - set(names))


def leaderboards(records: list[dict[str, Any]], context: Context) -> dict[str, list[dict[str, Any]]]:
    """Leaderboard rows per suite and set of episodes (see [`harness.runner.Runner.leaderboards`][])."""
    boards: dict[str, list[dict[str, Any]]] = {}
    for suite in board_names(records, context.suites):
        groups = episode_sets(records, suite, list(context.policies)) or [[]]
        for i, group in enumerate(groups, start=1):
            chosen = [r for r in records if r["suite"] == suite and r["policy"] in group]
            boards[suite if i == 1 else f"{suite} (episode set {i})"] = table(
                chosen, suite, context.kinds, context.training, context.tolerances.get(suite))
    return boards


def texts(boards: dict[str, list[dict[str, Any]]], context: Context) -> tuple[str, str]:
    """The texts of ``leaderboard.md`` and ``leaderboard.csv`` of ``boards`` (one CSV header for every table)."""
    source = context.source
    md = "\n".join(markdown(rows, suite, source if " (episode set " not in suite else
                            f"{source}; these policies ran other episodes than those of the table "
                            f"**{suite.split(' (episode set ')[0]}**, so they are ranked only against each other")
                   for suite, rows in boards.items())
    csv = "".join(csv_text(rows, suite) if i == 0 else csv_text(rows, suite).split("\n", 1)[1]
                  for i, (suite, rows) in enumerate(boards.items()))
    return md, csv


#: The version of results.json's layout.
RESULTS_VERSION = 2


def write(out: Path, records: list[dict[str, Any]], context: Context, meta: dict[str, Any],
          simulation: dict[str, Any], partial: str = "") -> dict[str, list[dict[str, Any]]]:
    """Write every result file of ``out`` from ``records``; the boards.

    ``results.json`` (``meta``, the boards, the analyses and the records), the records file,
    ``leaderboard.md``/``.csv`` (headed by ``partial``, the PARTIAL line of a run not finished, when given);
    for a complete run also the paired comparisons, per-axis robustness scores, performance profiles,
    leaderboard dots and (robustness suite) the per-axis curves, drawn into a private temporary folder and
    installed.  Every file goes through [`harness.outfolder.write_bytes`][] (listed in the manifest first,
    no link below ``out`` followed).  The records file's header holds ``context`` and ``simulation``, what
    it says of the run that simulated the records ([`harness.records.HEADER_FIELDS`][]: provenance, code
    version, batch size, each suite's scenarios).
    """
    header = {**simulation, "tables": context.as_dict()}
    boards = leaderboards(records, context)
    tolerances = {s: context.tolerances.get(s) for s in {r["suite"] for r in records}}
    result = analysis.analyses(records, boards, tolerances, list(context.compare)) if context.complete else {}
    outfolder.write_text(out, "results.json", json.dumps({**meta, "leaderboards": boards, **result,
                                                          "records": records}, indent=1, default=json_default,
                                                         allow_nan=True))
    outfolder.write_bytes(out, records_file.RECORDS_FILE, records_file.encode(header, records))
    md, csv = texts(boards, context)
    outfolder.write_text(out, "leaderboard.md", (f"**{partial}**\n\n" if partial else "") + md)
    outfolder.write_text(out, "leaderboard.csv", (f"# {partial}\n" if partial else "") + csv)
    if context.complete:
        palette = Palette([*context.policies, *(r["policy"] for r in records)])  # one for every figure of the run
        with tempfile.TemporaryDirectory(prefix="lf-evaluate-tables-") as tmp:
            staged = Path(tmp)  # drawn apart, then installed with no link below OUT followed
            analysis.write(staged, result, records, boards, tolerances, context.source, lambda paths: None, palette)
            for suite, rows in boards.items():
                if rows and any(np.isfinite(r["iqm"]) for r in rows):
                    figures.leaderboard_dots(rows, suite, staged / f"leaderboard_{analysis.file_stem(suite)}.png",
                                             palette)
            if "robustness" in context.suites:
                figures.robustness_curves(records, staged, {k: v[1] for k, v in ROBUSTNESS_GRID.items()}, palette)
            outfolder.install(out, staged)
    return boards
