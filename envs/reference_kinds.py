"""The reference curves a scenario may name: one frozen dataclass per kind, validated on construction.

=============  =====================================================================  ==========
kind           fields                                                                  units
=============  =====================================================================  ==========
``lissajous``  amplitude (x, y), frequency (x, y), phase (x, y), center (x, y)         m, rad/s, rad, m
``circle``     radius, angular_rate (sign: direction), phase, center (x, y)            m, rad/s, rad, m
``line``       speed, heading, start (x, y)                                            m/s, rad, m
``constant``   wheel_speeds (ωR, ωL): an arc of radius v/θ̇, or a line when ωR = ωL      rad/s
=============  =====================================================================  ==========

Each packs into the one curve form of [`envs.reference`][] (``curve(R, L)``), so a batch of
episodes with different kinds is evaluated without branching.  [`reference_from_mapping`][]
builds one from the schema and refuses unknown keys by name.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np

from envs.reference import CURVE_SIZE


def as_pair(where: str, value: Any) -> tuple[float, float]:
    """Two finite floats from ``value``; ``ValueError`` naming ``where`` otherwise."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        arr = np.zeros(0)
    if arr.shape != (2,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{where} must be two finite numbers, got {value!r}")
    return float(arr[0]), float(arr[1])


def as_number(where: str, value: Any) -> float:
    """A finite float from ``value`` (not a bool); ``ValueError`` naming ``where`` otherwise."""
    if isinstance(value, bool):
        raise ValueError(f"{where} must be a number, got {value!r}")
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{where} must be a number, got {short_repr(value)}") from None
    except OverflowError:  # an integer of more than 308 digits
        raise ValueError(f"{where} must be finite, got {short_repr(value)}") from None
    if not math.isfinite(out):
        raise ValueError(f"{where} must be finite, got {short_repr(value)}")
    return out


def short_repr(value: Any) -> str:
    """``repr(value)`` cut to 60 characters; a huge integer is named by its number of digits, not printed."""
    if isinstance(value, int) and value.bit_length() > 200:
        try:
            return f"a {len(str(abs(value)))}-digit integer"
        except ValueError:  # more digits than Python converts to text
            return f"an integer of about {int(value.bit_length() * math.log10(2)):,} digits"
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


class _Kind:
    """Shared checks and schema form of the reference kinds."""

    kind: ClassVar[str] = ""
    pairs: ClassVar[tuple[str, ...]] = ()
    required: ClassVar[tuple[str, ...]] = ()

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            where = f"reference ({self.kind}).{f.name}"
            value = getattr(self, f.name)
            object.__setattr__(self, f.name, as_pair(where, value) if f.name in self.pairs else as_number(where, value))
        self._check()

    def _check(self) -> None:
        """Kind-specific ranges."""

    def as_dict(self) -> dict[str, Any]:
        """The schema form, lists for pairs."""
        values = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}  # type: ignore[arg-type]
        return {"kind": self.kind, **{k: list(v) if isinstance(v, tuple) else v for k, v in values.items()}}


@dataclasses.dataclass(frozen=True)
class Lissajous(_Kind):
    """x = cx + Ax sin(fx t + φx), y = cy + Ay sin(fy t + φy) [m]; the paper's curve (docs/model.md §3)."""

    kind: ClassVar[str] = "lissajous"
    pairs: ClassVar[tuple[str, ...]] = ("amplitude", "frequency", "phase", "center")
    required: ClassVar[tuple[str, ...]] = ("amplitude", "frequency")
    amplitude: tuple[float, float] = (1.0, 0.5)
    """(Ax, Ay) [m]."""
    frequency: tuple[float, float] = (0.20944, 0.41888)
    """(fx, fy) [rad/s]: periods of 30 s and 15 s by default."""
    phase: tuple[float, float] = (0.0, 0.0)
    """(φx, φy) [rad]."""
    center: tuple[float, float] = (0.0, 0.0)
    """(cx, cy) [m]."""

    def curve(self, R: float, L: float) -> np.ndarray:
        """The packed curve ``(CURVE_SIZE,)`` of [`envs.reference`][]."""
        c = np.zeros(CURVE_SIZE)
        c[0:2], c[4:6], c[6:8], c[8:10] = self.center, self.amplitude, self.frequency, self.phase
        return c


