"""Formations as scenario data, and the planar geometry of separation–bearing (l–ψ) formation keeping.

A formation gives every follower a *slot*: a separation l_d [m] and a bearing ψ_d to one robot
ahead of it in the chain, its *formation leader* (the robot ahead by default).  The geometry is that of
Desai, Ostrowski & Kumar (IEEE T-RA 17(6), 2001): the follower's *reference point* is the point
``offset`` d [m] ahead of its wheel axle on its heading, q_i = p_i + d (cos θ_i, sin θ_i), and

    l   = ‖q_i − p_j‖,                 the separation from the leader j's axle centre p_j,
    ψ   = atan2(q_i − p_j) − θ_j,      the bearing of q_i in the leader's frame (180° = straight behind,
                                       90° = to the leader's left),
    β   = θ_j − θ_i,                   the relative heading.

The slot of follower i is the point s_i = p_j + l_d (cos(θ_j + ψ_d), sin(θ_j + ψ_d)), and its slot
error is q_i − s_i [m]: zero exactly when l = l_d and ψ = ψ_d.  Bearings are degrees in scenario files
and radians everywhere else; angles are wrapped to (−π, π].

Schema of a scenario's ``formation`` section (see [`envs.scenarios`][])::

    formation:
      shape: wedge            # column | wedge | line (the named shapes below), with
      spacing: 0.6            # the separation of every slot [m]
      # or slots: [{separation: 0.6, bearing: 150.0, leader: leader}, ...]   # one per follower
      offset: 0.1             # d [m], the reference point ahead of the axle (default 0.1: just past the
                              # 0.0975 m half axle, so the point is on the robot's front edge)
      start: {separation: 0.1, bearing: 10.0, heading: 0.0}  # how far off its slot each follower
                              # starts [m, deg, deg] (the default)
      noise: {separation: 0.0, bearing: 0.0}   # std of the relative measurements [m, deg]

Named shapes, follower k = 1 … N (leaders chosen so each shape holds for any N):

* ``column``: behind the robot ahead (ψ_d = 180°);
* ``wedge``: a V behind the leader: odd followers behind-left (150°), even ones behind-right (210°),
  each of the robot two places ahead in its arm (followers 1 and 2 of the chain's leader);
* ``line``: abreast, odd followers to the left (90°) and even to the right (270°) of the robot two
  places ahead in their arm (followers 1 and 2 of the chain's leader).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numba.extending import register_jitable

from envs.reference_kinds import as_number

SHAPES = ("column", "wedge", "line")

#: Bearings [deg] of the named shapes: (odd followers, even followers).
_SHAPE_BEARINGS = {"column": (180.0, 180.0), "wedge": (150.0, 210.0), "line": (90.0, 270.0)}

DEFAULT_OFFSET = 0.1
DEFAULT_START = (0.1, 10.0, 0.0)


@dataclasses.dataclass(frozen=True)
class Slot:
    """One follower's set point: ``separation`` l_d [m] and ``bearing`` ψ_d [deg] to robot ``leader`` (chain index)."""

    separation: float
    bearing: float
    leader: int

    @property
    def bearing_rad(self) -> float:
        """ψ_d [rad], wrapped to (−π, π]."""
        return wrap(math.radians(self.bearing))


@dataclasses.dataclass(frozen=True)
class Formation:
    """Slots of followers 1 … N (``slots[k − 1]`` is follower k's); validated on construction."""

    slots: tuple[Slot, ...]
    shape_name: str | None = None
    """The named shape these slots were made from (None: explicit slots); it re-forms for another chain length."""
    spacing: float | None = None
    """The named shape's separation [m]."""

    def __post_init__(self) -> None:
        if not isinstance(self.slots, tuple):
            object.__setattr__(self, "slots", tuple(self.slots))
        if not self.slots:
            raise ValueError("a formation needs at least one slot (one per follower)")
        for k, slot in enumerate(self.slots, start=1):
            if not isinstance(slot, Slot):
                raise ValueError(f"formation slot {k} must be a Slot, got {slot!r}")
            if not (math.isfinite(slot.separation) and slot.separation > 0):
                raise ValueError(f"formation slot {k}: separation must be a positive number of metres, "
                                 f"got {slot.separation!r}")
            if not math.isfinite(slot.bearing):
                raise ValueError(f"formation slot {k}: bearing must be a finite number of degrees, "
                                 f"got {slot.bearing!r}")
            if not 0 <= slot.leader < k:
                raise ValueError(f"formation slot {k}: its leader must be a robot ahead of follower_{k} "
                                 f"(chain index 0 … {k - 1}), got {slot.leader}")

    @classmethod
    def shape(cls, name: str, spacing: float, followers: int) -> Formation:
        """The named shape ``name`` ([`SHAPES`][]) with separation ``spacing`` [m] for ``followers`` followers."""
        if name not in SHAPES:
            raise ValueError(f"unknown formation shape {name!r}; shapes are {', '.join(SHAPES)}")
        odd, even = _SHAPE_BEARINGS[name]
        slots = []
        for k in range(1, followers + 1):
            leader = k - 1 if name == "column" else max(0, k - 2)
            slots.append(Slot(float(spacing), odd if k % 2 else even, leader))
        return cls(tuple(slots), name, float(spacing))

    def resized(self, followers: int) -> Formation:
        """The formation for a chain of ``followers`` followers (a named shape re-forms; explicit slots must fit)."""
        if len(self.slots) == followers:
            return self
        if self.shape_name is None or self.spacing is None:
            raise ValueError(f"the formation has {len(self.slots)} explicit slot(s) for {followers} follower(s); "
                             f"give one slot per follower")
        return Formation.shape(self.shape_name, self.spacing, followers)

    def as_dict(self, agents: Sequence[str]) -> dict[str, Any]:
        """The schema form: the shape and spacing, or the slots with their leaders by name."""
        if self.shape_name is not None:
            return {"shape": self.shape_name, "spacing": self.spacing}
        return {"slots": [{"separation": s.separation, "bearing": s.bearing, "leader": agents[s.leader]}
                          for s in self.slots]}

    def table(self) -> np.ndarray:
        """``(N, 3)`` rows (leader index, l_d [m], ψ_d [rad]) for followers 1 … N."""
        return np.array([[s.leader, s.separation, s.bearing_rad] for s in self.slots], dtype=float)


