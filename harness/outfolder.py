"""An evaluation's output folder: checked before anything runs, locked while written, and a manifest of what it holds.

Three promises rest here (README, *Evaluating*):

* **Nothing of a user's is removed.**  Every file an evaluation writes into ``--out`` is first listed
  in the folder's manifest (:data:`MANIFEST`, written atomically before the file itself, so a run killed
  between the two leaves at worst a listed file that does not exist).  ``--overwrite`` removes exactly
  the listed files and the cell files (``cells/<sha256>.json``, the only names the project gives them),
  then the folders that the removal left empty, and nothing else: a user's ``figures/my_plot.png`` or
  ``cells/notes.json`` stays.  A folder written before manifests existed loses only its ``results.json``
  (when it is one of this project's), ``leaderboard.md``/``.csv`` and cell files.
* **No system folder is written.**  ``/``, the home folder itself and the operating system's folders
  (:data:`SYSTEM_FOLDERS` and everything under them) are refused, as is an output path through a
  symbolic link that this project would write into (``cells``, ``figures``) or a result file that is a
  folder.
* **Two writers do not lose each other's work.**  Cell files are written by each process as it finishes
  them; the short step that merges the folder's cells into ``results.json`` and the leaderboards holds
  the folder's lock (:data:`LOCK`, an OS file lock through ``filelock``), and the merge reads the cells
  on disk, so whichever writer finishes last writes every cell of both (tested with two processes).
"""

from __future__ import annotations

import contextlib
import json
import os
import re
from collections.abc import Iterator
from pathlib import Path

from filelock import FileLock, Timeout

from common.io import atomic_write_text

#: The manifest of what evaluations wrote into the folder (relative POSIX paths), hidden beside the results.
MANIFEST = ".lf-evaluate-manifest.json"

#: The lock file of the folder (held only while the results are merged and written).
LOCK = ".lf-evaluate.lock"

#: How long a writer waits for another one's merge before giving up [s] (a merge takes well under a second).
LOCK_TIMEOUT_S = 120.0

#: Folders that are never an output folder, nor anything under them.
SYSTEM_FOLDERS = ("/bin", "/boot", "/dev", "/etc", "/lib", "/lib32", "/lib64", "/libx32", "/proc", "/sbin", "/sys",
                  "/usr")

#: The result files at the folder's top (always files, never folders; the records file: :mod:`harness.records`).
RESULT_FILES = ("results.json", "records.jsonl.gz", "leaderboard.md", "leaderboard.csv")

#: The sub-folders this project writes into (never symbolic links).
SUBFOLDERS = ("cells", "figures")

_CELL_NAME = re.compile(r"[0-9a-f]{64}\.json")


def check(out: Path, resume: bool, overwrite: bool) -> None:
    """Refuse an output folder that cannot be used as asked, before anything is simulated (``ValueError``)."""
    out = Path(out)
    if resume and overwrite:
        raise ValueError("--resume and --overwrite exclude each other")
    try:
        _check(out, resume, overwrite)
    except OSError as err:
        raise ValueError(f"--out {out} cannot be used ({err.strerror or err})") from None


def _check(out: Path, resume: bool, overwrite: bool) -> None:
    resolved = out.resolve()
    home = Path.home().resolve()
    if resolved == Path(resolved.anchor) or resolved == home or any(
            resolved == Path(s) or Path(s) in resolved.parents for s in SYSTEM_FOLDERS):
        raise ValueError(f"--out {out} is {'a system folder' if resolved != home else 'your home folder'}; "
                         f"give a folder of its own for the results")
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} exists and is not a folder")
    for name in SUBFOLDERS:
        path = out / name
        if path.is_symlink():
            raise ValueError(f"--out {out}: {name} is a symbolic link; this project writes there, so it must be "
                             f"a real folder (move the link away)")
        if path.exists() and not path.is_dir():
            raise ValueError(f"--out {out}: {name} is not a folder; move it away")
    for name in RESULT_FILES:
        path = out / name
        if path.is_symlink() or (path.exists() and not path.is_file()):
            raise ValueError(f"--out {out}: {name} is not a plain file; move it away")
    if out.is_dir() and _holds_anything(out) and not (resume or overwrite):
        raise ValueError(f"--out {out} is not empty; pass --resume to continue its results or --overwrite to "
                         f"replace them")


