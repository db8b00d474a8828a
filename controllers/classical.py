"""The classical controllers' name table: ``make(name, context, **options)``, ``available()``.

The model-based and neuro-robust controllers of this package ([`CLASSES`][]), with default gains
from ``controllers/gains.yaml`` (written by ``scripts/tune_gains.py``); aliases ([`ALIASES`][]);
and ``formation:NAME`` / ``velocity:NAME`` over one of them (the l–ψ formation law of
[`controllers.formation`][], [`formation_of`][]).  Nothing here knows learned policies or
plug-ins: every policy name, those included, is [`policies.registry`][]'s, which builds the
classical ones through this table.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from pathlib import Path
from typing import Any

from common.safe_yaml import load_yaml
from controllers.adrc import ADRC
from controllers.base import ControlContext, Controller, ControllerBase
from controllers.dob import DOB
from controllers.feedback_linearization import NominalFL, Oracle
from controllers.formation import FormationController
from controllers.hinf import Hinf
from controllers.l1_adaptive import L1Adaptive
from controllers.lqi import LQI
from controllers.mpc import MPC
from controllers.neurorobust import (
    NeuroRobust,
    NeuroRobustLP,
    NeuroRobustLPFixedGain,
    NeuroRobustNoLearn,
    NeuroRobustSP,
)
from controllers.pid import PID
from controllers.sliding_mode import SMC, SuperTwisting

GAINS_FILE = Path(__file__).with_name("gains.yaml")
#: The paper-scenario procedure's gains, frozen (the ``NAME-papertuned`` ablations run them).
PAPER_GAINS_FILE = Path(__file__).with_name("gains_paper.yaml")
PAPER_TUNED_SUFFIX = "-papertuned"
#: The controllers whose paper-scenario gains differ from the protocol's (``NAME-papertuned`` rows).
PAPER_TUNED = ("adrc", "dob", "smc", "super-twisting", "neurorobust-sp")


def _paper_tuned(cls: type[ControllerBase]) -> type[ControllerBase]:
    """The ablation ``NAME-papertuned``: controller ``cls`` with the gains tuned on the paper scenario alone."""
    doc = (f"{cls.__name__} with its paper-scenario gains (``controllers/gains_paper.yaml``), the ablation of the "
           f"tuning protocol.\n\n{cls.__doc__ or ''}")
    return type(f"{cls.__name__}PaperTuned", (cls,), {
        "name": cls.name + PAPER_TUNED_SUFFIX, "__doc__": doc, "search_space": {},
        "ablation": "gains tuned on the paper scenario alone", "__module__": cls.__module__})


_BUILT_IN: tuple[type[ControllerBase], ...] = (
    NeuroRobust, NeuroRobustLP, NeuroRobustLPFixedGain, NeuroRobustNoLearn, NeuroRobustSP, NominalFL, Oracle, PID,
    ADRC, DOB, SMC, SuperTwisting, LQI, Hinf, MPC, L1Adaptive)
CLASSES: dict[str, type[ControllerBase]] = {c.name: c for c in (
    *_BUILT_IN, *(_paper_tuned(c) for c in _BUILT_IN if c.name in PAPER_TUNED))}

#: Other names of the same policy: ``neurorobust`` *is* the paper's form (see controllers/neurorobust.py).
ALIASES: dict[str, str] = {"neurorobust-paper": "neurorobust"}

#: ``formation:NAME`` composes the l–ψ formation law with wheel controller NAME; ``velocity:NAME`` is NAME
#: tracking a commanded follower velocity alone (the law off: what a learned formation layer drives).
FORMATION_PREFIX = "formation"
VELOCITY_PREFIX = "velocity"


def _gains_file(path: Path) -> dict[str, Any]:
    """A gains file's mapping (empty if absent), its controllers checked by name."""
    if not path.is_file():
        return {}
    data = load_yaml(path.read_text(), str(path)) or {}
    unknown = sorted(set(data.get("gains", {})) - set(CLASSES))
    if unknown:
        raise ValueError(f"{path}: gains for unknown controller(s) {unknown}")
    return dict(data)


@functools.cache
def tuned_gains() -> dict[str, dict[str, Any]]:
    """Gains from ``gains.yaml`` (empty if the file is absent)."""
    return {k: dict(v) for k, v in _gains_file(GAINS_FILE).get("gains", {}).items()}


