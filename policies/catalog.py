"""The trained policies the registry offers: the shipped models and ``ALGO:PATH`` specs.

[`shipped_entries`][] and [`path_entries`][] describe them as [`Entry`][] rows, which
[`policies.registry`][] registers (this module knows no registry).  Listing the shipped models
(when the registry is first used) reads only their ``meta.json`` files, so it imports neither
torch nor stable-baselines3; a model is loaded (and its sha256 checked) when it is built.  A shipped
``meta.json`` that cannot be read (not JSON, not an object, a key of the wrong type) does not take
the other policies down: that model (with its whole seed group) is registered as broken, and
building it gives the one-line error naming the file.

A shipped model whose kept checkpoint is its untrained start (``meta.json`` ``kept.timesteps`` = 0: no
validation beat step 0, so the run kept its zero residual or its random initialization) is not offered: it
would be a learned row that is its base.  A seed group keeps its trained seeds; a policy none of whose seeds
trained is not registered, and asking for it (or for such a seed) gives the one-line reason
([`withdrawn`][]).  An ``ALGO:PATH`` run kept at step 0 is registered, its kind saying so
([`common.kinds.UNTRAINED`][]), and the tables do not count it as learned.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

import agents
from agents.algorithms import ALGORITHMS
from agents.runs import read_meta
from common.kinds import UNTRAINED
from controllers.base import ControlContext, Controller
from envs.interface import Interface

PRETRAINED = Path(agents.__file__).with_name("pretrained")


class Entry(NamedTuple):
    """One trained policy for [`policies.registry.register`][] (its arguments, by the same names)."""

    name: str
    factory: Callable[..., Controller]
    kind: str
    training: str = ""
    members: Sequence[str] = ()
    member_of: str | None = None
    task: str = "wheel_speed"


def _factory(name: str, path: Path, algo: str | None = None) -> Callable[..., Controller]:
    """``factory(context, partners=make, allow_unverified=False)``: the model, its base and driver built by ``make``."""
    def make(context: ControlContext | None = None, *, partners: Callable[[str, ControlContext], Controller],
             allow_unverified: bool = False, **options: Any) -> Controller:
        if options:
            raise ValueError(f"{name}: a trained policy takes no options, got {sorted(options)}")
        from agents.loading import load_policy

        return load_policy(name, path, algo, context, allow_unverified=allow_unverified, make=partners)

    return make


def shipped_entries() -> list[Entry]:
    """Every shipped model of ``agents/pretrained``.

    A folder with ``meta.json`` is one policy under the folder's name.  A folder of per-seed
    folders (``ppo/seed0``, ``ppo/seed1``, …) is one policy trained with several seeds: each seed's
    model is registered as ``ppo@seed0`` …, and ``ppo`` names the group (evaluation runs every
    member on every episode; building ``ppo`` alone gives its first seed).
    """
    every = shipped()  # read each meta.json once: this runs when the registry is first used
    broken = {member.split("@")[0]: error for member, error in _BROKEN.items()}
    out = [Entry(name, _refuse(broken[name.split("@")[0]]), kind="RL (unreadable meta.json)")
           for name in sorted({*broken, *(m for m in [*every, *_BROKEN] if m.split("@")[0] in broken)})]
    for name, group in trained_groups({k: v for k, v in every.items() if k.split("@")[0] not in broken}).items():
        metas = [every[m] for m in group]
        kind = kind_of(metas[0])
        task = metas[0].get("task", "wheel_speed")
        out += [Entry(member, _factory(member, _folder(member)), kind=kind, training=budget(every[member]),
                      member_of=name, task=task) for member in group if member != name]
        out.append(Entry(name, _factory(name, _folder(group[0])), kind=kind, training=group_budget(metas),
                         members=group if group != [name] else (), task=task))
    return out


#: Shipped models whose meta.json could not be read: name -> the one-line error (filled by [`shipped`][]).
_BROKEN: dict[str, str] = {}

#: Shipped models (seeds, or whole policies) left out because they kept step 0: name -> why ([`trained_groups`][]).
_WITHDRAWN: dict[str, str] = {}


def kept_step(meta: dict[str, Any]) -> int | None:
    """The training step of the model a run keeps (``meta.json`` ``kept.timesteps``); None where not recorded."""
    kept = meta.get("kept")
    step = kept.get("timesteps") if isinstance(kept, dict) else None
    return step if isinstance(step, int) and not isinstance(step, bool) else None


def trained_groups(metas: dict[str, dict[str, Any]]) -> dict[str, list[str]]:
    """[`groups`][] less the models kept at step 0, and less the policies left with none (module docstring).

    What is left out is recorded for [`withdrawn`][].
    """
    out = {}
    for name, group in groups(metas).items():
        trained = [m for m in group if kept_step(metas[m]) != 0]
        for member in sorted(set(group) - set(trained)):
            _WITHDRAWN[member] = (f"{_folder(member) / 'meta.json'} keeps its untrained start (kept.timesteps = 0: "
                                  f"no validation beat step 0), so it is not a learned model and is not offered")
        if trained:
            out[name] = trained
        else:
            _WITHDRAWN[name] = (f"no shipped seed of {name} kept a trained model (each meta.json under "
                                f"{_folder(name)} keeps kept.timesteps = 0), so it is not a learned policy and is "
                                f"not offered")
    return out


def withdrawn() -> dict[str, str]:
    """Shipped names left out because their kept model is the untrained start: name -> the one-line reason."""
    return dict(_WITHDRAWN)


def is_trained(name: str) -> bool:
    """True when ``name`` (less a ``formation:`` prefix) is a shipped learned policy or seed offered (trained)."""
    name = name.removeprefix("formation:")
    every = shipped()
    offered = trained_groups(every)
    return name in offered or any(name in group for group in offered.values())


def kind_of(meta: dict[str, Any]) -> str:
    """The kind column of a trained policy from its ``meta.json``: RL, residual, nominal model, formation task."""
    learned = "imitation" if meta.get("learner") == "dagger" else "RL"  # supervised (distill_oracle.py) or reward
    kind = f"{learned} (residual)" if meta.get("residual") else learned
    if Interface.from_mapping(meta.get("interface")).uses_model:
        kind += " + nominal model"
    task = meta.get("task", "wheel_speed")
    if task != "wheel_speed":
        kind += f", trained for {task}"
    if kept_step(meta) == 0:
        kind += f" ({UNTRAINED})"
    return kind


def _run_meta(path: Path) -> dict[str, Any] | None:
    """The ``meta.json`` of run folder ``path`` (or of the run a model zip ``path`` lies in); None if none is readable.

    Only for the tables' kind and budget: loading the model checks the run for real.
    """
    folder = path if path.is_dir() else path.parent
    try:
        return read_meta(folder) if (folder / "meta.json").is_file() else None
    except ValueError:
        return None


def _refuse(error: str) -> Callable[..., Controller]:
    def make(context: Any = None, **options: Any) -> Controller:
        raise ValueError(error)

    return make


def _folder(member: str) -> Path:
    return PRETRAINED / member.replace("@", "/")


def path_entries(spec: str) -> list[Entry]:
    """``ALGO:PATH`` as policies: the run's (or, for a folder of seeds, each seed's and then the group's).

    PATH is a run folder or a model zip, or a folder of ``seed<k>/`` run folders (one configuration
    trained with several seeds, as a sweep writes them): then each seed is a member, as for the
    shipped seed groups.
    """
    algo, _, path = spec.partition(":")
    if algo not in ALGORITHMS or not path:
        raise ValueError(f"policy {spec!r}: expected ALGO:PATH with ALGO one of {', '.join(ALGORITHMS)}")
    if not Path(path).exists():
        raise ValueError(f"policy {spec!r}: {path} does not exist")
    seeds = sorted(p.parent for p in Path(path).glob("seed*/meta.json")) if Path(path).is_dir() else []
    if seeds and not (Path(path) / "meta.json").is_file():  # a configuration trained with several seeds
        metas = [read_meta(s) for s in seeds]
        _same_configuration(spec, seeds, metas)
        names = [f"{spec}@{s.name}" for s in seeds]
        out = [Entry(name, _factory(name, folder, algo), kind=kind_of(meta), training=budget(meta), member_of=spec,
                     task=meta.get("task", "wheel_speed"))
               for name, folder, meta in zip(names, seeds, metas, strict=True)]
        # the group is learned when any seed is: its kind is that of its first trained seed
        first = next((m for m in metas if kept_step(m) != 0), metas[0])
        return [*out, Entry(spec, _factory(spec, seeds[0], algo), kind=kind_of(first),
                            training=group_budget(metas), members=names, task=metas[0].get("task", "wheel_speed"))]
    run_meta = _run_meta(Path(path))
    return [Entry(spec, _factory(spec, Path(path), algo), kind=kind_of(run_meta) if run_meta else "RL",
                  training=budget(run_meta) if run_meta else "", task=(run_meta or {}).get("task", "wheel_speed"))]


#: What a run's ``meta.json`` records of its configuration (``config`` less its seed): the runs of one
#: policy trained with several seeds agree on all of it.
CONFIGURATION_KEYS = ("algo", "agent", "residual", "residual_level", "residual_scale", "driver", "task", "scenario",
                      "n_envs", "timesteps", "hyperparams", "interface", "config")


def _same_configuration(spec: str, folders: list[Path], metas: list[dict[str, Any]]) -> None:
    """``ValueError`` unless every run of ``folders`` is the first one's configuration, apart from the seed."""
    def configuration(meta: dict[str, Any]) -> dict[str, Any]:
        out = {k: meta.get(k) for k in CONFIGURATION_KEYS}
        out["config"] = {k: v for k, v in (meta.get("config") or {}).items() if k != "seed"}
        return out

    first = configuration(metas[0])
    for folder, meta in zip(folders[1:], metas[1:], strict=True):
        this = configuration(meta)
        diff = [k for k in CONFIGURATION_KEYS if this[k] != first[k]]
        if diff:
            key = diff[0]
            if key == "config":
                key = next(f"config.{k}" for k in sorted({*this["config"], *first["config"]})
                           if this["config"].get(k) != first["config"].get(k))
            a, b = (_value(c, key) for c in (first, this))
            raise ValueError(f"policy {spec!r}: {folder.name} is another configuration, not another seed of "
                             f"{folders[0].name} (meta.json {key}: {a} in {folders[0].name}, {b} in {folder.name}); "
                             f"evaluate each as its own policy ({spec.partition(':')[0]}:{folder})")


