"""Run folders: their metadata, the sha256 of every file they hold, and verified reads.

A run folder (written by [`agents.training.train`][], or shipped under ``agents/pretrained``)
holds ``meta.json``, SB3 model zips, the normalization statistics as JSON and, for off-policy
algorithms, replay-buffer ``.pkl`` files.  Every such file is recorded in ``meta.json``'s
``sha256`` map (path relative to the folder → hex digest) when it is written, and read back
only through [`read_verified`][], which hashes the bytes it returns: what is loaded is
exactly what was hashed, never the path opened a second time.  Scoring unpickles nothing
([`agents.loading`][]), so there a hash is an integrity check; resuming a run goes through
SB3's loader, which unpickles, and refuses a file with no recorded hash.

Layout of a run folder::

    meta.json                       configuration, provenance, status, steps, wall time, sha256
    model.zip, vecnormalize.json    final model and its observation normalization
    best_model.zip, best_vecnormalize.json  best validation score so far
    checkpoints/ckpt_<N>_steps.zip, ckpt_vecnormalize_<N>_steps.json, ckpt_replay_buffer_<N>_steps.pkl
    validation.json, tb/

Sizes are checked before anything is read whole: a pickle larger than [`MAX_FILE_BYTES`][], a
zip whose members add up to more than [`MAX_UNZIPPED_BYTES`][] uncompressed (what SB3's loader
would inflate), and a ``meta.json`` larger than [`MAX_META_BYTES`][] are refused by name.
Hashes are computed over chunks, never over a whole file in memory.  ``meta.json`` itself is
checked on reading ([`check_meta`][]): known keys only, each of its type, and every file it
names inside the run folder.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import re
import zipfile
from pathlib import Path, PurePosixPath
from typing import Any

from common.io import atomic_write_text
from common.safe_yaml import unique_keys

META = "meta.json"
CHECKPOINTS = "checkpoints"
_CKPT = re.compile(r"ckpt_(\d+)_steps\.zip")
_HEX64 = re.compile(r"[0-9a-f]{64}")

#: Largest model zip or pickle read [bytes] (4 GiB: a replay buffer of 10^6 transitions is ~0.3 GB).
MAX_FILE_BYTES = 4 * 2**30
#: Largest total uncompressed size of a model zip's members [bytes] (SB3 inflates them in memory).
MAX_UNZIPPED_BYTES = 4 * 2**30
#: Largest meta.json read [bytes] (a run's is a few kB; its validation history at most a few MB).
MAX_META_BYTES = 64 * 2**20
_CHUNK = 2**20

#: The keys a run's or a shipped model's meta.json may hold, with the JSON type each must have.
META_TYPES: dict[str, tuple[type, ...]] = {
    "algo": (str,), "agent": (str,), "residual": (str, type(None)), "task": (str,), "residual_level": (str,),
    "residual_scale": (int, float), "driver": (str, type(None)), "scenario": (str, type(None)),
    "seed": (int,), "n_envs": (int,), "slots": (int,), "timesteps": (int,), "hyperparams": (dict,),
    "config": (dict,), "interface": (dict, type(None)), "command": (str,), "provenance": (dict,),
    "resume_commands": (list,), "resumed_from": (list,), "status": (str,), "sha256": (dict,),
    "best": (dict, type(None)), "policy_file": (str,), "wall_time_s": (int, float), "steps_done": (int,),
    "checkpoint": (str,), "kept": (dict, type(None)), "shipped_from": (str,), "validation": (list,),
    "learner": (str,),
}


def sha256_bytes(data: bytes) -> str:
    """Hex sha256 of ``data``."""
    return hashlib.sha256(data).hexdigest()


def sha256(path: Path) -> str:
    """Hex sha256 of a file, read in chunks (never whole in memory)."""
    with open(path, "rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()


def _read_capped(path: Path, cap: int, what: str) -> bytes:
    """The bytes of ``path``, refused (one line naming the size) when the open file is larger than ``cap``."""
    with open(path, "rb") as f:
        size = os.fstat(f.fileno()).st_size
        if size > cap:
            raise ValueError(f"{path} is {size:,} bytes, more than the {cap:,} allowed for {what}; refusing to read it")
        data = f.read(cap + 1)
    if len(data) > cap:  # it grew while being read
        raise ValueError(f"{path} is more than the {cap:,} bytes allowed for {what}; refusing to read it")
    return data


def check_meta(meta: Any, path: Path) -> dict[str, Any]:
    """``meta`` (the JSON of ``path``) if every key is known and of its type; else ``ValueError`` naming the key."""
    if not isinstance(meta, dict):
        raise ValueError(f"{path} must hold a JSON object, got {type(meta).__name__}")
    unknown = sorted(set(meta) - set(META_TYPES))
    if unknown:
        raise ValueError(f"{path}: unknown key(s) {unknown}; a run's meta.json holds {sorted(META_TYPES)}")
    for key, value in meta.items():
        types = META_TYPES[key]
        if isinstance(value, bool) and bool not in types or not isinstance(value, types):
            names = " or ".join("null" if t is type(None) else {dict: "an object", list: "a list", str: "a string",
                                                                 int: "a number", float: "a number"}[t] for t in types)
            raise ValueError(f"{path}: {key} must be {names}, got {type(value).__name__} {value!r:.60}")
    for rel, digest in (meta.get("sha256") or {}).items():
        contained(rel, path, "sha256")
        if not isinstance(digest, str) or not _HEX64.fullmatch(digest):
            raise ValueError(f"{path}: sha256[{rel!r}] must be 64 lowercase hex digits, got {digest!r:.80}")
    if "policy_file" in meta:
        contained(meta["policy_file"], path, "policy_file")
    return meta


def contained(rel: Any, meta_path: Path, key: str) -> str:
    """``rel`` if it is a relative path that stays inside the run folder; ``ValueError`` naming ``key`` otherwise."""
    parts = PurePosixPath(rel).parts if isinstance(rel, str) else ()
    if not parts or rel.startswith("/") or "\\" in rel or "\0" in rel or any(p in ("..", ".") for p in parts):
        raise ValueError(f"{meta_path}: {key} {rel!r} must be a path inside the run folder (relative, without '..')")
    return rel


def read_meta(folder: Path) -> dict[str, Any]:
    """``folder/meta.json`` as a dict; ``ValueError`` naming the file if it is missing, too large or not valid.

    Valid: a JSON object of known keys, each of its type ([`check_meta`][]).
    """
    path = Path(folder) / META
    if not path.is_file():
        raise ValueError(f"{folder} is not a run folder (no {META})")
    try:
        meta = json.loads(_read_capped(path, MAX_META_BYTES, "a meta.json"), object_pairs_hook=unique_keys)
    except (ValueError, UnicodeDecodeError, RecursionError) as err:
        if isinstance(err, ValueError) and str(err).startswith(str(path)):
            raise
        raise ValueError(f"{path} is not valid JSON ({type(err).__name__}: {str(err)[:120]})") from None
    return check_meta(meta, path)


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


def read_verified(folder: Path, rel: str, meta: dict[str, Any], allow_unverified: bool = False,
                  unrecorded_ok: bool = False) -> bytes:
    """The bytes of ``folder/rel``, checked against ``meta['sha256'][rel]`` before they are returned.

    Raises ``ValueError`` (one line, naming the file) when the file is missing, when no hash is
    recorded for it, or when the hash differs; the last two only unless ``allow_unverified``.
    ``unrecorded_ok``: a file with no recorded hash is returned (what [`agents.loading`][] reads is
    never unpickled, so the hash is an integrity check there, not a safety one); a differing one is
    still refused.
    """
    contained(rel, Path(folder) / META, "the file")
    path = Path(folder) / rel
    if not path.is_file():
        raise ValueError(f"{path} is missing")
    data = _read_capped(path, MAX_FILE_BYTES, "a model or pickle file")
    expected = (meta.get("sha256") or {}).get(rel)
    if expected is None:
        if not (allow_unverified or unrecorded_ok):
            raise ValueError(f"{path}: no sha256 is recorded for it in {Path(folder) / META}; it is a pickle that "
                             f"runs code when loaded, so it is refused (pass --allow-unverified-models if you "
                             f"trust it)")
    elif sha256_bytes(data) != expected and unrecorded_ok:
        raise ValueError(f"{path}: sha256 {sha256_bytes(data)[:16]}… does not match {expected[:16]}… recorded in "
                         f"{Path(folder) / META}: it is not the file the run wrote (restore it, or remove its sha256 "
                         f"entry to score it as it is)")
    elif sha256_bytes(data) != expected and not allow_unverified:
        raise ValueError(f"{path}: sha256 {sha256_bytes(data)[:16]}… does not match {expected[:16]}… recorded in "
                         f"{Path(folder) / META}; refusing to unpickle it (pass --allow-unverified-models to load it "
                         f"anyway)")
    if rel.endswith(".zip"):
        check_unzipped_size(data, path)
    return data


def check_unzipped_size(data: bytes, path: Path) -> None:
    """``ValueError`` unless ``data`` is a zip whose members add up to at most [`MAX_UNZIPPED_BYTES`][].

    The sizes are those of the zip's directory, which Python's `zipfile` (SB3's reader) does
    not read past, so a zip bomb is refused before anything is inflated.
    """
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as archive:
            total = sum(info.file_size for info in archive.infolist())
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as err:
        raise ValueError(f"{path} is not a readable zip ({err})") from None
    if total > MAX_UNZIPPED_BYTES:
        raise ValueError(f"{path} inflates to {total:,} bytes, more than the {MAX_UNZIPPED_BYTES:,} allowed for a "
                         f"model; refusing to load it")


def checkpoint_files(step: int) -> dict[str, str]:
    """Relative paths of the files of the checkpoint at ``step``: model, vecnormalize, replay_buffer."""
    return {"model": f"{CHECKPOINTS}/ckpt_{step}_steps.zip",
            "vecnormalize": f"{CHECKPOINTS}/ckpt_vecnormalize_{step}_steps.json",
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