@functools.cache
def paper_gains() -> dict[str, dict[str, Any]]:
    """The paper-scenario procedure's gains from ``gains_paper.yaml`` (empty if the file is absent)."""
    return {k: dict(v) for k, v in _gains_file(PAPER_GAINS_FILE).get("gains", {}).items()}


def information(name: str) -> str:
    """What classical controller ``name`` knows of the plant: nominal model, identified online or ground truth."""
    name = canonical(name)
    if name not in CLASSES:
        raise ValueError(f"unknown controller {name!r}")
    return CLASSES[name].information


def tuning(name: str) -> str:
    """How classical controller ``name``'s gains were chosen (data, trials), for the tables' tuning column."""
    name = canonical(name)
    if name not in CLASSES:
        raise ValueError(f"unknown controller {name!r}")
    if name.endswith(PAPER_TUNED_SUFFIX):
        return "paper scenario, grid + refinement"
    source = _gains_of(name)
    text = _gains_file(GAINS_FILE).get("tuning", {}).get(source, "")
    if not text:
        return "untuned (class defaults)"
    return text if source == name else f"{source}'s gains ({text})"


def canonical(name: str) -> str:
    """The name behind an alias (the name itself otherwise), also inside ``formation:ALIAS``."""
    prefix, sep, rest = name.partition(":")
    if sep and prefix in (FORMATION_PREFIX, VELOCITY_PREFIX) and rest in ALIASES:
        return f"{prefix}:{ALIASES[rest]}"
    return ALIASES.get(name, name)


def available(aliases: bool = True) -> list[str]:
    """Every classical controller's name (with the aliases unless ``aliases=False``)."""
    return sorted([*CLASSES, *(ALIASES if aliases else ())])


def formation_of(name: str, wheel: str, make_wheel: Callable[..., Controller], context: ControlContext | None,
                 law: bool = True, **options: Any) -> Controller:
    """Policy ``name``: the formation law (``law=False``: a commanded velocity alone) over wheel controller ``wheel``.

    ``make_wheel(wheel, context, **options)`` builds the wheel controller; ``options`` go to the law.
    """
    # The oracle's followers otherwise track the robot ahead's true speeds, not the law's command.
    inner_options = {"chain": 0.0} if wheel == "oracle" else {}
    law_options = {} if law else {"law": 0.0}
    return FormationController(name, make_wheel(wheel, context, **inner_options), context,
                               **{**law_options, **options})


def make(name: str, context: ControlContext | None = None, **options: Any) -> Controller:
    """Build classical controller ``name`` (or ``formation:NAME`` / ``velocity:NAME`` over one): ``ValueError`` else."""
    name = canonical(name)
    prefix, sep, wheel = name.partition(":")
    if sep and prefix in (FORMATION_PREFIX, VELOCITY_PREFIX) and wheel in CLASSES:
        return formation_of(name, wheel, make, context, law=prefix == FORMATION_PREFIX, **options)
    if name in CLASSES:
        cls = CLASSES[name]
        tuned = {k: v for k, v in _gains_for(name).items() if k not in cls.fixed}
        return cls(context, **{**tuned, **options})
    raise ValueError(f"unknown controller {name!r}; available: {', '.join(available())}")


def option_defaults(name: str) -> dict[str, Any]:
    """The options of a classical controller with their effective defaults."""
    name = canonical(name)
    if name not in CLASSES:
        raise ValueError(f"unknown controller {name!r}")
    cls = CLASSES[name]
    return {**cls.defaults, **_gains_for(name), **cls.fixed}


def _gains_of(name: str) -> str:
    """Whose tuned gains a controller runs with: its own, or (an ablation) those of ``gains_from``."""
    return CLASSES[name].gains_from or name


def _gains_for(name: str) -> dict[str, Any]:
    """The gains controller ``name`` runs with: the protocol's, or a ``-papertuned`` row's paper-scenario ones."""
    if name.endswith(PAPER_TUNED_SUFFIX):
        return paper_gains().get(name.removesuffix(PAPER_TUNED_SUFFIX), {})
    return tuned_gains().get(_gains_of(name), {})
