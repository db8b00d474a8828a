"""An evaluation's output folder: whose it is, checked before anything runs, locked while written, and its manifest.

Four promises rest here (README, *Evaluating*):

* **Only a folder of this project's is written.**  A folder is this project's when it holds the
  manifest [`MANIFEST`][] (a list of every file an evaluation wrote there), which a run writes first
  into a new or empty folder.  A non-empty folder without one (a user's ``leaderboard.md`` and
  ``notes.txt``, ``/tmp``, ``/home``) is refused in one line naming a file it holds, with ``--resume``
  and ``--overwrite`` too; so is a manifest that is a symbolic link, of another shape or larger than
  [`MAX_MANIFEST_BYTES`][].
* **Nothing of a user's is replaced or removed.**  Every file an evaluation writes into ``--out`` is
  first listed in the manifest (written atomically before the file itself, so a run killed between the
  two leaves at worst a listed file that does not exist); a file at a result name that the manifest
  does not list is a user's, and the run refuses ([`check`][], and again at the write,
  [`write_bytes`][]).  ``--overwrite`` removes exactly the listed files and the cell files
  (``cells/<sha256>.json``, the only names the project gives them), then the folders that the removal
  left empty, and nothing else: a user's ``figures/my_plot.png`` or ``cells/notes.json`` stays.  The
  writability probe is a new file of a random name (never a user's ``.write_test``).
* **No link is followed out of the folder.**  Writes, removals and moves below ``--out`` go through
  [`common.io`][]'s ``confined_*`` functions (every folder opened with ``O_NOFOLLOW``): a link planted
  at ``OUT/figures/paper/pid`` or ``OUT/sub`` (to a user's folder) is refused before anything is
  removed, and at the write.  ``/``, the home folder and the operating system's folders
  ([`SYSTEM_FOLDERS`][]) are refused outright.
* **Two writers do not lose each other's work.**  Cell files are written by each process as it finishes
  them; the short step that merges the folder's cells into ``results.json`` and the leaderboards holds
  the folder's lock ([`LOCK`][], an OS file lock through ``filelock``), and the merge reads the cells
  on disk, so whichever writer finishes last writes every cell of both.  A running evaluation also
  holds a shared lock on the folder itself ([`hold`][], ``flock``); ``--overwrite`` needs it
  exclusively, so it refuses, in one line, to remove the cells of a run still writing them.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
from collections.abc import Iterable, Iterator
from pathlib import Path

from filelock import FileLock, Timeout

from common.io import LinkRefused, confined_rmdir, confined_unlink, confined_write_bytes, path_component, read_capped
from harness.cells import CELL_NAME, CELLS_DIR, STALE_DIR

try:  # POSIX; elsewhere a run does not hold the folder (only the merge lock guards it)
    import fcntl
except ImportError:  # pragma: no cover - not on Linux or macOS
    fcntl = None  # type: ignore[assignment]

#: The manifest of what evaluations wrote into the folder (relative POSIX paths), hidden beside the results.
MANIFEST = ".lf-evaluate-manifest.json"

#: The lock file of the folder (held only while the results are merged and written).
LOCK = ".lf-evaluate.lock"

#: How long a writer waits for another one's merge before giving up [s] (a merge takes well under a second).
LOCK_TIMEOUT_S = 120.0

#: Largest manifest read [bytes] (a list of paths; a full leaderboard folder's is about 10 kB).
MAX_MANIFEST_BYTES = 16 * 2**20

#: Folders that are never an output folder, nor anything under them.
SYSTEM_FOLDERS = ("/bin", "/boot", "/dev", "/etc", "/lib", "/lib32", "/lib64", "/libx32", "/proc", "/sbin", "/sys",
                  "/usr")

#: The result files at the folder's top (always files, never folders; the records file: [`harness.records`][]).
RESULT_FILES = ("results.json", "records.jsonl.gz", "leaderboard.md", "leaderboard.csv")

#: The sub-folders this project writes into (never symbolic links).
SUBFOLDERS = ("cells", "figures")


def check(out: Path, resume: bool, overwrite: bool, planned: Iterable[str] = ()) -> None:
    """Refuse an output folder that cannot be used as asked, before anything is simulated (``ValueError``).

    ``planned``: relative paths the run will write (beyond [`RESULT_FILES`][]); one that exists and
    that the manifest does not list is a user's file, and refused.
    """
    out = Path(out)
    if resume and overwrite:
        raise ValueError("--resume and --overwrite exclude each other")
    try:
        _check(out, resume, overwrite, [*RESULT_FILES, *planned])
    except OSError as err:
        raise ValueError(f"--out {out} cannot be used ({err.strerror or err})") from None


def _check(out: Path, resume: bool, overwrite: bool, planned: list[str]) -> None:
    resolved = out.resolve()
    home = Path.home().resolve()
    if resolved == Path(resolved.anchor) or resolved == home or any(
            resolved == Path(s) or Path(s) in resolved.parents for s in SYSTEM_FOLDERS):
        raise ValueError(f"--out {out} is {'a system folder' if resolved != home else 'your home folder'}; "
                         f"give a folder of its own for the results")
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} exists and is not a folder")
    if not out.is_dir():
        return  # a new folder: made, and its manifest written, by prepare
    manifest = out / MANIFEST
    if not manifest.is_symlink() and not manifest.exists():
        foreign = sorted(p.name for p in out.iterdir() if p.name != LOCK)
        if foreign:
            named = next((n for n in (*RESULT_FILES, *planned) if n in foreign), foreign[0])
            raise ValueError(f"--out {out} holds {named}, which is not a results file of this project (the folder "
                             f"has no {MANIFEST}: lf-evaluate did not make it, so it writes nothing there, "
                             f"--resume and --overwrite included); give a new or empty folder")
        return
    files = listed(out)  # a manifest that is a link, too large or of another shape raises here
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
    for relative in files:
        link = _link_on_the_way(out, relative)
        if link:
            raise ValueError(f"--out {out}: {link} is a symbolic link; this project neither writes nor removes "
                             f"through links (move it away)")
    known = set(files)
    for relative in planned:
        path = out / relative
        if relative not in known and (path.is_symlink() or path.exists()):
            raise ValueError(f"--out {out}: {relative} is not listed in its {MANIFEST}, so it is not this project's "
                             f"file; move it away (nothing was written)")
    if _holds_anything(out) and not (resume or overwrite):
        raise ValueError(f"--out {out} is not empty; pass --resume to continue its results or --overwrite to "
                         f"replace them")


def _link_on_the_way(out: Path, relative: str) -> str | None:
    """The first folder of ``relative`` below ``out`` (or the file itself) that is a symbolic link, else None."""
    parts = relative.split("/")
    for i in range(len(parts)):
        if (out / Path(*parts[:i + 1])).is_symlink():
            return "/".join(parts[:i + 1])
    return None


def _holds_anything(out: Path) -> bool:
    return any(p.name not in (MANIFEST, LOCK) for p in out.iterdir())


def prepare(out: Path, resume: bool, overwrite: bool, planned: Iterable[str] = ()) -> list[str]:
    """Check ``out``, remove what earlier evaluations wrote if ``overwrite``, prove it writable; returns notices.

    A new or empty folder gets its (empty) manifest here: from now on it is this project's.  Removing
    takes the folder exclusively ([`hold`][]) and its merge lock: a run still writing there is refused.
    """
    check(out, resume, overwrite, planned)
    out = Path(out)
    notices: list[str] = []
    try:
        out.mkdir(parents=True, exist_ok=True)
        if overwrite and (out / MANIFEST).exists():
            with hold(out, exclusive=True), locked(out):
                notices = remove_previous(out)
        if not (out / MANIFEST).exists():
            confined_write_bytes(out, MANIFEST, json.dumps({"files": []}).encode())
        probe = confined_write_bytes(out, f".lf-evaluate-write-test-{os.urandom(8).hex()}", b"")
        confined_unlink(out, probe.name)  # a name of its own: a user's file is never the probe
    except OSError as err:
        raise ValueError(f"--out {out} is not writable ({err.strerror or err})") from None
    return notices


def listed(out: Path) -> list[str]:
    """The manifest's relative paths ([] without one); a manifest of another shape raises naming it.

    The manifest is read without following a link and at most [`MAX_MANIFEST_BYTES`][] of it.
    """
    path = Path(out) / MANIFEST
    if not path.is_symlink() and not path.exists():
        return []
    try:
        data = json.loads(read_capped(path, MAX_MANIFEST_BYTES, "a manifest", follow=False))
    except (ValueError, UnicodeDecodeError, OSError) as err:
        raise ValueError(f"{path} is not this project's manifest ({err}); move it away") from None
    files = data.get("files") if isinstance(data, dict) else None
    if not isinstance(files, list) or not all(isinstance(f, str) for f in files):
        raise ValueError(f"{path} is not this project's manifest (it needs a list of files); move it away")
    return files


def _inside(out: Path, relative: str) -> Path | None:
    """``out / relative`` when it is a path strictly inside ``out`` (a crafted manifest cannot reach out)."""
    try:
        parts = [path_component(p, "a manifest entry") for p in relative.split("/")]
    except ValueError:
        return None
    return out.joinpath(*parts)


def record(out: Path, paths: Iterable[str]) -> None:
    """Add ``paths`` (relative POSIX names of files about to be written into ``out``) to the manifest, before them.

    A path not yet listed where a file (or link) already is belongs to someone else: ``ValueError`` naming
    it, and nothing is listed.
    """
    out = Path(out)
    known = listed(out)
    missing = list(dict.fromkeys(p for p in paths if p not in known))
    for relative in missing:
        path = out / relative
        if path.is_symlink() or path.exists():
            raise ValueError(f"--out {out}: {relative} is not listed in its {MANIFEST}, so it is not this "
                             f"project's file; it is left as it is (move it away, then --resume: the finished "
                             f"cells are kept)")
    if missing:
        confined_write_bytes(out, MANIFEST, json.dumps({"files": known + missing}, indent=1).encode())


def write_bytes(out: Path, relative: str, data: bytes) -> Path:
    """List ``relative`` in the manifest, then write it inside ``out`` atomically (no link followed)."""
    record(out, [relative])
    return confined_write_bytes(out, relative, data)


def write_text(out: Path, relative: str, text: str) -> Path:
    """Text twin of [`write_bytes`][] (UTF-8)."""
    return write_bytes(out, relative, text.encode())


def install(out: Path, staged: Path, into: str = "") -> list[Path]:
    """Copy every file under the folder ``staged`` into ``out/into/`` by [`write_bytes`][]; returns the paths.

    Figures are drawn into a private temporary folder and installed by this, so a writer that knows
    nothing of the output folder (matplotlib, [`evaluation.figures`][]) never writes into it directly.
    """
    staged = Path(staged)
    files = sorted(p for p in staged.rglob("*") if p.is_file() and not p.is_symlink())
    names = [f"{into.strip('/')}/{p.relative_to(staged).as_posix()}".lstrip("/") for p in files]
    record(out, names)
    return [confined_write_bytes(out, name, p.read_bytes()) for name, p in zip(names, files, strict=True)]


def _cell_files(out: Path) -> list[str]:
    found: list[str] = []
    for sub in (CELLS_DIR, f"{CELLS_DIR}/{STALE_DIR}"):
        folder = out / sub
        if folder.is_dir() and _link_on_the_way(out, sub) is None:
            found += [f"{sub}/{p.name}" for p in folder.iterdir()
                      if CELL_NAME.fullmatch(p.name) and p.is_file() and not p.is_symlink()]
    return found


def remove_previous(out: Path) -> list[str]:
    """Remove what evaluations wrote into ``out`` (module docstring) and nothing else; returns notices.

    Nothing is removed through a symbolic link ([`common.io.LinkRefused`][], one line).  A folder
    without a manifest (which [`check`][] refuses) loses only a results.json of this project's and
    its leaderboards and cell files.
    """
    out = Path(out)
    manifest = listed(out)
    notices: list[str] = []
    if manifest:
        targets = [f for f in manifest if _inside(out, f) is not None]
    else:
        targets = ["leaderboard.md", "leaderboard.csv"] if _ours(out / "results.json") else []
        targets += ["results.json"] if targets else []
        if targets:
            notices.append(f"--overwrite: {out} has no manifest (written by an older version): removed its "
                           f"results.json, leaderboards and cell files; its figures are left in place")
    targets += _cell_files(out)
    folders: set[str] = set()
    try:
        for relative in targets:
            confined_unlink(out, relative)
            parts = relative.split("/")[:-1]
            folders.update("/".join(parts[:i]) for i in range(1, len(parts) + 1))
    except LinkRefused as err:
        raise ValueError(f"--overwrite: {err}") from None
    for folder in sorted(folders, key=lambda p: p.count("/"), reverse=True):
        confined_rmdir(out, folder)  # kept when not empty (a user's file)
    confined_unlink(out, MANIFEST)
    return notices


def _ours(path: Path) -> bool:
    """True for a results.json of this project (an object with a ``records`` list)."""
    try:
        data = json.loads(read_capped(path, 2**31, "results.json", follow=False)) if path.is_file() else None
    except (ValueError, UnicodeDecodeError, OSError):
        return False
    return isinstance(data, dict) and isinstance(data.get("records"), list)


@contextlib.contextmanager
def locked(out: Path) -> Iterator[None]:
    """Hold the folder's lock for the block (waiting up to [`LOCK_TIMEOUT_S`][] for another writer)."""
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


class Hold:
    """A lock on the folder itself (``flock`` on its descriptor): shared by every running evaluation."""

    def __init__(self, out: Path, exclusive: bool = False) -> None:
        self.fd: int | None = None
        if fcntl is None:
            return
        fd = os.open(out, os.O_RDONLY)
        try:
            fcntl.flock(fd, (fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH) | fcntl.LOCK_NB)
        except OSError as err:
            os.close(fd)
            if err.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise ValueError(f"--out {out} is being written by another evaluation still running; "
                                 f"{'--overwrite would remove its cells' if exclusive else 'it is replacing it'}: "
                                 f"wait for it to end (or --resume to join it)") from None
            return  # a file system without flock: only the merge lock guards the folder
        self.fd = fd

    def release(self) -> None:
        """Let go of the folder (idempotent)."""
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None

    def __del__(self) -> None:  # a runner dropped without running lets go of the folder
        self.release()

    def __enter__(self) -> Hold:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def hold(out: Path, exclusive: bool = False) -> Hold:
    """Hold ``out`` while a run writes it (shared), or to remove what it holds (``exclusive``, ``--overwrite``).

    Never waits: a conflicting holder is a one-line ``ValueError``.
    """
    return Hold(Path(out), exclusive)