@dataclasses.dataclass(frozen=True)
class FormationTask:
    """A scenario's formation section: the base formation, the reference point, the start and the sensors."""

    formation: Formation
    offset: float = DEFAULT_OFFSET
    """d [m]: the follower's reference point ahead of its axle."""
    start: tuple[float, float, float] = DEFAULT_START
    """How far off its slot each follower starts: separation [m], bearing [deg], heading [deg]."""
    noise: tuple[float, float] = (0.0, 0.0)
    """Std of the measured separation [m] and of the measured bearing and relative heading [deg]."""

    def __post_init__(self) -> None:
        if not isinstance(self.formation, Formation):
            raise ValueError(f"formation must be a Formation, got {self.formation!r}")
        if not (math.isfinite(self.offset) and self.offset > 0):
            raise ValueError(f"formation offset d must be a positive number of metres, got {self.offset!r}")
        if len(self.start) != 3 or not all(math.isfinite(v) for v in self.start):
            raise ValueError(f"formation start must be finite (separation, bearing, heading), got {self.start!r}")
        if len(self.noise) != 2 or not all(math.isfinite(v) and v >= 0 for v in self.noise):
            raise ValueError(f"formation noise must be two stds >= 0 (separation [m], bearing [deg]), "
                             f"got {self.noise!r}")

    def resized(self, followers: int) -> FormationTask:
        """The section for a chain of ``followers`` followers ([`Formation.resized`][])."""
        return dataclasses.replace(self, formation=self.formation.resized(followers))

    def as_dict(self, agents: Sequence[str]) -> dict[str, Any]:
        """The schema form."""
        return {**self.formation.as_dict(agents), "offset": self.offset,
                "start": dict(zip(("separation", "bearing", "heading"), self.start, strict=True)),
                "noise": dict(zip(("separation", "bearing"), self.noise, strict=True))}


def _refuse_unknown(where: str, given: Mapping[str, Any], allowed: Sequence[str]) -> None:
    unknown = sorted(set(given) - set(allowed))
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {unknown}; allowed keys are {sorted(allowed)}")


def formation_from_mapping(spec: Any, followers: int, agents: Sequence[str], where: str = "formation") -> Formation:
    """A [`Formation`][] from ``{shape, spacing}`` or ``{slots: [...]}`` (unknown keys refused by name)."""
    if not isinstance(spec, Mapping):
        raise ValueError(f"{where} must be a mapping ({{shape, spacing}} or {{slots}}), got {spec!r}")
    _refuse_unknown(where, spec, ("shape", "spacing", "slots"))
    if ("slots" in spec) == ("shape" in spec):
        given = "both" if "slots" in spec else "neither"
        raise ValueError(f"{where}: give either shape (with spacing) or slots, not {given}")
    if followers < 1:
        raise ValueError(f"{where}: a formation needs at least one follower")
    if "shape" in spec:
        spacing = as_number(f"{where}.spacing", spec.get("spacing", 0.6))
        if not spacing > 0:
            raise ValueError(f"{where}.spacing must be positive [m], got {spacing!r}")
        return Formation.shape(str(spec["shape"]), spacing, followers)
    slots = spec["slots"]
    if not isinstance(slots, Sequence) or isinstance(slots, str):
        raise ValueError(f"{where}.slots must be a list with one slot per follower, got {slots!r}")
    if len(slots) != followers:
        raise ValueError(f"{where}.slots has {len(slots)} slot(s) for {followers} follower(s); give one per follower")
    out = []
    for k, item in enumerate(slots, start=1):
        here = f"{where}.slots[{k - 1}]"
        if not isinstance(item, Mapping):
            raise ValueError(f"{here} must be a mapping {{separation, bearing[, leader]}}, got {item!r}")
        _refuse_unknown(here, item, ("separation", "bearing", "leader"))
        for key in ("separation", "bearing"):
            if key not in item:
                raise ValueError(f"{here} needs {key!r}")
        leader = item.get("leader", agents[k - 1])
        if leader not in agents:
            raise ValueError(f"{here}.leader {leader!r} is not an agent; agents are {list(agents)}")
        out.append(Slot(as_number(f"{here}.separation", item["separation"]),
                        as_number(f"{here}.bearing", item["bearing"]), list(agents).index(leader)))
    try:
        return Formation(tuple(out))
    except ValueError as err:
        raise ValueError(f"{where}: {err}") from None


