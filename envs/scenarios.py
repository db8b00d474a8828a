"""Scenarios as data: one frozen description of an episode, loadable from YAML or JSON.

A scenario fixes everything an episode needs except the policy: duration, sampling, torque
limit, chain length, reference curve, the true plant, the schedule of perturbation events,
sensor noise and delay.  The schema (every key optional but ``name``; see ``data/paper.yaml``)::

    name: paper
    duration: 60.0            # s
    control_dt: 0.01          # s; actions are held (zero-order hold) for one control step
    physics_dt: 0.001         # s; RK4 sub-steps inside a control step
    torque_limit: 0.05        # N·m per wheel; actions in [-1, 1] scale to it
    followers: 1              # leader + this many followers in a chain
    reference: {kind: lissajous, amplitude: [1.0, 0.5], frequency: [0.20944, 0.41888], phase: [0, 0]}
    params: {}                # true plant M, d, R, L, J; missing keys take Table 1 nominal
    events:                   # [start, end) windows [s]; params are absolute values
      - {start: 10.0, end: 20.0, agents: all, params: {M: 4.4}}
      - {start: 30.0, end: 40.0, agents: all, disturbance: {right: 7.5, left: 0.0}}  # rad/s²
    sensor_noise: 0.0         # std of additive wheel-speed measurement noise [rad/s]
    measurement_delay: 0      # control steps between measuring and observing
    seed: 0                   # seed used when an env is reset without one
    spacing: 0.3              # m between consecutive robots at the start (extension)
    omega_max: 100.0          # rad/s; a wheel beyond it ends the episode as diverged (extension)

Reference kinds: ``lissajous`` (amplitude, frequency, phase, center), ``circle`` (radius,
angular_rate, phase, center), ``line`` (speed, heading, start) and ``constant`` (wheel_speeds
[ωR, ωL] rad/s, an arc or a line).  Unknown keys anywhere are refused by name.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from envs.params import PARAM_NAMES, PlantParams
from envs.reference import CURVE_SIZE, min_speed

DATA_DIR = Path(__file__).with_name("data")

#: Slowest reference speed accepted [m/s]: the wheel reference is singular at vd = 0.
MIN_REFERENCE_SPEED = 0.02

_REFERENCE_KEYS: dict[str, dict[str, Any]] = {
    "lissajous": {"amplitude": None, "frequency": None, "phase": (0.0, 0.0), "center": (0.0, 0.0)},
    "circle": {"radius": None, "angular_rate": None, "phase": 0.0, "center": (0.0, 0.0)},
    "line": {"speed": None, "heading": 0.0, "start": (0.0, 0.0)},
    "constant": {"wheel_speeds": None},
}


def _refuse_unknown(where: str, given: Mapping[str, Any], allowed: Sequence[str]) -> None:
    unknown = sorted(set(given) - set(allowed))
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {unknown}; allowed keys are {sorted(allowed)}")


def _pair(where: str, value: Any) -> tuple[float, float]:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (2,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{where} must be two finite numbers (x, y), got {value!r}")
    return float(arr[0]), float(arr[1])


def _number(where: str, value: Any) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{where} must be a number, got {value!r}") from None
    if not math.isfinite(out):
        raise ValueError(f"{where} must be finite, got {value!r}")
    return out


@dataclasses.dataclass(frozen=True)
class Reference:
    """A reference curve of one kind with its values (units in the module docstring)."""

    kind: str = "lissajous"
    values: tuple[tuple[str, Any], ...] = (
        ("amplitude", (1.0, 0.5)),
        ("frequency", (0.20944, 0.41888)),
        ("phase", (0.0, 0.0)),
        ("center", (0.0, 0.0)),
    )

    @classmethod
    def from_mapping(cls, spec: Mapping[str, Any]) -> Reference:
        """Validate ``{kind: ..., ...}``; missing optional values take their defaults."""
        spec = dict(spec)
        kind = spec.pop("kind", "lissajous")
        if kind not in _REFERENCE_KEYS:
            raise ValueError(f"reference.kind {kind!r} is unknown; choose one of {sorted(_REFERENCE_KEYS)}")
        allowed = _REFERENCE_KEYS[kind]
        _refuse_unknown(f"reference ({kind})", spec, list(allowed))
        values: dict[str, Any] = {}
        for key, default in allowed.items():
            if key not in spec and default is None:
                raise ValueError(f"reference ({kind}) needs {key!r}")
            raw = spec.get(key, default)
            where = f"reference.{key}"
            is_pair = isinstance(default, tuple) or key in ("amplitude", "frequency", "wheel_speeds")
            values[key] = _pair(where, raw) if is_pair else _number(where, raw)
        return cls(kind=kind, values=tuple(values.items()))

    def as_dict(self) -> dict[str, Any]:
        """The schema form, lists for pairs."""
        return {"kind": self.kind, **{k: list(v) if isinstance(v, tuple) else v for k, v in self.values}}

    def curve(self, R: float, L: float) -> np.ndarray:
        """The packed curve ``(CURVE_SIZE,)`` of :mod:`envs.reference`; R, L [m] convert wheel speeds."""
        v = dict(self.values)
        c = np.zeros(CURVE_SIZE)
        if self.kind == "lissajous":
            c[0:2], c[4:6], c[6:8], c[8:10] = v["center"], v["amplitude"], v["frequency"], v["phase"]
        elif self.kind == "circle":
            r, w = v["radius"], v["angular_rate"]
            c[0:2], c[4:6], c[6:8] = v["center"], (r, r), (w, w)
            c[8:10] = (v["phase"] + math.pi / 2, v["phase"])
        elif self.kind == "line":
            c[0:2] = v["start"]
            c[2:4] = (v["speed"] * math.cos(v["heading"]), v["speed"] * math.sin(v["heading"]))
        else:  # constant wheel speeds: an arc of radius v / θ̇ (or a line when θ̇ = 0)
            wR, wL = v["wheel_speeds"]
            speed, turn = R * (wR + wL) / 2.0, R * (wR - wL) / (2.0 * L)
            if abs(turn) < 1e-12:
                c[2] = speed
            else:
                r = speed / abs(turn)
                c[4:6], c[6:8], c[8:10] = (r, r), (turn, turn), (math.pi / 2, 0.0)
        return c


@dataclasses.dataclass(frozen=True)
class Event:
    """A perturbation active on the window [start, end) [s] for some agents.

    ``params`` replace the true plant's primary parameters (absolute values, units of
    :class:`~envs.params.PlantParams`); ``disturbance`` adds wheel accelerations (right, left)
    [rad/s²].  ``agents`` is ``"all"``, ``"leader"``, ``"followers"`` or a tuple of agent names.
    """

    start: float
    end: float
    agents: str | tuple[str, ...] = "all"
    params: tuple[tuple[str, float], ...] = ()
    disturbance: tuple[float, float] = (0.0, 0.0)

    @classmethod
    def from_mapping(cls, spec: Mapping[str, Any], where: str = "event") -> Event:
        """Validate one event mapping of the schema."""
        _refuse_unknown(where, spec, ["start", "end", "agents", "params", "disturbance"])
        for key in ("start", "end"):
            if key not in spec:
                raise ValueError(f"{where} needs {key!r}")
        start, end = _number(f"{where}.start", spec["start"]), _number(f"{where}.end", spec["end"])
        if not 0.0 <= start < end:
            raise ValueError(f"{where}: need 0 <= start < end, got start={start}, end={end}")
        agents = spec.get("agents", "all")
        if not isinstance(agents, str):
            agents = tuple(str(a) for a in agents)
        params = dict(spec.get("params") or {})
        _refuse_unknown(f"{where}.params", params, PARAM_NAMES)
        for key, val in params.items():
            if _number(f"{where}.params.{key}", val) <= 0:
                raise ValueError(f"{where}.params.{key} must be positive, got {val!r}")
        dist = dict(spec.get("disturbance") or {})
        _refuse_unknown(f"{where}.disturbance", dist, ["right", "left"])
        disturbance = (_number(f"{where}.disturbance.right", dist.get("right", 0.0)),
                       _number(f"{where}.disturbance.left", dist.get("left", 0.0)))
        return cls(start, end, agents, tuple((k, float(v)) for k, v in params.items()), disturbance)

    def as_dict(self) -> dict[str, Any]:
        """The schema form."""
        out: dict[str, Any] = {"start": self.start, "end": self.end,
                               "agents": self.agents if isinstance(self.agents, str) else list(self.agents)}
        if self.params:
            out["params"] = dict(self.params)
        if self.disturbance != (0.0, 0.0):
            out["disturbance"] = {"right": self.disturbance[0], "left": self.disturbance[1]}
        return out

    def mask(self, agent_names: Sequence[str]) -> np.ndarray:
        """Boolean mask ``(len(agent_names),)`` of the agents this event acts on."""
        if self.agents == "all":
            return np.ones(len(agent_names), dtype=bool)
        if self.agents == "leader":
            return np.array([i == 0 for i in range(len(agent_names))])
        if self.agents == "followers":
            return np.array([i > 0 for i in range(len(agent_names))])
        if isinstance(self.agents, str):
            raise ValueError(f"event agents {self.agents!r}: use all, leader, followers or a list of names")
        unknown = sorted(set(self.agents) - set(agent_names))
        if unknown:
            raise ValueError(f"event names unknown agent(s) {unknown}; agents are {list(agent_names)}")
        return np.array([a in self.agents for a in agent_names])


def agent_names(followers: int) -> list[str]:
    """``["leader", "follower_1", …, "follower_N"]``."""
    return ["leader"] + [f"follower_{i}" for i in range(1, followers + 1)]


_SCENARIO_KEYS = ["name", "duration", "control_dt", "physics_dt", "torque_limit", "followers", "reference",
                  "params", "events", "sensor_noise", "measurement_delay", "seed", "spacing", "omega_max"]


@dataclasses.dataclass(frozen=True)
class Scenario:
    """One episode's full description; see the module docstring for the schema and units."""

    name: str = "paper"
    duration: float = 60.0
    control_dt: float = 0.01
    physics_dt: float = 0.001
    torque_limit: float = 0.05
    followers: int = 1
    reference: Reference = Reference()
    params: PlantParams = PlantParams()
    events: tuple[Event, ...] = ()
    sensor_noise: float = 0.0
    measurement_delay: int = 0
    seed: int = 0
    spacing: float = 0.3
    omega_max: float = 100.0

    def __post_init__(self) -> None:
        for key in ("duration", "control_dt", "physics_dt", "torque_limit", "spacing", "omega_max"):
            if not _number(f"scenario {self.name!r}: {key}", getattr(self, key)) > 0:
                raise ValueError(f"scenario {self.name!r}: {key} must be positive, got {getattr(self, key)}")
        ratio = self.control_dt / self.physics_dt
        if abs(ratio - round(ratio)) > 1e-9 * ratio:
            raise ValueError(f"scenario {self.name!r}: control_dt {self.control_dt} must be a whole multiple "
                             f"of physics_dt {self.physics_dt}")
        steps = self.duration / self.control_dt
        if abs(steps - round(steps)) > 1e-6 * steps:
            raise ValueError(f"scenario {self.name!r}: duration {self.duration} must be a whole number of "
                             f"control steps of {self.control_dt}")
        if not isinstance(self.followers, int) or self.followers < 0:
            raise ValueError(f"scenario {self.name!r}: followers must be a non-negative integer, "
                             f"got {self.followers!r}")
        if not isinstance(self.measurement_delay, int) or self.measurement_delay < 0:
            raise ValueError(f"scenario {self.name!r}: measurement_delay must be a non-negative integer "
                             f"(control steps), got {self.measurement_delay!r}")
        if not self.sensor_noise >= 0:
            raise ValueError(f"scenario {self.name!r}: sensor_noise must be >= 0, got {self.sensor_noise}")
        names = agent_names(self.followers)
        for event in self.events:
            event.mask(names)
        R, L = float(self.params.R), float(self.params.L)
        speed, when = min_speed(self.reference.curve(R, L), self.duration, self.control_dt)
        if not speed >= MIN_REFERENCE_SPEED:
            raise ValueError(f"scenario {self.name!r}: the reference slows to {speed:.4g} m/s at t = {when:.3f} s; "
                             f"the wheel reference (MODEL.md §3) needs vd >= {MIN_REFERENCE_SPEED} m/s throughout")

    @property
    def substeps(self) -> int:
        """RK4 sub-steps per control step."""
        return int(round(self.control_dt / self.physics_dt))

    @property
    def num_steps(self) -> int:
        """Control steps in the episode."""
        return int(round(self.duration / self.control_dt))

    @property
    def agents(self) -> list[str]:
        """Agent names of the chain."""
        return agent_names(self.followers)

    @classmethod
    def from_dict(cls, spec: Mapping[str, Any]) -> Scenario:
        """Build from the schema; unknown keys (at any level) raise ``ValueError`` naming them."""
        if not isinstance(spec, Mapping):
            raise ValueError(f"a scenario must be a mapping, got {type(spec).__name__}")
        _refuse_unknown("scenario", spec, _SCENARIO_KEYS)
        kw: dict[str, Any] = {k: v for k, v in spec.items() if k not in ("reference", "params", "events")}
        name = str(kw.get("name", "unnamed"))
        kw["name"] = name
        for key in ("duration", "control_dt", "physics_dt", "torque_limit", "sensor_noise", "spacing", "omega_max"):
            if key in kw:
                kw[key] = _number(f"scenario {name!r}: {key}", kw[key])
        for key in ("followers", "measurement_delay", "seed"):
            if key in kw:
                value = kw[key]
                if isinstance(value, bool) or not float(value).is_integer():
                    raise ValueError(f"scenario {name!r}: {key} must be an integer, got {value!r}")
                kw[key] = int(value)
        if "reference" in spec:
            kw["reference"] = Reference.from_mapping(spec["reference"] or {})
        try:
            kw["params"] = PlantParams.from_mapping(spec.get("params") or {})
        except ValueError as err:
            raise ValueError(f"scenario {name!r}: params: {err}") from None
        events = spec.get("events") or []
        if not isinstance(events, Sequence):
            raise ValueError(f"scenario {name!r}: events must be a list")
        kw["events"] = tuple(Event.from_mapping(e, f"scenario {name!r}: events[{i}]") for i, e in enumerate(events))
        return cls(**kw)

    def as_dict(self) -> dict[str, Any]:
        """The schema form (round-trips through :meth:`from_dict`)."""
        return {
            "name": self.name, "duration": self.duration, "control_dt": self.control_dt,
            "physics_dt": self.physics_dt, "torque_limit": self.torque_limit, "followers": self.followers,
            "reference": self.reference.as_dict(), "params": self.params.as_dict(),
            "events": [e.as_dict() for e in self.events], "sensor_noise": self.sensor_noise,
            "measurement_delay": self.measurement_delay, "seed": self.seed, "spacing": self.spacing,
            "omega_max": self.omega_max,
        }

    def replace(self, **changes: Any) -> Scenario:
        """A copy with fields changed (validated again)."""
        return dataclasses.replace(self, **changes)


