"""A ``VecNormalize``'s statistics as JSON: saved with every model, read back without unpickling anything.

SB3's ``VecNormalize.save`` pickles the whole wrapper, and unpickling runs whatever code the file names.  A
run folder therefore stores the statistics as plain JSON (``vecnormalize.json``, ``best_vecnormalize.json``,
``checkpoints/ckpt_vecnormalize_<N>_steps.json``)::

    {"format": "vecnormalize/1", "norm_obs": true, "norm_reward": true, "clip_obs": 10.0, "clip_reward": 10.0,
     "gamma": 0.98, "epsilon": 1e-08,
     "obs_rms": {"mean": [...], "var": [...], "count": 1.2e6},     (F,) float64 each; null when norm_obs is false
     "ret_rms": {"mean": 0.0, "var": 1.0, "count": 1e-4}}

Python writes a float64 as the shortest text that reads back to the same bits, so the statistics round-trip
exactly and a model scores bit for bit as with its pickle.  [`Normalization`][] applies them to
observations (what scoring needs, ``VecNormalize.normalize_obs``'s arithmetic); [`restore`][] puts them
into a fresh ``VecNormalize`` over a training env (what resuming needs).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from common.safe_yaml import unique_keys

FORMAT = "vecnormalize/1"
_SCALARS = ("clip_obs", "clip_reward", "gamma", "epsilon")


class RunningStats:
    """Frozen running statistics: ``mean`` and ``var`` (F,) float64 (or scalars for the return), ``count``."""

    def __init__(self, mean: Any, var: Any, count: float) -> None:
        self.mean = np.asarray(mean, dtype=np.float64)
        self.var = np.asarray(var, dtype=np.float64)
        self.count = float(count)


class Normalization:
    """The frozen observation normalization of a trained model (the ``VecNormalize`` attributes scoring reads).

    Attributes:
        norm_obs: whether observations are normalized at all.
        obs_rms: the observation statistics (``mean``, ``var`` (F,) float64), None when ``norm_obs`` is false.
        ret_rms: the return statistics (kept for resuming training; scoring never reads them).
        clip_obs: the bound of a normalized observation; epsilon: added to the variance.
        norm_reward, clip_reward, gamma: the reward normalization's options (resuming only).
    """

    def __init__(self, norm_obs: bool, obs_rms: RunningStats | None, ret_rms: RunningStats, clip_obs: float,
                 epsilon: float, norm_reward: bool = False, clip_reward: float = 10.0, gamma: float = 0.99) -> None:
        self.norm_obs = norm_obs
        self.obs_rms = obs_rms
        self.ret_rms = ret_rms
        self.clip_obs = clip_obs
        self.epsilon = epsilon
        self.norm_reward = norm_reward
        self.clip_reward = clip_reward
        self.gamma = gamma

    def normalize_obs(self, obs: np.ndarray) -> np.ndarray:
        """``clip((obs − mean) / sqrt(var + ε), ±clip_obs)`` as float32, ``VecNormalize.normalize_obs``'s bits."""
        if not self.norm_obs or self.obs_rms is None:
            return np.array(obs)
        rms = self.obs_rms
        return np.clip((obs - rms.mean) / np.sqrt(rms.var + self.epsilon), -self.clip_obs,
                       self.clip_obs).astype(np.float32)


def as_json(vn: Any) -> str:
    """The JSON text of ``vn``'s statistics (a ``VecNormalize`` or a [`Normalization`][]; flat observations)."""
    obs = vn.obs_rms if vn.norm_obs else None
    if isinstance(obs, dict):
        raise ValueError("a VecNormalize over dict observations cannot be saved as JSON by this project")
    ret = vn.ret_rms
    doc = {"format": FORMAT, "norm_obs": bool(vn.norm_obs), "norm_reward": bool(vn.norm_reward),
           **{k: float(getattr(vn, k)) for k in _SCALARS},
           "obs_rms": None if obs is None else {"mean": np.asarray(obs.mean, dtype=np.float64).tolist(),
                                                "var": np.asarray(obs.var, dtype=np.float64).tolist(),
                                                "count": float(obs.count)},
           "ret_rms": {"mean": float(np.asarray(ret.mean)), "var": float(np.asarray(ret.var)),
                       "count": float(ret.count)}}
    return json.dumps(doc, allow_nan=False)


