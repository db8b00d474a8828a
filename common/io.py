"""Result files: atomic writes and the provenance every result carries."""

from __future__ import annotations

import hashlib
import json
import os
import platform
import subprocess
import tempfile
from importlib import metadata
from pathlib import Path
from typing import Any

_PACKAGES = ("numpy", "scipy", "numba", "gymnasium", "pettingzoo", "stable-baselines3", "torch", "matplotlib")


def _umask_mode() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


PATH_COMPONENT_MAX = 100
"""Longest user-supplied name (characters) that :func:`path_component` accepts as one folder or file name."""


def path_component(text: str, what: str) -> str:
    r"""Return ``text`` unchanged if it is safe as ONE path component, else raise ValueError naming ``what``.

    A user string that becomes a folder or file name (a sweep name, a study, a policy's figure folder) must
    stay inside the folder it is joined to: refused are the empty string, ``.``, ``..``, any ``/`` or ``\``,
    NUL and other control characters, and names longer than :data:`PATH_COMPONENT_MAX` characters.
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
    """Text twin of :func:`atomic_write_bytes` (UTF-8)."""
    atomic_write_bytes(path, text.encode())


def _json_default(obj: Any) -> Any:
    if hasattr(obj, "tolist"):
        return obj.tolist()
    raise TypeError(f"not JSON serializable: {type(obj).__name__}")


def dump_json(path: Path, data: Any) -> None:
    """Atomically write ``data`` as JSON (NaN/inf written as null/strings would lose meaning: kept as JSON NaN)."""
    atomic_write_text(path, json.dumps(data, indent=1, default=_json_default, allow_nan=True))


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