def load_scenario(source: str | Path) -> Scenario:
    """A built-in scenario by name (see :func:`builtin_scenarios`) or a ``.yaml``/``.yml``/``.json`` file."""
    path = Path(source)
    if path.suffix.lower() not in (".yaml", ".yml", ".json"):
        builtin = DATA_DIR / f"{source}.yaml"
        if not builtin.is_file():
            raise ValueError(f"unknown scenario {str(source)!r}: not a built-in ({', '.join(builtin_scenarios())}) "
                             f"and not a .yaml/.yml/.json file")
        path = builtin
    if not path.is_file():
        raise ValueError(f"scenario file {str(path)!r} does not exist")
    text = path.read_text()
    if path.suffix.lower() == ".json":
        spec = json.loads(text)
    else:
        import yaml

        spec = yaml.safe_load(text)
    try:
        return Scenario.from_dict(spec)
    except ValueError as err:
        raise ValueError(f"{path}: {err}") from None


def builtin_scenarios() -> list[str]:
    """Names of the scenarios shipped in ``envs/data``."""
    return sorted(p.stem for p in DATA_DIR.glob("*.yaml"))


def paper_scenario() -> Scenario:
    """The paper's scenario, MODEL.md §5 (from ``envs/data/paper.yaml``)."""
    return load_scenario("paper")
