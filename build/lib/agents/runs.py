"""Run folders: their metadata, the sha256 of every file they hold, and verified reads.

A run folder (written by :func:`agents.training.train`, or shipped under ``agents/pretrained``)
holds ``meta.json`` and pickled files: SB3 model zips, ``VecNormalize`` and replay-buffer
``.pkl`` files.  Unpickling runs code, so every such file is recorded in ``meta.json``'s
``sha256`` map (path relative to the folder → hex digest) when it is written, and read back
only through :func:`read_verified`, which hashes the bytes it returns: what is unpickled is
exactly what was hashed, never the path opened a second time.  A file with no recorded hash is
refused unless the caller explicitly allows unverified files.

Layout of a run folder::

    meta.json                       configuration, provenance, status, steps, wall time, sha256
    model.zip, vecnormalize.pkl     final model and its observation normalization
    best_model.zip, best_vecnormalize.pkl   best validation score so far
    checkpoints/ckpt_<N>_steps.zip, ckpt_vecnormalize_<N>_steps.pkl, ckpt_replay_buffer_<N>_steps.pkl
    validation.json, tb/
"""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path
from typing import Any

from evaluation.io import atomic_write_text

META = "meta.json"
CHECKPOINTS = "checkpoints"
_CKPT = re.compile(r"ckpt_(\d+)_steps\.zip")


def sha256_bytes(data: bytes) -> str:
    """Hex sha256 of ``data``."""
    return hashlib.sha256(data).hexdigest()


def sha256(path: Path) -> str:
    """Hex sha256 of a file."""
    return sha256_bytes(Path(path).read_bytes())


def read_meta(folder: Path) -> dict[str, Any]:
    """``folder/meta.json`` as a dict; ``ValueError`` naming the file if it is missing or not a JSON object."""
    path = Path(folder) / META
    if not path.is_file():
        raise ValueError(f"{folder} is not a run folder (no {META})")
    try:
        meta = json.loads(path.read_text())
    except (ValueError, UnicodeDecodeError) as err:
        raise ValueError(f"{path} is not valid JSON ({err})") from None
    if not isinstance(meta, dict):
        raise ValueError(f"{path} must hold a JSON object, got {type(meta).__name__}")
    return meta


def write_meta(folder: Path, meta: dict[str, Any]) -> None:
    """Atomically (re)write ``folder/meta.json``."""
    atomic_write_text(Path(folder) / META, json.dumps(meta, indent=1, default=str))


def record_hashes(folder: Path, meta: dict[str, Any], files: list[str]) -> None:
    """Hash the existing ``files`` (relative to ``folder``) into ``meta['sha256']`` and rewrite meta.json."""
    digests = meta.setdefault("sha256", {})
    for rel in files:
        path = Path(folder) / rel
        if path.is_file():
            digests[rel] = sha256(path)
    write_meta(folder, meta)


def read_verified(folder: Path, rel: str, meta: dict[str, Any], allow_unverified: bool = False) -> bytes:
    """The bytes of ``folder/rel``, checked against ``meta['sha256'][rel]`` before they are returned.

    Raises ``ValueError`` (one line, naming the file) when the file is missing, when no hash is
    recorded for it, or when the hash differs; the last two only unless ``allow_unverified``.
    """
    path = Path(folder) / rel
    if not path.is_file():
        raise ValueError(f"{path} is missing")
    data = path.read_bytes()
    expected = (meta.get("sha256") or {}).get(rel)
    if expected is None:
        if not allow_unverified:
            raise ValueError(f"{path}: no sha256 is recorded for it in {Path(folder) / META}; it is a pickle that "
                             f"runs code when loaded, so it is refused (pass --allow-unverified-models if you "
                             f"trust it)")
    elif sha256_bytes(data) != expected and not allow_unverified:
        raise ValueError(f"{path}: sha256 {sha256_bytes(data)[:16]}… does not match {expected[:16]}… recorded in "
                         f"{Path(folder) / META}; refusing to unpickle it (pass --allow-unverified-models to load it "
                         f"anyway)")
    return data


def checkpoint_files(step: int) -> dict[str, str]:
    """Relative paths of the files of the checkpoint at ``step``: model, vecnormalize, replay_buffer."""
    return {"model": f"{CHECKPOINTS}/ckpt_{step}_steps.zip",
            "vecnormalize": f"{CHECKPOINTS}/ckpt_vecnormalize_{step}_steps.pkl",
            "replay_buffer": f"{CHECKPOINTS}/ckpt_replay_buffer_{step}_steps.pkl"}


def checkpoint_steps(folder: Path) -> list[int]:
    """Steps of the checkpoint model zips present in ``folder/checkpoints``, newest first."""
    found = []
    for p in (Path(folder) / CHECKPOINTS).glob("ckpt_*_steps.zip"):
        m = _CKPT.fullmatch(p.name)
        if m:
            found.append(int(m.group(1)))
    return sorted(found, reverse=True)


def needed_files(meta: dict[str, Any]) -> list[str]:
    """Which companions a checkpoint of this run needs besides its model: vecnormalize, replay_buffer."""
    hp = meta.get("hyperparams") or {}
    return (["vecnormalize"] if hp.get("normalize") else []) + \
        (["replay_buffer"] if meta.get("algo") in OFF_POLICY else [])


def complete_checkpoints(folder: Path, meta: dict[str, Any]) -> list[int]:
    """Steps of the checkpoints whose every file exists and matches its recorded hash, newest first.

    A run killed while SB3 was writing a checkpoint leaves its model without companions, or a
    file cut short, or a file written after the last hash was recorded: all are skipped.
    """
    digests = meta.get("sha256") or {}
    out = []
    for step in checkpoint_steps(folder):
        files = checkpoint_files(step)
        rels = [files["model"], *(files[k] for k in needed_files(meta))]
        if all((Path(folder) / r).is_file() and digests.get(r) == sha256(Path(folder) / r) for r in rels):
            out.append(step)
    return out


#: Algorithms with a replay buffer (saved with their checkpoints).
OFF_POLICY = ("sac", "td3", "tqc", "crossq")
