"""Result files: atomic writes, writes confined to a folder (no symbolic link followed), and provenance.

[`atomic_write_bytes`][] writes any path atomically.  The ``confined_*`` functions write, replace and
remove files *inside* a root folder (an evaluation's ``--out``) without following a symbolic link below
the root: every folder between the root and the file is opened with ``O_NOFOLLOW`` relative to its
parent's descriptor, so a link planted at ``OUT/figures/x`` (to a user's folder) or a manifest that is a
link makes the call raise instead of writing or deleting outside the root.  The root itself may be a
link (the user named it).  Every relative path is checked component by component with
[`path_component`][].
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import platform
import stat
import subprocess
import tempfile
from collections.abc import Iterator
from importlib import metadata
from pathlib import Path
from typing import Any

_PACKAGES = ("numpy", "scipy", "numba", "gymnasium", "pettingzoo", "stable-baselines3", "torch", "matplotlib")


def _umask_mode() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


PATH_COMPONENT_MAX = 100
"""Longest user-supplied name (characters) that [`path_component`][] accepts as one folder or file name."""


def path_component(text: str, what: str) -> str:
    r"""Return ``text`` unchanged if it is safe as ONE path component, else raise ValueError naming ``what``.

    A user string that becomes a folder or file name (a sweep name, a study, a policy's figure folder) must
    stay inside the folder it is joined to: refused are the empty string, ``.``, ``..``, any ``/`` or ``\``,
    NUL and other control characters, and names longer than [`PATH_COMPONENT_MAX`][] characters.
    """
    if not isinstance(text, str):
        raise ValueError(f"{what} must be a string, got {type(text).__name__}")
    if text in ("", ".", ".."):
        raise ValueError(f"{what} {text!r} must be a plain folder name (not empty, '.' or '..')")
    if len(text) > PATH_COMPONENT_MAX:
        raise ValueError(f"{what} is {len(text)} characters long; at most {PATH_COMPONENT_MAX} are allowed")
    bad = sorted({c for c in text if c in "/\\" or ord(c) < 32 or ord(c) == 127})
    if bad:
        shown = ", ".join(repr(c) for c in bad)
        raise ValueError(f"{what} {text!r} must be a plain folder name, without {shown}")
    return text


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder, fsync and a rename.

    A reader (or a run killed halfway) sees the old file or the new one, never half of one.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, _umask_mode())  # mkstemp makes 0600 files; results are ordinary files
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_text(path: Path, text: str) -> None:
    """Text twin of [`atomic_write_bytes`][] (UTF-8)."""
    atomic_write_bytes(path, text.encode())


class LinkRefused(ValueError):
    """A symbolic link (or another non-folder) was met where a confined write or removal needed a real folder."""


_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)
_DIRECTORY = getattr(os, "O_DIRECTORY", 0)


def _parts(relative: str | Path) -> list[str]:
    """The components of ``relative``, each checked by [`path_component`][] (no ``..``, no absolute path)."""
    text = Path(relative).as_posix() if isinstance(relative, Path) else relative
    if not text or text.startswith("/"):
        raise ValueError(f"{text!r} is not a path inside the folder")
    return [path_component(part, "a path component") for part in text.split("/")]


@contextlib.contextmanager
def _confined_folder(root: Path, folders: list[str], create: bool) -> Iterator[int]:
    """A descriptor of ``root/folders…``, each folder below ``root`` opened without following a link."""
    fd = os.open(root, os.O_RDONLY | _DIRECTORY)
    try:
        for i, name in enumerate(folders):
            if create:
                with contextlib.suppress(FileExistsError):
                    os.mkdir(name, dir_fd=fd)
            try:
                child = os.open(name, os.O_RDONLY | _DIRECTORY | _NOFOLLOW, dir_fd=fd)
            except OSError as err:
                if err.errno in (errno.ELOOP, errno.ENOTDIR, errno.EMLINK):
                    where = "/".join(folders[:i + 1])
                    raise LinkRefused(f"{root}/{where} is a symbolic link or not a folder; nothing is written or "
                                      f"removed through it (move it away)") from None
                raise
            os.close(fd)
            fd = child
        yield fd
    finally:
        os.close(fd)


def confined_write_bytes(root: Path, relative: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``root/relative`` atomically, following no link below ``root``; returns the path.

    Missing folders are made; a folder on the way or the file itself that is a symbolic link raises
    [`LinkRefused`][] (the link, and what it points to, are left as they were).
    """
    *folders, name = _parts(relative)
    with _confined_folder(Path(root), folders, create=True) as fd:
        with contextlib.suppress(FileNotFoundError):
            if stat.S_ISLNK(os.stat(name, dir_fd=fd, follow_symlinks=False).st_mode):
                raise LinkRefused(f"{Path(root) / relative} is a symbolic link; it is not written through (move "
                                  f"it away)")
        tmp = f".{name[:60]}.{os.urandom(6).hex()}.tmp"
        try:
            handle = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | _NOFOLLOW, _umask_mode(), dir_fd=fd)
            try:
                with os.fdopen(handle, "wb") as f:
                    f.write(data)
                    f.flush()
                    os.fsync(f.fileno())
                os.replace(tmp, name, src_dir_fd=fd, dst_dir_fd=fd)
            except BaseException:
                with contextlib.suppress(OSError):
                    os.unlink(tmp, dir_fd=fd)
                raise
        except OSError as err:
            if err.filename is None:  # "No space left on device" says which file it was writing
                raise OSError(err.errno, err.strerror, str(Path(root) / relative)) from None
            raise
    return Path(root) / relative


