"""The trained policies the registry offers: the shipped models and ``ALGO:PATH`` specs.

:func:`register_all` is a provider of :mod:`controllers.registry` (called when the registry is
first used): it reads only the shipped ``meta.json`` files, so listing policies imports neither
torch nor stable-baselines3; a model is loaded (and its sha256 checked) when it is built.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from controllers import registry

PRETRAINED = Path(__file__).with_name("pretrained")


def _factory(name: str, path: Path, algo: str | None = None) -> Any:
    def make(context: Any = None, **options: Any) -> Any:
        if options:
            raise ValueError(f"{name}: a trained policy takes no options, got {sorted(options)}")
        from agents import settings
        from agents.loading import load_policy

        return load_policy(name, path, algo, context, allow_unverified=settings.ALLOW_UNVERIFIED)

    return make


def register_all() -> None:
    """Register every shipped model of ``agents/pretrained`` under its folder name."""
    for name, meta in shipped().items():
        registry.register(name, _factory(name, PRETRAINED / name),
                          kind="RL (residual)" if meta.get("residual") else "RL", training=budget(meta))


def register_path(spec: str) -> str:
    """Register ``ALGO:PATH`` (a run folder or model zip) as a policy; returns its registry name."""
    from agents.algorithms import ALGORITHMS

    algo, _, path = spec.partition(":")
    if algo not in ALGORITHMS or not path:
        raise ValueError(f"policy {spec!r}: expected ALGO:PATH with ALGO one of {', '.join(ALGORITHMS)}")
    if spec not in registry.available():
        if not Path(path).exists():
            raise ValueError(f"policy {spec!r}: {path} does not exist")
        registry.register(spec, _factory(spec, Path(path), algo), kind="RL", training="")
    return spec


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
