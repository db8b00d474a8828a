"""The one registry of policy names: ``make(name, context, **options)`` and ``available()``.

Default gains are the class defaults overridden by ``controllers/gains.yaml``, which the tuning
script (``scripts/tune_gains.py``) writes from the paper scenario alone.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from pathlib import Path
from typing import Any

from controllers.adrc import ADRC
from controllers.base import ControlContext, Controller, ControllerBase
from controllers.dob import DOB
from controllers.feedback_linearization import NominalFL, Oracle
from controllers.neurorobust import NeuroRobust, NeuroRobustPaper, NeuroRobustSP
from controllers.pid import PID
from controllers.sliding_mode import SMC, SuperTwisting

GAINS_FILE = Path(__file__).with_name("gains.yaml")

_CLASSES: dict[str, type[ControllerBase]] = {c.name: c for c in (
    NeuroRobust, NeuroRobustPaper, NeuroRobustSP, NominalFL, Oracle, PID, ADRC, DOB, SMC, SuperTwisting)}
_FACTORIES: dict[str, Callable[..., Controller]] = {}
_INFO: dict[str, dict[str, str]] = {}


@functools.cache
def tuned_gains() -> dict[str, dict[str, Any]]:
    """Gains from ``gains.yaml`` (empty if the file is absent)."""
    if not GAINS_FILE.is_file():
        return {}
    import yaml

    data = yaml.safe_load(GAINS_FILE.read_text()) or {}
    gains = data.get("gains", {})
    unknown = sorted(set(gains) - set(_CLASSES))
    if unknown:
        raise ValueError(f"{GAINS_FILE}: gains for unknown controller(s) {unknown}")
    return {k: dict(v) for k, v in gains.items()}


def register(name: str, factory: Callable[..., Controller], kind: str = "RL", training: str = "") -> None:
    """Add a policy factory ``factory(context, **options)`` (the RL agents), with its kind and training budget."""
    if name in _CLASSES or name in _FACTORIES:
        raise ValueError(f"policy {name!r} is already registered")
    _FACTORIES[name] = factory
    _INFO[name] = {"kind": kind, "training": training}


def kind(name: str) -> str:
    """What a policy is, for the tables: oracle (ground truth), neuro-robust, classical or RL."""
    if name == "oracle":
        return "oracle (ground truth)"
    if name.startswith("neurorobust") and name in _CLASSES:
        return "neuro-robust"
    if name in _CLASSES:
        return "classical"
    return _INFO.get(name, {}).get("kind", "RL")


def training_budget(name: str) -> str:
    """The training budget of a learned policy ('' for model-based ones)."""
    return _INFO.get(name, {}).get("training", "")


def available() -> list[str]:
    """Every registered policy name."""
    return sorted([*_CLASSES, *_FACTORIES])


def make(name: str, context: ControlContext | None = None, **options: Any) -> Controller:
    """Build policy ``name``; unknown names and unknown options raise ``ValueError``."""
    if name in _CLASSES:
        cls = _CLASSES[name]
        merged = {**tuned_gains().get(name, {}), **options}
        return cls(context, **merged)
    if name in _FACTORIES:
        return _FACTORIES[name](context, **options)
    raise ValueError(f"unknown policy {name!r}; available: {', '.join(available())}")


def option_defaults(name: str) -> dict[str, Any]:
    """The options of a classical controller with their effective defaults."""
    if name not in _CLASSES:
        raise ValueError(f"unknown controller {name!r}")
    return {**_CLASSES[name].defaults, **tuned_gains().get(name, {})}
