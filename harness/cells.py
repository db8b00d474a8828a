"""Evaluation cells: one episode of one policy, its key, its file, and the deterministic merge of a folder of them.

A *cell* is (policy, member model, the model's fingerprint, suite, suite version, scenario spec hash,
noise seed, code version): everything that decides its records.  Each finished cell is written
atomically as ``OUT/cells/<sha256 of its key>.json`` (``{"key": ..., "records": [...]}``), by whichever
path ran it (serially, a shard, a Ray task), so a run started on one machine can be finished on
another, and ``results.json`` and the leaderboards are rebuilt from the cell files alone
([`merged_records`][]: sorted by suite, policy, member, scenario and seed, so the merge does not
depend on the order cells finished in).  A cell's shard is its digest modulo the number of shards
(never Python's per-process ``hash()``).
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from common.io import confined_replace, confined_write_bytes, path_component, read_capped

CELLS_DIR = "cells"

#: The name of a cell file: its key's sha256 and ``.json`` (the only names the project gives cell files).
CELL_NAME = re.compile(r"[0-9a-f]{64}\.json")

#: Largest cell file read [bytes] (one episode's records: a few kB; a 50-robot formation episode, under 1 MB).
MAX_CELL_BYTES = 64 * 2**20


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
    text = json.dumps({"key": key, "records": records}, indent=1, default=_json_default, allow_nan=True)
    confined_write_bytes(Path(out), f"{CELLS_DIR}/{d}.json", text.encode())  # no link below OUT is followed
    return d


def _json_default(obj: Any) -> Any:
    if hasattr(obj, "tolist"):
        return obj.tolist()
    raise TypeError(f"not JSON serializable: {type(obj).__name__}")


#: The fields of a cell's key and their types (a crafted or edited cell file is refused by them).
KEY_FIELDS: dict[str, type | tuple[type, ...]] = {
    "policy": str, "member": str, "policy_fingerprint": str, "suite": str, "suite_version": int,
    "scenario_hash": str, "seed": int, "code_version": str}

#: Fields every record needs (the leaderboards read them); those shared with the key must equal the key's.
RECORD_FIELDS = ("policy", "suite", "scenario_hash", "seed", "agent", "failed", "score", "metrics")

#: Where cells set aside on resume go (made by other code or another version of the policy): kept, not merged.
STALE_DIR = "stale"


def problem_of(cell: Any) -> str | None:
    """Why ``cell`` is not a cell file of this project (None if it is one)."""
    if not (isinstance(cell, dict) and isinstance(cell.get("key"), dict) and isinstance(cell.get("records"), list)):
        return "it needs a key and a list of records"
    key = cell["key"]
    if set(key) != set(KEY_FIELDS):
        return f"its key must have exactly the fields {', '.join(KEY_FIELDS)}"
    bad = [f for f, t in KEY_FIELDS.items() if not isinstance(key[f], t) or isinstance(key[f], bool)]
    if bad:
        return f"its key's {', '.join(bad)} {'is' if len(bad) == 1 else 'are'} of the wrong type"
    for i, r in enumerate(cell["records"]):
        if not isinstance(r, dict) or not set(RECORD_FIELDS) <= set(r) or not isinstance(r["metrics"], dict):
            return f"record {i} lacks one of {', '.join(RECORD_FIELDS)}"
        if any(r[f] != key[f] for f in ("policy", "suite", "scenario_hash", "seed")):
            return f"record {i} is not of the cell its key names"
        problem = _path_names_problem(r, i)
        if problem:
            return problem
    try:
        path_component(key["suite"], "its suite")  # it names files and folders: leaderboard_SUITE.png, …
    except ValueError as err:
        return str(err)
    return None


def _path_names_problem(record: dict[str, Any], i: int) -> str | None:
    """Why the fields of record ``i`` that become file names or axes (dimension, value) are unusable, else None."""
    dimension, value = record.get("dimension"), record.get("value")
    if dimension is None:
        return None
    try:
        path_component(dimension, f"record {i}'s dimension")  # robustness_DIMENSION.png
    except ValueError as err:
        return str(err)
    if not isinstance(value, int | float) or isinstance(value, bool) or not math.isfinite(value):
        return f"record {i}'s value {value!r} is not a finite number (its dimension is {dimension!r})"
    return None


def read_cell(path: Path) -> dict[str, Any]:
    """One cell file, checked (module docstring); a file that is not a cell of its own name raises naming it."""
    again = "remove it and --resume to run the cell again"
    try:
        data = read_capped(Path(path), MAX_CELL_BYTES, "a cell file", follow=False)  # no link, no 20 GB file
    except ValueError as err:
        raise ValueError(f"{err}; {again}") from None
    except OSError as err:
        raise ValueError(f"{path} cannot be read ({err.strerror or err}); {again}") from None
    try:
        cell = json.loads(data)
    except (ValueError, UnicodeDecodeError) as err:
        raise ValueError(f"{path} is not valid JSON ({err}); {again}") from None
    problem = problem_of(cell)
    if problem:
        raise ValueError(f"{path} is not a cell file of this project ({problem}); remove it and --resume to run "
                         f"the cell again")
    if digest(cell["key"]) != Path(path).stem:
        raise ValueError(f"{path}: its key's sha256 is {digest(cell['key'])[:12]}…, not its name; it was renamed "
                         f"or edited (remove it and --resume to run the cell again)")
    return cell


def _names(out: Path) -> list[str]:
    """The digests of the cell files of ``out`` (names ``<digest>.json`` in its cells folder)."""
    folder = Path(out) / CELLS_DIR
    if not folder.is_dir():
        return []
    return sorted(p.name[:-5] for p in folder.iterdir() if CELL_NAME.fullmatch(p.name))


def read_cells(out: Path) -> dict[str, dict[str, Any]]:
    """Every cell file of ``out`` by digest (files of other names, e.g. a user's notes, are not cells)."""
    return {d: read_cell(cell_path(out, d)) for d in _names(out)}


def sync(out: Path, cells: dict[str, dict[str, Any]]) -> None:
    """Bring ``cells`` up to the cell files on disk: read the files another writer added, drop those removed.

    A cell's file never changes once written (its key decides its records), so only new names are read.
    """
    names = set(_names(out))
    for d in [d for d in cells if d not in names]:
        del cells[d]
    for d in sorted(names - set(cells)):
        cells[d] = read_cell(cell_path(out, d))


def set_aside(out: Path, cell_digest: str) -> None:
    """Move an invalid cell's file into ``cells/stale/`` (nothing if it is gone already): kept, no longer merged."""
    name = f"{cell_digest}.json"
    if cell_path(out, cell_digest).is_file():
        confined_replace(Path(out), f"{CELLS_DIR}/{name}", f"{CELLS_DIR}/{STALE_DIR}/{name}")


def _order(cell: dict[str, Any]) -> tuple[Any, ...]:
    k = cell["key"]
    first = cell["records"][0] if cell["records"] else {}
    return (k["suite"], k["policy"], k["member"], str(first.get("scenario", "")), k["scenario_hash"], k["seed"])


def merged_records(cells: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    """All records of ``cells`` in the deterministic order of the module docstring."""
    return [r for cell in sorted(cells, key=_order) for r in cell["records"]]
