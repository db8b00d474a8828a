"""The RL algorithms this project trains, by name (stable-baselines3 and sb3-contrib classes, imported on demand)."""

from __future__ import annotations

from typing import Any

#: Algorithm names accepted by ``train.py --algo`` and ``--policy ALGO:PATH``, with their package.
PACKAGES = {"ppo": "stable_baselines3", "sac": "stable_baselines3", "td3": "stable_baselines3",
            "recurrentppo": "sb3_contrib", "tqc": "sb3_contrib", "crossq": "sb3_contrib"}
ALGORITHMS = tuple(PACKAGES)
_CLASS_NAMES = {"recurrentppo": "RecurrentPPO", "crossq": "CrossQ"}
#: The default policy class of each algorithm.
DEFAULT_POLICY = {"recurrentppo": "MlpLstmPolicy"}


def algo_class(algo: str) -> Any:
    """The SB3 / sb3-contrib class of ``algo``; ``ValueError`` naming the choices for anything else."""
    if algo not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {algo!r}; choose one of {', '.join(ALGORITHMS)}")
    import importlib

    return getattr(importlib.import_module(PACKAGES[algo]), _CLASS_NAMES.get(algo, algo.upper()))
