"""Reinforcement-learning agents (stable-baselines3) behind the Controller Protocol.

Importing this package registers every shipped model of ``agents/pretrained/`` in the policy
registry (``ppo``, ``sac``, ``neurorobust+sac``, …); :func:`register_path` adds ``ALGO:PATH``.
Loading checks each shipped file's sha256 first (see :mod:`agents.loading`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from controllers import registry

#: Set by ``evaluate.py --allow-unverified-models``: load shipped files whose sha256 does not match.
ALLOW_UNVERIFIED = False


def _factory(name: str, path: Path, algo: str | None = None) -> Any:
    def make(context: Any = None, **options: Any) -> Any:
        if options:
            raise ValueError(f"{name}: a trained policy takes no options, got {sorted(options)}")
        from agents.loading import load_policy

        return load_policy(name, path, algo, context, allow_unverified=ALLOW_UNVERIFIED)

    return make


def _register_shipped() -> None:
    from agents.loading import PRETRAINED, budget, shipped

    for name, meta in shipped().items():
        if name not in registry.available():
            registry.register(name, _factory(name, PRETRAINED / name), kind="RL (residual)" if meta.get("residual")
                              else "RL", training=budget(meta))


def register_path(spec: str) -> str:
    """Register ``ALGO:PATH`` (a run folder or zip) as a policy; returns its registry name."""
    algo, _, path = spec.partition(":")
    if algo not in ("ppo", "sac", "td3") or not path:
        raise ValueError(f"policy {spec!r}: expected ALGO:PATH with ALGO one of ppo, sac, td3")
    if spec not in registry.available():
        if not Path(path).exists():
            raise ValueError(f"policy {spec!r}: {path} does not exist")
        registry.register(spec, _factory(spec, Path(path), algo), kind="RL", training="")
    return spec


_register_shipped()
