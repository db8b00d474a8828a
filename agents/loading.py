"""Loading trained models: run folders, model zips (final, best, checkpoints) and the shipped models.

Nothing is ever unpickled: the policy's weights come from the zip's ``policy.pth`` through
``torch.load(weights_only=True)``, its class and spaces from the run's configuration
([`agents.model_file`][]), the observation normalization from JSON ([`agents.normalization`][]).
Any folder is therefore safe to score, shipped, trained here or someone else's.  Which files are read
is decided by the run's ``meta.json`` alone, never by what else lies in the folder; a file whose
sha256 ``meta.json`` records is checked against it (a differing file is refused: it is not the one the
run wrote), a file without one is read as it is.

What a path means:

* a run or shipped folder: the model meta.json names (``policy_file``; ``model.zip`` when absent)
  with its normalization;
* ``model.zip`` / ``best_model.zip`` / ``checkpoints/ckpt_<N>_steps.zip``: that model, with the
  normalization saved beside it at the same moment (``vecnormalize.json``,
  ``best_vecnormalize.json``, ``ckpt_vecnormalize_<N>_steps.json``), hashes from the run's meta.json.

A model trained with ``VecNormalize`` is never scored without it: a missing normalization file
is an error, and so is one left only as the pickle earlier versions wrote (``scripts/convert_models.py``
converts such a folder once, unpickling it: only for a folder one trusts).
"""

from __future__ import annotations

import re
from collections import OrderedDict
from collections.abc import Callable
from pathlib import Path
from typing import Any

from agents import normalization
from agents.inference import torch_threads
from agents.model_file import load_zip
from agents.policy import SB3Policy
from agents.runs import META, read_meta, read_verified, sha256, sha256_bytes
from controllers import classical
from controllers.base import ControlContext, Controller
from envs.interface import Interface

__all__ = ["load_policy", "resolve_model", "sha256"]

_COMPANIONS = {"model.zip": "vecnormalize.json", "best_model.zip": "best_vecnormalize.json"}


def normalizer_file(model_rel: str) -> str:
    """The normalization file saved with the model at ``model_rel`` (relative to the run folder)."""
    name = Path(model_rel).name
    if name in _COMPANIONS:
        return str(Path(model_rel).with_name(_COMPANIONS[name]))
    m = re.fullmatch(r"ckpt_(\d+)_steps\.zip", name)
    if m:
        return str(Path(model_rel).with_name(f"ckpt_vecnormalize_{m.group(1)}_steps.json"))
    return str(Path(model_rel).with_name(Path(name).stem.replace("model", "vecnormalize") + ".json"))


def resolve_model(path: Path) -> tuple[Path, str, dict[str, Any]]:
    """(run folder, model path relative to it, the run's metadata) for a folder or a model zip.

    The metadata is ``{}`` for a zip outside any run folder (nothing can then be verified).
    """
    path = Path(path)
    if path.is_dir():
        meta = read_meta(path)
        return path, str(meta.get("policy_file", "model.zip")), meta
    if path.suffix == ".zip" and path.is_file():
        for folder in (path.parent, path.parent.parent):
            if (folder / META).is_file():
                return folder, str(path.resolve().relative_to(folder.resolve())), read_meta(folder)
        return path.parent, path.name, {}
    if not path.exists():
        raise ValueError(f"{path} does not exist")
    raise ValueError(f"{path} is neither a run folder nor a model .zip")


def load_model(algo: str, data: bytes, path: Path, **kwargs: Any) -> Any:
    """The SB3 model of algorithm ``algo`` from the (verified) zip bytes ``data`` of ``path``, through SB3's loader.

    SB3's ``load`` unpickles the zip: this is for resuming one's own training run only (its checkpoints'
    hashes recorded as they were written); scoring reads models with [`agents.model_file.load_zip`][].
    A zip of another algorithm, or one SB3 cannot read, is a one-line ``ValueError`` naming the file.
    """
    import io

    from agents.algorithms import algo_class

    try:
        return algo_class(algo).load(io.BytesIO(data), device="cpu", **kwargs)
    except Exception as err:  # noqa: BLE001 - SB3's loader raises anything on a foreign zip; one line instead
        raise ValueError(f"{path}: cannot load it as a {algo} model ({type(err).__name__}: {str(err)[:160]})") from None