def task_from_mapping(spec: Any, followers: int, agents: Sequence[str], where: str = "formation") -> FormationTask:
    """A scenario's whole formation section (module docstring)."""
    if spec is None:
        spec = {"shape": "wedge", "spacing": 0.6}
    if not isinstance(spec, Mapping):
        raise ValueError(f"{where} must be a mapping, got {spec!r}")
    _refuse_unknown(where, spec, ("shape", "spacing", "slots", "offset", "start", "noise"))
    formation = formation_from_mapping({k: v for k, v in spec.items() if k in ("shape", "spacing", "slots")},
                                       followers, agents, where)
    start = spec.get("start") or {}
    noise = spec.get("noise") or {}
    for name, value, keys in (("start", start, ("separation", "bearing", "heading")),
                              ("noise", noise, ("separation", "bearing"))):
        if not isinstance(value, Mapping):
            raise ValueError(f"{where}.{name} must be a mapping of {list(keys)}, got {value!r}")
        _refuse_unknown(f"{where}.{name}", value, keys)
    try:
        return FormationTask(
            formation, as_number(f"{where}.offset", spec.get("offset", DEFAULT_OFFSET)),
            tuple(as_number(f"{where}.start.{k}", start.get(k, v))  # type: ignore[arg-type]
                  for k, v in zip(("separation", "bearing", "heading"), DEFAULT_START, strict=True)),
            tuple(as_number(f"{where}.noise.{k}", noise.get(k, 0.0)) for k in ("separation", "bearing")))  # type: ignore[arg-type]
    except ValueError as err:
        raise ValueError(err if str(err).startswith(where) else f"{where}: {err}") from None


@register_jitable
def wrap(angle: Any) -> Any:
    """``angle`` wrapped to (−π, π] [rad]."""
    return np.arctan2(np.sin(angle), np.cos(angle))


@register_jitable
def separation_bearing(xl: Any, yl: Any, thl: Any, xf: Any, yf: Any, thf: Any, d: Any) -> tuple[Any, Any, Any]:
    """(l [m], ψ [rad], β [rad]) of a follower at pose (xf, yf, θf) to its leader at (xl, yl, θl) (module docstring)."""
    dx = xf + d * np.cos(thf) - xl
    dy = yf + d * np.sin(thf) - yl
    return np.sqrt(dx * dx + dy * dy), wrap(np.arctan2(dy, dx) - thl), wrap(thl - thf)


@register_jitable
def slot_error(xl: Any, yl: Any, thl: Any, xf: Any, yf: Any, thf: Any, d: Any, l_d: Any,
               psi_d: Any) -> tuple[Any, Any]:
    """The slot error q_i − s_i (x, y) [m] of a follower (module docstring)."""
    sx = xl + l_d * np.cos(thl + psi_d)
    sy = yl + l_d * np.sin(thl + psi_d)
    return xf + d * np.cos(thf) - sx, yf + d * np.sin(thf) - sy


def place(leader_pose: np.ndarray, slot: Slot, offset: float, start: tuple[float, float, float]) -> np.ndarray:
    """The start pose (x, y, θ) of a follower ``start`` off ``slot`` of a leader at ``leader_pose``.

    Its reference point is at separation l_d + δl and bearing ψ_d + δψ, its heading θ_leader + δθ.
    """
    xl, yl, thl = (float(v) for v in leader_pose)
    sep, bearing, heading = start
    phi = thl + math.radians(slot.bearing + bearing)
    th = thl + math.radians(heading)
    qx, qy = xl + (slot.separation + sep) * math.cos(phi), yl + (slot.separation + sep) * math.sin(phi)
    return np.array([qx - offset * math.cos(th), qy - offset * math.sin(th), th])