def confined_unlink(root: Path, relative: str | Path) -> bool:
    """Remove the file (or symbolic link itself) ``root/relative``, following no link below ``root``.

    Returns False when it does not exist; a folder on the way that is a link raises [`LinkRefused`][].
    A folder at that name is left alone (False).
    """
    *folders, name = _parts(relative)
    try:
        with _confined_folder(Path(root), folders, create=False) as fd:
            mode = os.stat(name, dir_fd=fd, follow_symlinks=False).st_mode
            if stat.S_ISDIR(mode):
                return False
            os.unlink(name, dir_fd=fd)
            return True
    except FileNotFoundError:
        return False


def confined_rmdir(root: Path, relative: str | Path) -> bool:
    """Remove the folder ``root/relative`` if it is empty and a real folder (no link followed); True if removed."""
    *folders, name = _parts(relative)
    try:
        with _confined_folder(Path(root), folders, create=False) as fd:
            if not stat.S_ISDIR(os.stat(name, dir_fd=fd, follow_symlinks=False).st_mode):
                return False
            os.rmdir(name, dir_fd=fd)
            return True
    except OSError:  # not empty (a user's file), gone, or a link on the way
        return False


def confined_replace(root: Path, source: str | Path, target: str | Path) -> None:
    """Move ``root/source`` to ``root/target`` (both inside ``root``; folders made; no link below ``root`` followed)."""
    *src_folders, src_name = _parts(source)
    *dst_folders, dst_name = _parts(target)
    with _confined_folder(Path(root), src_folders, create=False) as src, \
            _confined_folder(Path(root), dst_folders, create=True) as dst:
        os.replace(src_name, dst_name, src_dir_fd=src, dst_dir_fd=dst)


def read_capped(path: Path, limit: int, what: str, follow: bool = True) -> bytes:
    """The bytes of file ``path``, refused (``ValueError`` naming it and ``what``) past ``limit`` bytes.

    The size is checked before reading and at most ``limit + 1`` bytes are read (a file growing meanwhile
    is refused too).  ``follow=False``: a symbolic link at ``path`` is refused, not read through.
    """
    try:
        # O_NONBLOCK: a FIFO at the name is refused below instead of waiting for a writer forever
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | (0 if follow else _NOFOLLOW))
    except OSError as err:
        if not follow and err.errno in (errno.ELOOP, errno.EMLINK):
            raise ValueError(f"{path} is a symbolic link; {what} is read only from a file of its own, not "
                             f"through a link") from None
        raise
    with os.fdopen(fd, "rb") as f:
        size = os.fstat(f.fileno()).st_size
        if not stat.S_ISREG(os.fstat(f.fileno()).st_mode):
            raise ValueError(f"{path} cannot be read as {what}: it is not a file")
        if size > limit:
            raise ValueError(f"{path} is {size:,} bytes, more than the {limit:,} {what} may be")
        data = f.read(limit + 1)
    if len(data) > limit:
        raise ValueError(f"{path} grew past the {limit:,} bytes {what} may be")
    return data


def json_default(obj: Any) -> Any:
    """JSON for what ``json`` cannot write itself: numpy arrays and scalars (``tolist``); anything else raises."""
    if hasattr(obj, "tolist"):
        return obj.tolist()
    raise TypeError(f"not JSON serializable: {type(obj).__name__}")


def dump_json(path: Path, data: Any) -> None:
    """Atomically write ``data`` as JSON (NaN/inf written as null/strings would lose meaning: kept as JSON NaN)."""
    atomic_write_text(path, json.dumps(data, indent=1, default=json_default, allow_nan=True))


def scenario_hash(spec: dict[str, Any]) -> str:
    """Short stable hash of a scenario's schema form (identifies it across runs for ``--resume``)."""
    return hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()[:16]


def git_commit() -> str:
    """The repository's HEAD commit (with ``-dirty`` for uncommitted changes), or ``unknown``."""
    root = Path(__file__).resolve().parents[1]
    try:
        sha = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True,
                             check=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root,
                               capture_output=True, text=True, timeout=10).stdout.strip()
        return sha + ("-dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def provenance() -> dict[str, Any]:
    """Package versions, Python, machine and git commit."""
    versions: dict[str, str | None] = {}
    for name in _PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return {"packages": versions, "python": platform.python_version(), "machine": platform.machine(),
            "cpus": os.cpu_count(), "git_commit": git_commit()}
