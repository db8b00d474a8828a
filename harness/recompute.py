"""``lf-evaluate --recompute DIR [--out NEW]``: remake a folder's tables and figures from its records file alone.

Nothing is simulated and no policy is built: the records file ([`harness.records`][]) holds every
episode's record and, in its header, what the tables need beside them ([`harness.results.Context`][]),
so [`recompute`][] writes into NEW the files [`harness.results.write`][] wrote into DIR, byte for byte
for ``leaderboard.csv``, ``leaderboard.md`` and the records file itself (the tests check the committed
folders under ``docs/results/``).  ``--success-tolerance`` and ``--compare`` apply (success is decided from
the records); the episode figures of ``DIR/figures/`` are drawn from trajectories, which records do not
hold, so they are not remade.  NEW follows ``--out``'s rules ([`harness.outfolder`][]: empty, or
``--overwrite``), and may not be DIR.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Any

from common.io import provenance
from harness import outfolder, results
from harness import records as records_file
from harness.jobs import CODE_VERSION


def load(folder: Path) -> tuple[results.Context, dict[str, Any], list[dict[str, Any]]]:
    """The context, header and records of ``folder``'s records file; ``ValueError`` in one line without one."""
    folder = Path(folder)
    path = folder / records_file.RECORDS_FILE
    if not folder.is_dir():
        raise ValueError(f"--recompute {folder}: no such folder")
    if not path.is_file():
        raise ValueError(f"--recompute {folder}: it has no {records_file.RECORDS_FILE} (an evaluation's --out "
                         f"folder writes one; an older folder's tables cannot be recomputed, run its evaluation "
                         f"again)")
    header, records = records_file.read(path)
    return results.Context.from_dict(header["tables"], str(path)), header, records


def tables(folder: Path) -> tuple[str, str]:
    """``leaderboard.md`` and ``leaderboard.csv`` of ``folder`` remade from its records, as texts (no file written)."""
    context, _header, records = load(folder)
    return results.texts(results.leaderboards(records, context), context)


def recompute(folder: Path, out: Path | None = None, overwrite: bool = False, tolerance: float | None = None,
              compare: list[tuple[str, str]] | None = None) -> tuple[dict[str, list[dict[str, Any]]], list[str]]:
    """Remake ``folder``'s tables from its records (into ``out`` when given); the boards and notices.

    ``tolerance`` replaces every suite's success tolerance, ``compare`` adds pairs to compare.
    """
    context, header, records = load(folder)
    if tolerance is not None:
        context = dataclasses.replace(context, tolerances=dict.fromkeys(context.tolerances, tolerance))
    extra = tuple(p for p in compare or [] if p not in context.compare)
    if extra:
        context = dataclasses.replace(context, compare=context.compare + extra)
    if out is None:
        return results.leaderboards(records, context), []
    out = Path(out)
    if out.resolve() == Path(folder).resolve():
        raise ValueError(f"--out {out} is the folder being recomputed; give a new folder")
    notices = outfolder.prepare(out, resume=False, overwrite=overwrite)
    origin = {k: header[k] for k in records_file.SIMULATION_FIELDS}
    meta = {"results_version": results.RESULTS_VERSION, "code_version": CODE_VERSION, "provenance": provenance(),
            "recomputed_from": str(folder), "recomputed": time.strftime("%Y-%m-%dT%H:%M:%S"),
            "simulated_with": {k: origin[k] for k in ("code_version", "provenance")}, "updated": context.updated,
            "complete": context.complete}
    with outfolder.locked(out):
        # The records file keeps the simulation's provenance, not this process's: the same records, the same bytes.
        boards = results.write(out, records, context, meta, origin)
    if (Path(folder) / "figures").is_dir():
        notices.append(f"{folder}/figures/ (the episode figures) is not remade: it is drawn from trajectories, which "
                       f"the records do not hold (evaluate the policy with --figures to draw them)")
    return boards, notices
