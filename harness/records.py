"""The records file of an output folder: every episode's record, compressed, what its tables are remade from.

``OUT/records.jsonl.gz`` ([`RECORDS_FILE`][]) is written beside ``leaderboard.md`` every time the
folder's result files are ([`harness.results`][]), and is the one file of an evaluation meant to be
committed with its tables (``results.json`` and ``cells/`` are too large for git and ignored):
``lf-evaluate --recompute DIR`` remakes every table and record-derived figure from it without
simulating ([`harness.recompute`][]).

Layout: gzip (level 9, ``mtime`` 0, no file name: the same records give the same bytes) of UTF-8 JSON
lines.  Line 1 is the header ([`FORMAT`][], [`VERSION`][], what the tables need beside the records,
``tables``: [`harness.results.Context`][]; what made them, [`SIMULATION_FIELDS`][]; each scenario's
spec once, by hash); every further line is one record (one robot of one episode of one policy model),
keys sorted, in the deterministic order of [`harness.cells.merged_records`][]: the order the tables
summed them in, so a recomputed mean is the same float.

A record keeps every field the tables, figures and success rule read, and a field added later is kept
unless it is named here: only the per-event windows (``events``, three times the rest and read by no
table) and the integral and torque metrics no table shows ([`DROPPED_METRICS`][]) are left out, and
``scenario_spec`` is stored once per scenario in the header and put back on reading.  Measured on the
heldout suite (``pid`` and ``nominal-fl``, ``--seeds 2``): 56 kB per model's 200 episodes × 2 robots and
21 kB for the header, so today's 17 policies (27 models) take 1.5 MB and 45 models 2.6 MB.

Reading is typed: [`read`][] checks the header and every record's fields ([`FIELDS`][]: the task is
explicit, never defaulted; the success rule's scale finite; a score may be NaN, a diverged episode's, which
the tables count at the cap, [`evaluation.success.capped_score`][]) and refuses a file that breaks them
with one line naming the file, line and field.
"""

from __future__ import annotations

import gzip
import io
import json
import math
from pathlib import Path
from typing import Any

from common.io import atomic_write_bytes, scenario_hash

#: The records file's name in an output folder.
RECORDS_FILE = "records.jsonl.gz"

#: The header's ``format``: what the file is.
FORMAT = "lf-evaluate records"

#: The layout's version (a reader refuses another).
VERSION = 1

#: Record fields not kept: the per-event windowed metrics (read by no table or figure; 3x the file's size)
#: and the scenario spec (kept once per scenario in the header's ``scenarios``).
DROPPED_FIELDS = ("events", "scenario_spec")

#: Per-robot metrics not kept: the integral errors and the peak torque, shown by no table or figure.
DROPPED_METRICS = ("iae", "ise", "itae", "peak_torque")

_NONE = type(None)

#: The fields every record has and their types (bool is not an int here, nor an int a bool).
FIELDS: dict[str, tuple[type, ...]] = {
    "policy": (str,), "member": (str,), "kind": (str,), "suite": (str,), "suite_version": (int,), "task": (str,),
    "scenario": (str,), "scenario_hash": (str,), "dimension": (str, _NONE), "value": (int, float, _NONE),
    "seed": (int,), "agent": (str,), "code_version": (str,), "policy_fingerprint": (str,), "failed": (bool,),
    "reason": (str,), "score": (float,), "reference_rms": (float,), "episode_collisions": (int,),
    "string_stability": (list,), "metrics": (dict,)}

#: What the header says of the run that simulated the records: its provenance (packages, machine, commit), code
#: version, most episodes per batch (``--chunk``) and each suite's scenario hashes in the order it ran them (with
#: the chunk, the batches: [`harness.reproduce`][] re-runs an episode in its own batch).
SIMULATION_FIELDS: dict[str, type] = {"provenance": dict, "code_version": str, "chunk": int, "plan": dict}

#: The header's fields and their types.
HEADER_FIELDS: dict[str, type] = {"format": str, "version": int, "tables": dict, "scenarios": dict,
                                  **SIMULATION_FIELDS}

#: The most bytes a records file may decompress to (a file past it is refused, not read into memory).
MAX_BYTES = 1 << 30


def kept(record: dict[str, Any]) -> dict[str, Any]:
    """The part of ``record`` the file keeps (module docstring)."""
    out = {k: v for k, v in record.items() if k not in DROPPED_FIELDS}
    out["metrics"] = {k: v for k, v in record["metrics"].items() if k not in DROPPED_METRICS}
    return out


