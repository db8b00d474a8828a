"""Where numba keeps the compiled kernel on disk: a folder keyed by the kernel's *sources*, not one file.

numba's disk cache (``cache=True``) checks one file for freshness, the one that defines the jitted
Python function (``envs/kernel.py``): its modification time and size.  The kernel inlines the plant and
the reference (``envs/dynamics.py``, ``envs/reference.py`` and what they import from this package), so an
edit of the physics alone would leave the old build valid in numba's eyes, and the next process would
load it and silently run the old equations.  Here the cache folder carries a digest of every project
source the kernel is built from ([`kernel_sources`][], found by reading their ``from envs... import``
lines, so a new helper module is covered without a list to keep up to date): a change of any of them
gives another folder, hence a fresh compile, and the old builds are never looked at again.

The same holds for the formation sensor (``envs/formation_sensor.py``, which inlines ``envs/formation.py``).
The folder is ``$NUMBA_CACHE_DIR/leader-follower-<module>-<digest>`` when the user set numba's cache
variable, else ``envs/__pycache__/numba-<module>-<digest>`` beside the sources, else (a read-only install)
numba's user-wide cache folder with the first name.  numba reads its cache folder when a dispatcher is
made, so [`keyed_cache_dir`][] sets it for those modules' ``njit`` calls only and restores it.
"""

from __future__ import annotations

import ast
import contextlib
import hashlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

PACKAGE = "envs"
_HERE = Path(__file__).resolve().parent


def kernel_sources(entry: Path | None = None) -> list[Path]:
    """The project files the kernel is compiled from: ``entry`` and every ``envs`` module it imports, transitively.

    Args:
        entry: the kernel's own file (default ``envs/kernel.py`` beside this module).

    Returns:
        The files, sorted, ``entry`` included; each exists.
    """
    start = (entry or _HERE / "kernel.py").resolve()
    root = start.parent
    seen: set[Path] = set()
    todo = [start]
    while todo:
        path = todo.pop()
        if path in seen or not path.is_file():
            continue
        seen.add(path)
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
            names: list[str] = []
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names = [node.module]
            elif isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            for name in names:
                parts = name.split(".")
                if parts[0] != PACKAGE or len(parts) < 2:
                    continue
                module = root.joinpath(*parts[1:])
                todo.extend(p for p in (module.with_suffix(".py"), module / "__init__.py") if p.is_file())
    return sorted(seen)


def source_digest(entry: Path | None = None) -> str:
    """SHA-256 (first 16 hex digits) of the kernel's sources ([`kernel_sources`][]), names and bytes."""
    h = hashlib.sha256()
    for path in kernel_sources(entry):
        h.update(path.name.encode())
        h.update(b"\0")
        h.update(path.read_bytes())
        h.update(b"\0")
    return h.hexdigest()[:16]


def _writable(folder: Path) -> bool:
    try:
        folder.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=folder).close()
    except OSError:
        return False
    return True


def cache_dir(entry: Path | None = None) -> Path | None:
    """The folder for the builds of ``entry``'s jitted functions from today's sources; None if none is writable.

    Args:
        entry: the module file that makes the cached dispatchers (default ``envs/kernel.py``).
    """
    entry = (entry or _HERE / "kernel.py").resolve()
    digest = source_digest(entry)
    tag = f"{entry.stem}-{digest}"
    user = os.environ.get("NUMBA_CACHE_DIR", "").strip()
    candidates = [Path(user) / f"leader-follower-{tag}"] if user else []
    candidates.append(_HERE / "__pycache__" / f"numba-{tag}")
    try:
        from numba.misc.appdirs import AppDirs

        candidates.append(Path(AppDirs(appname="numba", appauthor=False).user_cache_dir) / f"leader-follower-{tag}")
    except ImportError:  # pragma: no cover - numba's vendored appdirs moved: the two above remain
        pass
    return next((c for c in candidates if _writable(c)), None)


@contextlib.contextmanager
def keyed_cache_dir(entry: Path | str | None = None) -> Iterator[Path | None]:
    """Within the block, numba dispatchers made with ``cache=True`` cache under [`cache_dir`][]; restored after.

    Args:
        entry: the module file whose dispatchers are made in the block (its ``__file__``; default the kernel's).


    Yields the folder (None when no folder is writable: numba then finds its own place, keyed by ``kernel.py``
    alone, as before).
    """
    from numba.core import config

    folder = cache_dir(Path(entry) if entry is not None else None)
    before = config.CACHE_DIR
    if folder is not None:
        config.CACHE_DIR = str(folder)
    try:
        yield folder
    finally:
        config.CACHE_DIR = before
