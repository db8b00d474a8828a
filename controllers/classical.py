"""The classical controllers' name table: ``make(name, context, **options)``, ``available()``.

The model-based and neuro-robust controllers of this package (:data:`CLASSES`), with default gains
from ``controllers/gains.yaml`` (written by ``scripts/tune_gains.py``); aliases (:data:`ALIASES`);
and ``formation:NAME`` / ``velocity:NAME`` over one of them (the l–ψ formation law of
:mod:`controllers.formation`, :func:`formation_of`).  Nothing here knows learned policies or
plug-ins: every policy name, those included, is :mod:`policies.registry`'s, which builds the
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

CLASSES: dict[str, type[ControllerBase]] = {c.name: c for c in (
    NeuroRobust, NeuroRobustLP, NeuroRobustLPFixedGain, NeuroRobustNoLearn, NeuroRobustSP, NominalFL, Oracle, PID,
    ADRC, DOB, SMC, SuperTwisting, LQI, Hinf, MPC, L1Adaptive)}

#: Other names of the same policy: ``neurorobust`` *is* the paper's form (see controllers/neurorobust.py).
ALIASES: dict[str, str] = {"neurorobust-paper": "neurorobust"}

#: ``formation:NAME`` composes the l–ψ formation law with wheel controller NAME; ``velocity:NAME`` is NAME
#: tracking a commanded follower velocity alone (the law off: what a learned formation layer drives).
FORMATION_PREFIX = "formation"
VELOCITY_PREFIX = "velocity"


@functools.cache
def tuned_gains() -> dict[str, dict[str, Any]]:
    """Gains from ``gains.yaml`` (empty if the file is absent)."""
    if not GAINS_FILE.is_file():
        return {}
    data = load_yaml(GAINS_FILE.read_text(), str(GAINS_FILE)) or {}
    gains = data.get("gains", {})
    unknown = sorted(set(gains) - set(CLASSES))
    if unknown:
        raise ValueError(f"{GAINS_FILE}: gains for unknown controller(s) {unknown}")
    return {k: dict(v) for k, v in gains.items()}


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
        tuned = {k: v for k, v in tuned_gains().get(_gains_of(name), {}).items() if k not in cls.fixed}
        return cls(context, **{**tuned, **options})
    raise ValueError(f"unknown controller {name!r}; available: {', '.join(available())}")


def option_defaults(name: str) -> dict[str, Any]:
    """The options of a classical controller with their effective defaults."""
    name = canonical(name)
    if name not in CLASSES:
        raise ValueError(f"unknown controller {name!r}")
    cls = CLASSES[name]
    return {**cls.defaults, **tuned_gains().get(_gains_of(name), {}), **cls.fixed}


def _gains_of(name: str) -> str:
    """Whose tuned gains a controller runs with: its own, or (an ablation) those of ``gains_from``."""
    return CLASSES[name].gains_from or name