def _holds_anything(out: Path) -> bool:
    return any(p.name not in (MANIFEST, LOCK) for p in out.iterdir())


def prepare(out: Path, resume: bool, overwrite: bool) -> list[str]:
    """Check ``out``, remove what earlier evaluations wrote if ``overwrite``, prove it writable; returns notices."""
    check(out, resume, overwrite)
    out = Path(out)
    notices = remove_previous(out) if overwrite and out.is_dir() else []
    try:
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(out / ".write_test", "")
        (out / ".write_test").unlink()
    except OSError as err:
        raise ValueError(f"--out {out} is not writable ({err.strerror or err})") from None
    return notices


def listed(out: Path) -> list[str]:
    """The manifest's relative paths ([] without one); a manifest of another shape raises naming it."""
    path = Path(out) / MANIFEST
    if not path.is_file():
        return []
    try:
        data = json.loads(path.read_text())
    except (ValueError, UnicodeDecodeError, OSError) as err:
        raise ValueError(f"{path} is not this project's manifest ({err}); move it away") from None
    files = data.get("files") if isinstance(data, dict) else None
    if not isinstance(files, list) or not all(isinstance(f, str) for f in files):
        raise ValueError(f"{path} is not this project's manifest (it needs a list of files); move it away")
    return files


def _inside(out: Path, relative: str) -> Path | None:
    """``out / relative`` when it is a path strictly inside ``out`` (a crafted manifest cannot reach out)."""
    if not relative or relative.startswith("/") or "\\" in relative or ".." in Path(relative).parts:
        return None
    return out / relative


def record(out: Path, paths: list[Path]) -> None:
    """Add ``paths`` (files inside ``out`` about to be written) to the manifest; call before writing them."""
    out = Path(out)
    known = listed(out)
    new = [p.relative_to(out).as_posix() for p in map(Path, paths)]
    missing = [p for p in new if p not in known]
    if missing:
        atomic_write_text(out / MANIFEST, json.dumps({"files": known + missing}, indent=1))


def _cell_files(out: Path) -> list[Path]:
    folder = out / "cells"
    found: list[Path] = []
    for sub in (folder, folder / "stale"):
        if sub.is_dir() and not sub.is_symlink():
            found += [p for p in sub.iterdir() if _CELL_NAME.fullmatch(p.name) and p.is_file()]
    return found


def remove_previous(out: Path) -> list[str]:
    """Remove what evaluations wrote into ``out`` (module docstring) and nothing else; returns notices."""
    out = Path(out)
    manifest = listed(out)
    notices: list[str] = []
    if manifest:
        targets = [p for p in (_inside(out, f) for f in manifest) if p is not None]
    else:
        targets = [out / "leaderboard.md", out / "leaderboard.csv"] if _ours(out / "results.json") else []
        targets += [out / "results.json"] if targets else []
        if targets:
            notices.append(f"--overwrite: {out} has no manifest (written by an older version): removed its "
                           f"results.json, leaderboards and cell files; its figures are left in place")
    targets += _cell_files(out)
    folders: set[Path] = set()
    for path in targets:
        if path.is_file() or path.is_symlink():
            path.unlink()
        folders.update(p for p in path.parents if out in p.parents)
    for folder in sorted(folders, key=lambda p: len(p.parts), reverse=True):
        with contextlib.suppress(OSError):  # not empty (a user's file), or gone
            folder.rmdir()
    (out / MANIFEST).unlink(missing_ok=True)
    return notices


def _ours(path: Path) -> bool:
    """True for a results.json of this project (an object with a ``records`` list)."""
    try:
        data = json.loads(path.read_text()) if path.is_file() else None
    except (ValueError, UnicodeDecodeError, OSError):
        return False
    return isinstance(data, dict) and isinstance(data.get("records"), list)


@contextlib.contextmanager
def locked(out: Path) -> Iterator[None]:
    """Hold the folder's lock for the block (waiting up to :data:`LOCK_TIMEOUT_S` for another writer)."""
    lock = FileLock(os.fspath(Path(out) / LOCK), timeout=LOCK_TIMEOUT_S)
    try:
        lock.acquire()
    except Timeout:
        raise ValueError(f"--out {out} is being written by another evaluation that has held its lock for "
                         f"{LOCK_TIMEOUT_S:.0f} s; the cells finished so far are on disk: --resume later") from None
    try:
        yield
    finally:
        lock.release()