def _value(configuration: dict[str, Any], key: str) -> str:
    outer, _, inner = key.partition(".")
    value = configuration[outer].get(inner) if inner else configuration[outer]
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def shipped() -> dict[str, dict[str, Any]]:
    """Metadata of every readable shipped model by registry name (``ppo`` or, in a seed group, ``ppo@seed0``).

    An unreadable one is left out and its error kept for the registry (module docstring).
    """
    out = {}
    for meta_path in sorted(PRETRAINED.glob("*/meta.json")) + sorted(PRETRAINED.glob("*/*/meta.json")):
        rel = meta_path.parent.relative_to(PRETRAINED)
        name = "@".join(rel.parts)
        try:
            out[name] = read_meta(meta_path.parent)
        except ValueError as err:
            _BROKEN[name] = str(err)
    return out


def groups(metas: dict[str, dict[str, Any]] | None = None) -> dict[str, list[str]]:
    """Shipped policies and the models each is evaluated with (its seeds, or itself).

    ``metas`` is [`shipped`][]'s answer when the caller already has it.
    """
    out: dict[str, list[str]] = {}
    for name in shipped() if metas is None else metas:
        out.setdefault(name.split("@")[0], []).append(name)
    return {k: sorted(v) for k, v in sorted(out.items())}


def group_budget(metas: list[dict[str, Any]]) -> str:
    """Training budget of a policy trained with ``len(metas)`` seeds: seeds × steps, kept steps, wall time per seed."""
    if len(metas) == 1:
        return budget(metas[0])
    steps = [int(m.get("steps_done") or m.get("timesteps") or 0) for m in metas]
    walls = [float(m.get("wall_time_s") or 0.0) for m in metas]
    cpus = metas[0].get("provenance", {}).get("cpus", "?")
    kept = [kept_step(m) for m in metas]
    text = f"{len(metas)} seeds × {max(steps):,} steps"
    if any(k is not None for k in kept):
        text += " (kept " + " / ".join("final" if k is None else f"{k:,}" for k in kept) + ")"
    known = [w for w in walls if w > 0]  # a seed without a recorded wall time says nothing of it (not "0 min")
    return text + (f", {wall_text(float(np.mean(known)))} each on {cpus} cores" if known else "")


def wall_text(seconds: float) -> str:
    """A wall time for the tables: ``40 s`` under a minute (never "0 min"), ``12 min``, ``2.5 h`` from 90 min."""
    if seconds < 59.5:
        return f"{seconds:.0f} s"
    return f"{seconds / 60:.0f} min" if seconds < 5400 else f"{seconds / 3600:.1f} h"


def budget(meta: dict[str, Any]) -> str:
    """Training budget text for the tables: steps, the kept step (where recorded) and wall time."""
    steps = meta.get("steps_done") or meta.get("timesteps")
    wall = meta.get("wall_time_s")
    kept = kept_step(meta)
    text = f"{int(steps):,} steps" if steps else ""
    if text and kept is not None:
        text += f" (kept {kept:,})"
    if wall:
        text += f", {wall_text(float(wall))} on {meta.get('provenance', {}).get('cpus', '?')} cores"
    return text