@dataclasses.dataclass(frozen=True)
class Circle(_Kind):
    """A circle of ``radius`` [m] about ``center`` at ``angular_rate`` [rad/s] (negative: clockwise)."""

    kind: ClassVar[str] = "circle"
    pairs: ClassVar[tuple[str, ...]] = ("center",)
    required: ClassVar[tuple[str, ...]] = ("radius", "angular_rate")
    radius: float = 1.0
    """[m], > 0."""
    angular_rate: float = 0.2
    """[rad/s], non-zero."""
    phase: float = 0.0
    """Angle of the start point [rad]."""
    center: tuple[float, float] = (0.0, 0.0)
    """[m]."""

    def _check(self) -> None:
        if not self.radius > 0:
            raise ValueError(f"reference (circle).radius must be > 0 m, got {self.radius}")
        if self.angular_rate == 0:
            raise ValueError("reference (circle).angular_rate must be non-zero [rad/s]")

    def curve(self, R: float, L: float) -> np.ndarray:
        """The packed curve ``(CURVE_SIZE,)`` of [`envs.reference`][]."""
        c = np.zeros(CURVE_SIZE)
        r, w = self.radius, self.angular_rate
        c[0:2], c[4:6], c[6:8] = self.center, (r, r), (w, w)
        c[8:10] = (self.phase + math.pi / 2, self.phase)
        return c


@dataclasses.dataclass(frozen=True)
class Line(_Kind):
    """A straight line from ``start`` [m] at ``speed`` [m/s] along ``heading`` [rad]."""

    kind: ClassVar[str] = "line"
    pairs: ClassVar[tuple[str, ...]] = ("start",)
    required: ClassVar[tuple[str, ...]] = ("speed",)
    speed: float = 0.2
    """[m/s], > 0."""
    heading: float = 0.0
    """[rad]."""
    start: tuple[float, float] = (0.0, 0.0)
    """[m]."""

    def _check(self) -> None:
        if not self.speed > 0:
            raise ValueError(f"reference (line).speed must be > 0 m/s, got {self.speed}")

    def curve(self, R: float, L: float) -> np.ndarray:
        """The packed curve ``(CURVE_SIZE,)`` of [`envs.reference`][]."""
        c = np.zeros(CURVE_SIZE)
        c[0:2] = self.start
        c[2:4] = (self.speed * math.cos(self.heading), self.speed * math.sin(self.heading))
        return c


@dataclasses.dataclass(frozen=True)
class ConstantWheels(_Kind):
    """Constant wheel speeds (ωR, ωL) [rad/s]: an arc of radius v/θ̇, or a line when they are equal."""

    kind: ClassVar[str] = "constant"
    pairs: ClassVar[tuple[str, ...]] = ("wheel_speeds",)
    required: ClassVar[tuple[str, ...]] = ("wheel_speeds",)
    wheel_speeds: tuple[float, float] = (5.0, 5.0)
    """(ωR, ωL) [rad/s]."""

    def curve(self, R: float, L: float) -> np.ndarray:
        """The packed curve ``(CURVE_SIZE,)``; R, L [m] convert the wheel speeds to v and θ̇."""
        c = np.zeros(CURVE_SIZE)
        wR, wL = self.wheel_speeds
        speed, turn = R * (wR + wL) / 2.0, R * (wR - wL) / (2.0 * L)
        if abs(turn) < 1e-12:
            c[2] = speed
        else:
            r = speed / abs(turn)
            c[4:6], c[6:8], c[8:10] = (r, r), (turn, turn), (math.pi / 2, 0.0)
        return c


#: Any reference kind.
Reference = Lissajous | Circle | Line | ConstantWheels
KINDS: dict[str, type[Lissajous | Circle | Line | ConstantWheels]] = {
    cls.kind: cls for cls in (Lissajous, Circle, Line, ConstantWheels)}


def reference_from_mapping(spec: Any, where: str = "reference") -> Reference:
    """Validate ``{kind: ..., ...}`` of the schema; missing optional values take their defaults."""
    if not isinstance(spec, Mapping):
        raise ValueError(f"{where} must be a mapping with a 'kind' (one of {sorted(KINDS)}), got {spec!r}")
    spec = dict(spec)
    kind = spec.pop("kind", "lissajous")
    if kind not in KINDS:
        raise ValueError(f"{where}.kind {kind!r} is unknown; choose one of {sorted(KINDS)}")
    cls = KINDS[kind]
    allowed = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(spec) - set(allowed))
    if unknown:
        raise ValueError(f"{where} ({kind}): unknown key(s) {unknown}; allowed keys are {sorted(allowed)}")
    missing = [k for k in cls.required if k not in spec]
    if missing:
        raise ValueError(f"{where} ({kind}) needs {missing[0]!r}")
    return cls(**spec)
