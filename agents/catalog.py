"""The trained policies the registry offers: the shipped models and ``ALGO:PATH`` specs.

:func:`register_all` is a provider of :mod:`controllers.registry` (called when the registry is
first used): it reads only the shipped ``meta.json`` files, so listing policies imports neither
torch nor stable-baselines3; a model is loaded (and its sha256 checked) when it is built.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from controllers import registry
from envs.interface import Interface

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
    """Register every shipped model of ``agents/pretrained``.

    A folder with ``meta.json`` is one policy under the folder's name.  A folder of per-seed
    folders (``ppo/seed0``, ``ppo/seed1``, …) is one policy trained with several seeds: each seed's
    model is registered as ``ppo@seed0`` …, and ``ppo`` names the group (evaluation runs every
    member on every episode; building ``ppo`` alone gives its first seed).
    """
    every = shipped()  # read each meta.json once: this runs when the registry is first used
    for name, group in groups(every).items():
        metas = [every[m] for m in group]
        kind = "RL (residual)" if metas[0].get("residual") else "RL"
        if Interface.from_mapping(metas[0].get("interface")).uses_model:
            kind += " + nominal model"
        task = metas[0].get("task", "wheel_speed")
        if task == "formation":
            kind += ", trained for formation"
        for member in group:
            if member != name:
                registry.register(member, _factory(member, _folder(member)), kind=kind,
                                  training=budget(every[member]), member_of=name, task=task)
        registry.register(name, _factory(name, _folder(group[0])), kind=kind, training=group_budget(metas),
                          members=group if group != [name] else (), task=task)


def _folder(member: str) -> Path:
    return PRETRAINED / member.replace("@", "/")


def register_path(spec: str) -> str:
    """Register ``ALGO:PATH`` as a policy; returns its registry name.

    PATH is a run folder or a model zip, or a folder of ``seed<k>/`` run folders (one configuration
    trained with several seeds, as a sweep writes them): then each seed is a member, as for the
    shipped seed groups.
    """
    from agents.algorithms import ALGORITHMS

    algo, _, path = spec.partition(":")
    if algo not in ALGORITHMS or not path:
        raise ValueError(f"policy {spec!r}: expected ALGO:PATH with ALGO one of {', '.join(ALGORITHMS)}")
    if spec not in registry.available():
        if not Path(path).exists():
            raise ValueError(f"policy {spec!r}: {path} does not exist")
        seeds = sorted(p.parent for p in Path(path).glob("seed*/meta.json")) if Path(path).is_dir() else []
        if seeds and not (Path(path) / "meta.json").is_file():  # a configuration trained with several seeds
            metas = [json.loads((s / "meta.json").read_text()) for s in seeds]
            names = [f"{spec}@{s.name}" for s in seeds]
            for name, folder, meta in zip(names, seeds, metas, strict=True):
                registry.register(name, _factory(name, folder, algo), kind="RL", training=budget(meta), member_of=spec,
                                  task=meta.get("task", "wheel_speed"))
            registry.register(spec, _factory(spec, seeds[0], algo), kind="RL", training=group_budget(metas),
                              members=names, task=metas[0].get("task", "wheel_speed"))
        else:
            registry.register(spec, _factory(spec, Path(path), algo), kind="RL", training="")
    return spec


def shipped() -> dict[str, dict[str, Any]]:
    """Metadata of every shipped model by registry name (``ppo`` or, in a seed group, ``ppo@seed0``)."""
    out = {}
    for meta_path in sorted(PRETRAINED.glob("*/meta.json")) + sorted(PRETRAINED.glob("*/*/meta.json")):
        rel = meta_path.parent.relative_to(PRETRAINED)
        out["@".join(rel.parts)] = json.loads(meta_path.read_text())
    return out


def groups(metas: dict[str, dict[str, Any]] | None = None) -> dict[str, list[str]]:
    """Shipped policies and the models each is evaluated with (its seeds, or itself).

    ``metas`` is :func:`shipped`'s answer when the caller already has it.
    """
    out: dict[str, list[str]] = {}
    for name in shipped() if metas is None else metas:
        out.setdefault(name.split("@")[0], []).append(name)
    return {k: sorted(v) for k, v in sorted(out.items())}


def group_budget(metas: list[dict[str, Any]]) -> str:
    """Training budget of a policy trained with ``len(metas)`` seeds: seeds × steps, wall time per seed."""
    if len(metas) == 1:
        return budget(metas[0])
    steps = [int(m.get("steps_done") or m.get("timesteps") or 0) for m in metas]
    walls = [float(m.get("wall_time_s") or 0.0) for m in metas]
    cpus = metas[0].get("provenance", {}).get("cpus", "?")
    return f"{len(metas)} seeds × {max(steps):,} steps, {np.mean(walls) / 60:.0f} min each on {cpus} cores"


def budget(meta: dict[str, Any]) -> str:
    """Training budget text for the tables: steps and wall time."""
    steps = meta.get("steps_done") or meta.get("timesteps")
    wall = meta.get("wall_time_s")
    text = f"{int(steps):,} steps" if steps else ""
    if wall:
        text += f", {wall / 60:.0f} min on {meta.get('provenance', {}).get('cpus', '?')} cores"
    return text