def encode(header: dict[str, Any], records: list[dict[str, Any]]) -> bytes:
    """The file's bytes: ``header`` (without ``scenarios``: added from the records) and the kept records."""
    scenarios = {r["scenario_hash"]: r["scenario_spec"] for r in records if "scenario_spec" in r}
    head = {**header, "format": FORMAT, "version": VERSION, "scenarios": dict(sorted(scenarios.items()))}
    lines = [_line(head)] + [_line(kept(r)) for r in records]
    buf = io.BytesIO()
    with gzip.GzipFile(filename="", mode="wb", fileobj=buf, compresslevel=9, mtime=0) as f:
        f.write("".join(lines).encode("utf-8"))
    return buf.getvalue()


def _line(obj: dict[str, Any]) -> str:
    # NaN stays NaN (a diverged episode's score; Python's json reads it back), as in results.json
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=True, ensure_ascii=False) + "\n"


def write(path: Path, header: dict[str, Any], records: list[dict[str, Any]]) -> None:
    """Write the records file atomically (a reader sees the old file or the new one)."""
    atomic_write_bytes(Path(path), encode(header, records))


def read(path: Path) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """The header and the records of a records file, checked (module docstring); ``ValueError`` in one line."""
    path = Path(path)
    try:
        with gzip.open(path, "rb") as f:
            data = f.read(MAX_BYTES + 1)
    except FileNotFoundError:
        raise ValueError(f"{path} does not exist") from None
    except (OSError, EOFError) as err:
        raise ValueError(f"{path} is not a gzip file of this project ({err})") from None
    if len(data) > MAX_BYTES:
        raise ValueError(f"{path} decompresses to more than {MAX_BYTES >> 20} MiB; not a records file of this "
                         f"project")
    try:
        lines = data.decode("utf-8").splitlines()
        header = json.loads(lines[0]) if lines else None
    except (UnicodeDecodeError, ValueError) as err:
        raise ValueError(f"{path}: line 1 is not a JSON header ({err})") from None
    header = _check_header(path, header)
    scenarios = header["scenarios"]
    records = []
    for n, line in enumerate(lines[1:], start=2):
        try:
            record = json.loads(line)
        except ValueError as err:
            raise ValueError(f"{path}: line {n} is not JSON ({err})") from None
        problem = problem_of(record, scenarios)
        if problem:
            raise ValueError(f"{path}: line {n}: {problem}")
        records.append({**record, "scenario_spec": scenarios[record["scenario_hash"]]})
    return header, records


def _check_header(path: Path, header: Any) -> dict[str, Any]:
    """``header`` when it is a records file's header (module docstring); ``ValueError`` in one line if not."""
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise ValueError(f"{path} is not a records file of this project (its first line must be a header with "
                         f"format {FORMAT!r})")
    if header.get("version") != VERSION:
        raise ValueError(f"{path} is a records file of version {header.get('version')!r}; this code reads version "
                         f"{VERSION}")
    bad = [k for k, t in HEADER_FIELDS.items() if not isinstance(header.get(k), t)]
    if bad:
        raise ValueError(f"{path}: the header's {', '.join(bad)} {'is' if len(bad) == 1 else 'are'} missing or of "
                         f"the wrong type")
    for h, spec in header["scenarios"].items():
        if not isinstance(spec, dict) or scenario_hash(spec) != h:
            raise ValueError(f"{path}: the header's scenario {h!r} is not the spec of that hash")
    return header


def problem_of(record: Any, scenarios: dict[str, Any]) -> str | None:
    """Why ``record`` is not a record of a records file whose header holds ``scenarios`` (None if it is one)."""
    if not isinstance(record, dict):
        return "not a JSON object"
    missing = [k for k in FIELDS if k not in record]
    if missing:
        return f"the record lacks {', '.join(missing)}"
    for key, types in FIELDS.items():
        value = record[key]
        if not isinstance(value, types) or (isinstance(value, bool) and bool not in types):
            return f"its {key} is {value!r}, not of type {' or '.join(t.__name__ for t in types)}"
    if record["scenario_hash"] not in scenarios:
        return f"its scenario_hash {record['scenario_hash']!r} is not in the header's scenarios"
    if not math.isfinite(record["reference_rms"]):
        return f"its reference_rms is {record['reference_rms']!r}, not the finite scale of the success rule"
    if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in record["string_stability"]):
        return "its string_stability is not a list of numbers"
    for name, value in record["metrics"].items():
        values = value if isinstance(value, list) else [value]
        if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in values):
            return f"its metric {name} is {value!r}, not a number or a list of numbers"
    return None