def write(vn: Any, path: Path) -> None:
    """Write ``vn``'s statistics to ``path`` atomically (never a half-written file)."""
    from common.io import atomic_write_text

    atomic_write_text(Path(path), as_json(vn))


def _finite(value: Any, what: str, path: Path) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"{path}: {what} must be a finite number, got {value!r:.60}")
    return float(value)


def _stats(doc: Any, what: str, path: Path, vector: bool) -> RunningStats:
    if not isinstance(doc, dict) or set(doc) != {"mean", "var", "count"}:
        raise ValueError(f"{path}: {what} must be an object with mean, var and count")
    count = _finite(doc["count"], f"{what}.count", path)
    if not vector:
        return RunningStats(_finite(doc["mean"], f"{what}.mean", path), _finite(doc["var"], f"{what}.var", path),
                            count)
    arrays = []
    for key in ("mean", "var"):
        values = doc[key]
        if not isinstance(values, list) or not values or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
            raise ValueError(f"{path}: {what}.{key} must be a non-empty list of numbers")
        array = np.asarray(values, dtype=np.float64)
        if not np.isfinite(array).all():
            raise ValueError(f"{path}: {what}.{key} holds a value that is not finite")
        arrays.append(array)
    if arrays[0].shape != arrays[1].shape or (arrays[1] < 0).any():
        raise ValueError(f"{path}: {what}.mean and .var must have one length, and var be ≥ 0")
    return RunningStats(arrays[0], arrays[1], count)


def parse(data: bytes, path: Path) -> Normalization:
    """The [`Normalization`][] of the JSON bytes ``data`` of ``path``; one-line ``ValueError`` if malformed."""
    try:
        doc = json.loads(data, object_pairs_hook=unique_keys)
    except (ValueError, UnicodeDecodeError, RecursionError) as err:
        raise ValueError(f"{path} is not valid JSON ({type(err).__name__}: {str(err)[:120]})") from None
    keys = {"format", "norm_obs", "norm_reward", *_SCALARS, "obs_rms", "ret_rms"}
    if not isinstance(doc, dict) or set(doc) != keys:
        got = sorted(doc) if isinstance(doc, dict) else type(doc).__name__
        raise ValueError(f"{path}: a normalization file holds exactly {sorted(keys)}, got {got}")
    if doc["format"] != FORMAT:
        raise ValueError(f"{path}: format {doc['format']!r:.40} is not {FORMAT!r}")
    for key in ("norm_obs", "norm_reward"):
        if not isinstance(doc[key], bool):
            raise ValueError(f"{path}: {key} must be true or false, got {doc[key]!r:.40}")
    scalars = {k: _finite(doc[k], k, path) for k in _SCALARS}
    if scalars["clip_obs"] <= 0 or scalars["epsilon"] < 0:
        raise ValueError(f"{path}: clip_obs must be > 0 and epsilon ≥ 0")
    obs = None
    if doc["norm_obs"]:
        obs = _stats(doc["obs_rms"], "obs_rms", path, vector=True)
    elif doc["obs_rms"] is not None:
        raise ValueError(f"{path}: obs_rms must be null when norm_obs is false")
    return Normalization(doc["norm_obs"], obs, _stats(doc["ret_rms"], "ret_rms", path, vector=False),
                         scalars["clip_obs"], scalars["epsilon"], doc["norm_reward"], scalars["clip_reward"],
                         scalars["gamma"])


def restore(normalization: Normalization, venv: Any) -> Any:
    """A training ``VecNormalize`` over ``venv`` holding ``normalization``'s statistics (to resume a run)."""
    from stable_baselines3.common.running_mean_std import RunningMeanStd
    from stable_baselines3.common.vec_env import VecNormalize

    vn = VecNormalize(venv, norm_obs=normalization.norm_obs, norm_reward=normalization.norm_reward,
                      clip_obs=normalization.clip_obs, clip_reward=normalization.clip_reward,
                      gamma=normalization.gamma, epsilon=normalization.epsilon)
    for name, stats in (("obs_rms", normalization.obs_rms), ("ret_rms", normalization.ret_rms)):
        if stats is None:
            continue
        rms = getattr(vn, name)
        if not isinstance(rms, RunningMeanStd) or np.shape(rms.mean) != stats.mean.shape:
            raise ValueError(f"the saved {name} has shape {stats.mean.shape}, the env's {np.shape(rms.mean)}")
        rms.mean, rms.var, rms.count = stats.mean.copy(), stats.var.copy(), stats.count
    return vn
