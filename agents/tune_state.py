"""Ray Tune's state in a sweep folder: hashed while Tune writes it, verified before ``--resume`` lets Tune load it.

``tune.Tuner.restore`` unpickles what it finds under ``<sweep>/tune/<experiment>/``: ``tuner.pkl``,
the newest ``experiment_state-*.json`` (trials and controller state as hex-encoded cloudpickles),
the searcher's state (``searcher-state-*.pkl``, Optuna's sampler), callback state, and a failed
trial's ``error.pkl`` when the results are gathered; a trial restored on another node copies its
run folder out of its Tune checkpoint.  Unpickling runs code, so, like a run folder's models
([`agents.runs`][]), every such file is recorded in ``<sweep>/tune_sha256.json`` (path relative to
the sweep folder → sha256) and checked before a resume:

* recorded by the driver ([`agents.tune_callback.HashTuneState`][], a Tune callback): at every step of Tune's loop,
  right after Tune saved its experiment state (a file whose size or modification time changed is
  hashed again, a file Tune removed is dropped), and once more when each experiment ends;
* verified by [`verify`][] before Ray is even started: a file with no recorded hash or another
  hash, or any symbolic link in the state, refuses the resume with one line naming it.

Only the logs a trial appends to and Tune never unpickles are left out ([`UNHASHED`][]).  A driver
killed in the instant between Tune's write and the hash leaves a file without its hash: the resume
is refused like a tampered one, and removing ``<sweep>/tune`` restarts the experiments from the run
folders, whose finished runs are kept and whose unfinished runs continue from their own verified
checkpoints.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from agents.runs import sha256
from common.io import atomic_write_text

MANIFEST = "tune_sha256.json"
TUNE = "tune"
#: Files under ``tune/`` that are not hashed: logs and JSON a trial appends to, which Tune never unpickles.
UNHASHED = ("result.json", "progress.csv", "params.json", "error.txt")
_UNHASHED_PREFIXES = ("events.out.tfevents",)


def _tracked(root: Path) -> list[Path]:
    """Every file under ``root/tune`` that must be hashed, sorted."""
    tune = root / TUNE
    if not tune.is_dir():
        return []
    return sorted(p for p in tune.rglob("*") if p.is_file() and not p.is_symlink() and p.name not in UNHASHED
                  and not p.name.startswith(_UNHASHED_PREFIXES))


def _load(root: Path) -> dict[str, Any]:
    path = root / MANIFEST
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError, RecursionError) as err:
        raise ValueError(f"{path} cannot be read ({type(err).__name__}); the sweep's Tune state cannot be verified, "
                         f"so it is not loaded: remove {root / TUNE} to restart its experiments from the run "
                         f"folders") from None
    digests = data.get("sha256") if isinstance(data, dict) else None
    if not isinstance(digests, dict) or not all(isinstance(v, str) for v in digests.values()):
        raise ValueError(f"{path} must hold {{\"sha256\": {{path: hex digest}}}}; remove {root / TUNE} to restart "
                         f"its experiments from the run folders")
    return digests


def record(root: Path, seen: dict[str, tuple[int, int]] | None = None) -> None:
    """Hash the tracked files of ``root/tune`` into ``root/tune_sha256.json`` (only changed ones when ``seen`` is kept).

    ``seen`` maps a relative path to the (size, mtime_ns) it had when last hashed; it is updated.
    """
    root = Path(root)
    path = root / MANIFEST
    digests: dict[str, str] = _load(root) if path.is_file() else {}
    seen = {} if seen is None else seen
    current: dict[str, str] = {}
    changed = False
    for file in _tracked(root):
        rel = file.relative_to(root).as_posix()
        try:
            stat = file.stat()
            key = (stat.st_size, stat.st_mtime_ns)
            if rel not in digests or seen.get(rel) != key:
                digest = sha256(file)
                changed |= digests.get(rel) != digest
                digests[rel] = digest
                seen[rel] = key
        except FileNotFoundError:  # Tune removed it (an old checkpoint) while we looked
            continue
        current[rel] = digests[rel]
    if changed or set(current) != set(digests) or not path.is_file():
        atomic_write_text(path, json.dumps({"sha256": current}, indent=1, sort_keys=True))


def symlinks(root: Path) -> list[Path]:
    """Every symbolic link in ``root/tune`` (``root/tune`` itself included), never entering a linked folder."""
    tune = Path(root) / TUNE
    if tune.is_symlink():
        return [tune]
    out: list[Path] = []
    for folder, dirs, files in os.walk(tune):  # followlinks=False: a linked folder is listed here, not entered
        out += [Path(folder) / name for name in sorted(dirs + files) if (Path(folder) / name).is_symlink()]
    return out


def verify(root: Path) -> None:
    """``ValueError`` (one line naming the file) unless every tracked file under ``root/tune`` matches its hash.

    A symbolic link anywhere in the state (a file, a folder, ``tune`` itself) is refused first: Tune would
    read what it points to, which the hashes of the files inside the folder do not cover.
    """
    root = Path(root)
    links = symlinks(root)
    if links:
        raise ValueError(f"{links[0]} is a symbolic link; Ray Tune would read what it points to, outside the "
                         f"verified state, so the resume is refused (replace it by the file itself, or remove "
                         f"{root / TUNE} to restart the experiments from the run folders)")
    files = _tracked(root)
    if not files:
        return
    if not (root / MANIFEST).is_file():
        raise ValueError(f"{root / TUNE} holds Ray Tune state but {root / MANIFEST} is missing: it would be "
                         f"unpickled unverified, so the resume is refused; remove {root / TUNE} to restart the "
                         f"experiments from the run folders (finished runs are kept)")
    digests = _load(root)
    for file in files:
        rel = file.relative_to(root).as_posix()
        expected = digests.get(rel)
        if expected is None:
            raise ValueError(f"{file}: no sha256 is recorded for it in {root / MANIFEST}; Ray Tune would unpickle "
                             f"it, so the resume is refused (remove {root / TUNE} to restart the experiments from "
                             f"the run folders)")
        if sha256(file) != expected:
            raise ValueError(f"{file}: sha256 does not match the one recorded in {root / MANIFEST}; refusing to let "
                             f"Ray Tune unpickle it (remove {root / TUNE} to restart the experiments from the run "
                             f"folders)")


#: The sweep folder whose Tune state the driver is recording (set by [`activate`][]).  What Tune pickles of
#: the callback holds no path: a restored callback records the folder being resumed, wherever it was moved.
ACTIVE: Path | None = None


def activate(root: Path | None) -> None:
    """Make ``root`` the sweep folder [`agents.tune_callback.HashTuneState`][] records (None: none)."""
    global ACTIVE
    ACTIVE = None if root is None else Path(root)


def record_active(seen: dict[str, tuple[int, int]]) -> None:
    """[`record`][] the [`ACTIVE`][] sweep folder, if any."""
    if ACTIVE is not None and os.path.isdir(ACTIVE):
        record(ACTIVE, seen)
