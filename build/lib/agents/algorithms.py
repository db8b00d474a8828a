"""The RL algorithms this project trains, by name (stable-baselines3 classes, imported on demand)."""

from __future__ import annotations

from typing import Any

#: Algorithm names accepted by ``train.py --algo`` and ``--policy ALGO:PATH``.
ALGORITHMS = ("ppo", "sac", "td3")


def algo_class(algo: str) -> Any:
    """The SB3 class of ``algo``; ``ValueError`` naming the choices for anything else."""
    if algo not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {algo!r}; choose one of {', '.join(ALGORITHMS)}")
    import stable_baselines3

    return getattr(stable_baselines3, algo.upper())
