"""Loading trained models: run folders, zip files, and the shipped models with their sha256.

An SB3 ``.zip`` and a ``VecNormalize`` ``.pkl`` are pickles: loading one runs code from it.
Shipped models (``agents/pretrained/<name>/``) are therefore checked against the sha256 in
their ``meta.json`` before anything is unpickled, and a mismatch is refused unless the caller
passes ``allow_unverified=True`` (``evaluate.py --allow-unverified-models``).
"""

from __future__ import annotations

import hashlib
import json
import pickle
from pathlib import Path
from typing import Any

from agents.policy import SB3Policy
from controllers.base import ControlContext

PRETRAINED = Path(__file__).with_name("pretrained")


def sha256(path: Path) -> str:
    """Hex sha256 of a file."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def verify(folder: Path, meta: dict[str, Any], allow_unverified: bool = False) -> None:
    """Check every file listed in ``meta['sha256']``; raise ``ValueError`` naming a mismatch."""
    for name, expected in meta.get("sha256", {}).items():
        path = folder / name
        if not path.is_file():
            raise ValueError(f"{path} is missing (listed in {folder / 'meta.json'})")
        got = sha256(path)
        if got != expected and not allow_unverified:
            raise ValueError(f"{path}: sha256 {got} does not match {expected} in meta.json; refusing to unpickle it "
                             f"(pass --allow-unverified-models to load it anyway)")


def _resolve(path: Path) -> tuple[Path, Path | None, dict[str, Any]]:
    """(model zip, vecnormalize pkl or None, metadata) of a run folder, a shipped folder or a zip."""
    path = Path(path)
    if path.is_dir():
        meta_path = path / "meta.json"
        if not meta_path.is_file():
            raise ValueError(f"{path} is not a run folder (no meta.json)")
        meta = json.loads(meta_path.read_text())
        for model, norm in (("best_model.zip", "best_vecnormalize.pkl"), ("model.zip", "vecnormalize.pkl")):
            if (path / model).is_file():
                return path / model, (path / norm) if (path / norm).is_file() else None, meta
        raise ValueError(f"{path} holds no model.zip")
    if path.suffix == ".zip" and path.is_file():
        meta_path = path.with_name("meta.json")
        meta = json.loads(meta_path.read_text()) if meta_path.is_file() else {}
        norm_path = path.with_name(path.stem.replace("model", "vecnormalize") + ".pkl")
        return path, norm_path if norm_path.is_file() else None, meta
    raise ValueError(f"{path} is neither a run folder nor a model .zip")


def load_policy(name: str, path: Path, algo: str | None = None, context: ControlContext | None = None,
                allow_unverified: bool = False) -> SB3Policy:
    """An :class:`SB3Policy` from a run folder, a shipped folder or a zip (``algo`` if meta.json lacks it)."""
    from agents.training import _algo_class

    model_path, norm_path, meta = _resolve(path)
    folder = model_path.parent
    if meta.get("sha256"):
        verify(folder, meta, allow_unverified)
    algo = meta.get("algo", algo)
    if algo is None:
        raise ValueError(f"{path}: no meta.json says which algorithm made it; use --policy ALGO:PATH")
    model = _algo_class(algo).load(str(model_path), device="cpu")
    normalizer = None
    if norm_path is not None:
        with open(norm_path, "rb") as f:
            normalizer = pickle.load(f)  # noqa: S301 - verified above for shipped models; see the module docstring
    return SB3Policy(name, model, normalizer, meta.get("agent", "shared"), meta.get("driver"),
                     meta.get("residual"), float(meta.get("residual_scale", 0.0)), context)


def shipped() -> dict[str, dict[str, Any]]:
    """Metadata of the shipped models by policy name."""
    out = {}
    for meta_path in sorted(PRETRAINED.glob("*/meta.json")):
        out[meta_path.parent.name] = json.loads(meta_path.read_text())
    return out


def budget(meta: dict[str, Any]) -> str:
    """Training budget text for the tables: steps and wall time."""
    steps = meta.get("steps_done") or meta.get("timesteps")
    wall = meta.get("wall_time_s")
    text = f"{int(steps):,} steps" if steps else ""
    if wall:
        text += f", {wall / 60:.0f} min on {meta.get('provenance', {}).get('cpus', '?')} cores"
    return text