#: Models [`load_policy`][] built, by (algorithm, sha256 of the model's bytes, sha256 of the normalization's):
#: an evaluation builds a policy for every batch of every seed, and loading one zip costs 0.3–1 s (a suite of 9
#: batches loaded each of ``ppo``'s 3 models 10 times).  The bytes are still read and verified every time; the
#: objects are shared by the policies made of the same bytes, which only read them (scoring never trains).
_LOADED: OrderedDict[tuple[str, str, str], tuple[Any, Any]] = OrderedDict()
_LOADED_MAX = 16


def _loaded(algo: str, model_bytes: bytes, norm_bytes: bytes, load: Any) -> tuple[Any, Any]:
    """``load()`` = (model, normalizer) for these bytes, once per process (the `_LOADED` cache, LRU)."""
    key = (algo, sha256_bytes(model_bytes), sha256_bytes(norm_bytes))
    if key in _LOADED:
        _LOADED.move_to_end(key)
        return _LOADED[key]
    value = _LOADED[key] = load()
    while len(_LOADED) > _LOADED_MAX:
        _LOADED.popitem(last=False)
    return value  # type: ignore[no-any-return]


def load_policy(name: str, path: Path, algo: str | None = None, context: ControlContext | None = None,
                allow_unverified: bool = False,
                make: Callable[[str, ControlContext], Controller] = classical.make) -> SB3Policy:
    """An [`SB3Policy`][] from a run folder, a shipped folder or a model zip.

    ``algo`` (the ``ALGO:`` of ``--policy ALGO:PATH``) must agree with the algorithm meta.json
    records; it is required when there is no meta.json.  ``allow_unverified`` is accepted and ignored (nothing
    loaded runs code, so there is nothing left to allow).  ``make(name, context)`` builds the controllers
    meta.json names (a residual's base, the other robots' driver): the classical ones by default,
    any policy when [`policies.registry`][] passes its own ``make``.
    """
    folder, model_rel, meta = resolve_model(path)
    recorded = meta.get("algo")
    if algo is not None and recorded is not None and algo != recorded:
        raise ValueError(f"{path} was trained with {recorded!r} (meta.json), not {algo!r}; "
                         f"use --policy {recorded}:{path}")
    algo = recorded or algo
    if algo is None:
        raise ValueError(f"{path}: no meta.json says which algorithm made it; use --policy ALGO:PATH")
    model_bytes = read_verified(folder, model_rel, meta, unrecorded_ok=True)
    norm_bytes = b""
    norm_rel = normalizer_file(model_rel)
    normalized = bool((meta.get("hyperparams") or {}).get("normalize")) if meta else (folder / norm_rel).is_file()
    if normalized:
        if not (folder / norm_rel).is_file():
            pickled = (folder / norm_rel).with_suffix(".pkl")
            if pickled.is_file():
                raise ValueError(f"{folder / model_rel}: its normalization is the pickle {pickled} (earlier versions "
                                 f"wrote one), which is never loaded; convert the folder once with python "
                                 f"scripts/convert_models.py {folder} (it unpickles it: only a folder you trust)")
            raise ValueError(f"{folder / model_rel} was trained with observation normalization but "
                             f"{folder / norm_rel} is missing; refusing to score it without")
        norm_bytes = read_verified(folder, norm_rel, meta, unrecorded_ok=True)
    with torch_threads(1):  # building a 64×64 MLP: torch's threads cost 10× the work (agents.inference)
        model, normalizer = _loaded(algo, model_bytes, norm_bytes, lambda: (
            load_zip(algo, model_bytes, folder / model_rel, meta),
            normalization.parse(norm_bytes, folder / norm_rel) if normalized else None))
    context = context if context is not None else ControlContext()
    driver, residual = meta.get("driver"), meta.get("residual")
    policy = SB3Policy(name, model, normalizer, meta.get("agent", "shared"), make(driver, context) if driver else None,
                       make(residual, context) if residual else None, float(meta.get("residual_scale", 0.0)), context,
                       Interface.from_mapping(meta.get("interface")), meta.get("task", "wheel_speed"),
                       meta.get("residual_level", "torque"))
    # The model's bytes, and the controllers it acts with (a residual's base, the other robots' driver): a
    # result made over another version of the base is not this policy's.
    partners = "".join(f"{role}={getattr(c, 'fingerprint', '')};" for role, c in (("base", policy.base),
                                                                                 ("driver", policy.driver)) if c)
    policy.fingerprint = sha256_bytes(model_bytes + norm_bytes + partners.encode())[:16]
    return policy
