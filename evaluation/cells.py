"""Evaluation cells: one episode of one policy, its key, its file, and the deterministic merge of a folder of them.

A *cell* is (policy, member model, the model's fingerprint, suite, suite version, scenario spec hash,
noise seed, code version): everything that decides its records.  Each finished cell is written
atomically as ``OUT/cells/<sha256 of its key>.json`` (``{"key": ..., "records": [...]}``), by whichever
path ran it (serially, a shard, a Ray task), so a run started on one machine can be finished on
another, and ``results.json`` and the leaderboards are rebuilt from the cell files alone
(:func:`merged_records`: sorted by suite, policy, member, scenario and seed, so the merge does not
depend on the order cells finished in).  A cell's shard is its digest modulo the number of shards
(never Python's per-process ``hash()``).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from evaluation.io import dump_json

CELLS_DIR = "cells"


def cell_key(policy: str, member: str, fingerprint: str, suite: str, suite_version: int, scenario_hash: str,
             seed: int, code_version: str) -> dict[str, Any]:
    """The key of one cell (module docstring)."""
    return {"policy": policy, "member": member, "policy_fingerprint": fingerprint, "suite": suite,
            "suite_version": int(suite_version), "scenario_hash": scenario_hash, "seed": int(seed),
            "code_version": code_version}


def digest(key: dict[str, Any]) -> str:
    """sha256 of the key's canonical JSON (sorted keys, no spaces)."""
    return hashlib.sha256(json.dumps(key, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def shard_of(cell_digest: str, shards: int) -> int:
    """The shard (0 … shards − 1) of a cell, from its digest."""
    return int(cell_digest[:16], 16) % shards


def cell_path(out: Path, cell_digest: str) -> Path:
    """Where a cell's file lives."""
    return Path(out) / CELLS_DIR / f"{cell_digest}.json"


def write_cell(out: Path, key: dict[str, Any], records: list[dict[str, Any]]) -> str:
    """Write one finished cell atomically; returns its digest."""
    d = digest(key)
    path = cell_path(out, d)
    path.parent.mkdir(parents=True, exist_ok=True)
    dump_json(path, {"key": key, "records": records})
    return d


def read_cells(out: Path) -> dict[str, dict[str, Any]]:
    """Every cell file of ``out`` by digest; a file that is not a cell of its own name raises naming it."""
    folder = Path(out) / CELLS_DIR
    cells: dict[str, dict[str, Any]] = {}
    if not folder.is_dir():
        return cells
    for path in sorted(folder.glob("*.json")):
        try:
            cell = json.loads(path.read_text())
        except (ValueError, UnicodeDecodeError) as err:
            raise ValueError(f"{path} is not valid JSON ({err}); remove it and --resume to run the cell again"
                             ) from None
        if not (isinstance(cell, dict) and isinstance(cell.get("key"), dict) and isinstance(cell.get("records"), list)):
            raise ValueError(f"{path} is not a cell file of this project (it needs a key and a list of records)")
        if digest(cell["key"]) != path.stem:
            raise ValueError(f"{path}: its key's sha256 is {digest(cell['key'])[:12]}…, not its name; it was renamed "
                             f"or edited (remove it and --resume to run the cell again)")
        cells[path.stem] = cell
    return cells


def remove_cell(out: Path, cell_digest: str) -> None:
    """Delete a stale cell's file (nothing if it is gone already)."""
    cell_path(out, cell_digest).unlink(missing_ok=True)


def _order(cell: dict[str, Any]) -> tuple[Any, ...]:
    k = cell["key"]
    first = cell["records"][0] if cell["records"] else {}
    return (k["suite"], k["policy"], k["member"], str(first.get("scenario", "")), k["scenario_hash"], k["seed"])


def merged_records(cells: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    """All records of ``cells`` in the deterministic order of the module docstring."""
    return [r for cell in sorted(cells, key=_order) for r in cell["records"]]
