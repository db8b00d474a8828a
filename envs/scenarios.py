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
    seed: 0                   # the noise stream: an env reset without a seed uses it; an evaluation mixes it
                              # with each noise realization's index (harness.jobs.noise_seed)
    spacing: 0.3              # m between consecutive robots at the start (extension)
    omega_max: 100.0          # rad/s; a wheel beyond it ends the episode as diverged (extension)
    task: wheel_speed         # wheel_speed (the paper's: followers track the robot ahead's wheel speeds)
                              # or formation (followers keep slots in the plane, see below)

Formation task (``task: formation``): a ``formation`` section (schema in [`envs.formation`][];
default ``{shape: wedge, spacing: 0.6}``) gives each follower a separation–bearing slot to a robot
ahead of it and places it off that slot at the start; an event may carry ``formation: {shape, spacing}``
or ``{slots}``, the formation of the agents it names during its window (a formation change)::

    task: formation
    formation: {shape: wedge, spacing: 0.6}
    events:
      - {start: 25.0, end: 45.0, agents: all, formation: {shape: column, spacing: 0.6}}

Reference kinds: ``lissajous`` (amplitude, frequency, phase, center), ``circle`` (radius,
angular_rate, phase, center), ``line`` (speed, heading, start) and ``constant`` (wheel_speeds
[ωR, ωL] rad/s, an arc or a line), one dataclass each in [`envs.reference_kinds`][].  Unknown keys
anywhere are refused by name, and every value is checked where it is built (a [`Scenario`][]
or [`Event`][] made in code is validated as one read from a file).  YAML aliases, repeated keys,
nesting deeper than 64 levels and files over 16 MiB are refused ([`common.safe_yaml`][]).

Limits (each refused with one line naming the scenario): at most [`MAX_STEPS`][] control steps and
[`MAX_PHYSICS_STEPS`][] RK4 steps (``duration / physics_dt``) per episode, at most
[`MAX_FOLLOWERS`][] followers and a delay of at most [`MAX_DELAY`][] control steps.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from common.safe_yaml import load_file
from envs.formation import Formation, FormationTask, formation_from_mapping
from envs.params import PARAM_NAMES, PlantParams
from envs.reference import min_speed
from envs.reference_kinds import Lissajous, Reference, as_number, as_pair, reference_from_mapping, short_repr
from envs.tasks import get_task, task_names

DATA_DIR = Path(__file__).with_name("data")

#: Slowest reference speed accepted [m/s]: the wheel reference is singular at vd = 0.
MIN_REFERENCE_SPEED = 0.02

#: Most control steps one episode may have (about 28 h at 100 Hz): beyond it the reference check and an
#: evaluation's logs no longer fit this project's memory budget.
MAX_STEPS = 10_000_000

#: Most RK4 steps one episode may have (``duration / physics_dt``; the paper's 60 s take 60 000): a tiny
#: ``physics_dt`` would otherwise make one control step run for hours.
MAX_PHYSICS_STEPS = 100_000_000

#: Longest measurement delay [control steps] (100 s at 100 Hz): the core buffers every robot's last
#: ``measurement_delay + 1`` measurements and poses.
MAX_DELAY = 10_000

#: Most followers a chain may have: every follower adds a robot to each step, and the formation metrics
#: compare every pair of robots.
MAX_FOLLOWERS = 1000

#: The built-in tasks (what the followers do: track the robot ahead's wheel speeds, the paper's task, or keep
#: formation slots); [`envs.tasks.task_names`][envs.tasks.registry.task_names] also lists those registered later.
TASKS = task_names()

#: Agent groups an event may name instead of a list of agent names.
AGENT_GROUPS = ("all", "leader", "followers")

__all__ = ["Event", "Reference", "Scenario", "agent_names", "builtin_scenarios", "load_scenario", "paper_scenario"]


def _refuse_unknown(where: str, given: Mapping[str, Any], allowed: Sequence[str]) -> None:
    unknown = sorted(set(given) - set(allowed))
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {unknown}; allowed keys are {sorted(allowed)}")


def _mapping(where: str, value: Any) -> Mapping[str, Any]:
    """``value`` if it is a mapping (None reads as empty); ``ValueError`` naming ``where`` otherwise."""
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise ValueError(f"{where} must be a mapping, got {value!r}")
    return value


def _integer(where: str, value: Any) -> int:
    """An integer from ``value`` (an int or a whole float, not a bool or a string)."""
    if isinstance(value, int | np.integer) and not isinstance(value, bool):
        return int(value)
    if not isinstance(value, float | np.floating) or not float(value).is_integer():
        raise ValueError(f"{where} must be an integer, got {short_repr(value)}")
    return int(value)


@dataclasses.dataclass(frozen=True)
class Event:
    """A perturbation active on the window [start, end) [s] for some agents (validated on construction).

    ``params`` replace the true plant's primary parameters (absolute values, units of
    [`PlantParams`][envs.params.PlantParams]); ``disturbance`` adds wheel accelerations (right, left)
    [rad/s²].  ``agents`` is ``"all"``, ``"leader"``, ``"followers"`` or a tuple of agent names.
    ``formation`` (formation task only) replaces the slots of the followers it acts on.
    """

    start: float
    end: float
    agents: str | tuple[str, ...] = "all"
    params: tuple[tuple[str, float], ...] = ()
    disturbance: tuple[float, float] = (0.0, 0.0)
    formation: Formation | None = None

    def __post_init__(self) -> None:
        start, end = as_number("start", self.start), as_number("end", self.end)
        if not 0.0 <= start < end:
            raise ValueError(f"need 0 <= start < end, got start={start}, end={end}")
        object.__setattr__(self, "start", start)
        object.__setattr__(self, "end", end)
        agents = self.agents
        if isinstance(agents, str):
            if agents not in AGENT_GROUPS:
                raise ValueError(f"agents {agents!r}: use one of {list(AGENT_GROUPS)} or a list of agent names")
        elif isinstance(agents, Sequence) and agents and all(isinstance(a, str) for a in agents):
            object.__setattr__(self, "agents", tuple(agents))
        else:
            raise ValueError(f"agents must be one of {list(AGENT_GROUPS)} or a non-empty list of agent names, "
                             f"got {agents!r}")
        params = []
        for item in self.params:
            name, value = item
            if name not in PARAM_NAMES:
                raise ValueError(f"params: unknown plant parameter {name!r}; expected one of {list(PARAM_NAMES)}")
            value = as_number(f"params.{name}", value)
            if not value > 0:
                raise ValueError(f"params.{name} must be positive, got {value!r}")
            params.append((name, value))
        object.__setattr__(self, "params", tuple(params))
        object.__setattr__(self, "disturbance", as_pair("disturbance (right, left) [rad/s²]", self.disturbance))
        if self.formation is not None and not isinstance(self.formation, Formation):
            raise ValueError(f"formation must be a Formation or None, got {self.formation!r}")

    @classmethod
    def from_mapping(cls, spec: Any, where: str = "event", followers: int = 0,
                     agents: Sequence[str] = ()) -> Event:
        """Validate one event mapping of the schema (``followers``/``agents``: the chain, for a formation)."""
        spec = _mapping(where, spec)
        _refuse_unknown(where, spec, ["start", "end", "agents", "params", "disturbance", "formation"])
        for key in ("start", "end"):
            if key not in spec:
                raise ValueError(f"{where} needs {key!r}")
        params = _mapping(f"{where}.params", spec.get("params"))
        _refuse_unknown(f"{where}.params", params, PARAM_NAMES)
        dist = _mapping(f"{where}.disturbance", spec.get("disturbance"))
        _refuse_unknown(f"{where}.disturbance", dist, ["right", "left"])
        formation = (formation_from_mapping(spec["formation"], followers, agents, f"{where}.formation")
                     if spec.get("formation") is not None else None)
        try:
            return cls(spec["start"], spec["end"], spec.get("agents", "all"), tuple(params.items()),
                       (as_number("disturbance.right", dist.get("right", 0.0)),
                        as_number("disturbance.left", dist.get("left", 0.0))), formation)
        except ValueError as err:
            raise ValueError(f"{where}: {err}") from None

    def as_dict(self, agents: Sequence[str] = ()) -> dict[str, Any]:
        """The schema form (``agents``: the chain's names, for a formation's leaders)."""
        out: dict[str, Any] = {"start": self.start, "end": self.end,
                               "agents": self.agents if isinstance(self.agents, str) else list(self.agents)}
        if self.params:
            out["params"] = dict(self.params)
        if self.disturbance != (0.0, 0.0):
            out["disturbance"] = {"right": self.disturbance[0], "left": self.disturbance[1]}
        if self.formation is not None:
            out["formation"] = self.formation.as_dict(agents)
        return out

    def mask(self, agent_names: Sequence[str]) -> np.ndarray:
        """Boolean mask ``(len(agent_names),)`` of the agents this event acts on."""
        if self.agents == "all":
            return np.ones(len(agent_names), dtype=bool)
        if self.agents == "leader":
            return np.array([i == 0 for i in range(len(agent_names))])
        if self.agents == "followers":
            return np.array([i > 0 for i in range(len(agent_names))])
        unknown = sorted(set(self.agents) - set(agent_names))
        if unknown:
            raise ValueError(f"event names unknown agent(s) {unknown}; agents are {list(agent_names)}")
        return np.array([a in self.agents for a in agent_names])


def agent_names(followers: int) -> list[str]:
    """``["leader", "follower_1", …, "follower_N"]``."""
    return ["leader"] + [f"follower_{i}" for i in range(1, followers + 1)]


_SCENARIO_KEYS = ["name", "duration", "control_dt", "physics_dt", "torque_limit", "followers", "reference",
                  "params", "events", "sensor_noise", "measurement_delay", "seed", "spacing", "omega_max", "task",
                  "formation"]


@dataclasses.dataclass(frozen=True)
class Scenario:
    """One episode's full description, validated on construction (schema and units: module docstring)."""

    name: str = "paper"
    duration: float = 60.0
    control_dt: float = 0.01
    physics_dt: float = 0.001
    torque_limit: float = 0.05
    followers: int = 1
    reference: Reference = Lissajous()
    params: PlantParams = PlantParams()
    events: tuple[Event, ...] = ()
    sensor_noise: float = 0.0
    measurement_delay: int = 0
    seed: int = 0
    spacing: float = 0.3
    omega_max: float = 100.0
    task: str = "wheel_speed"
    formation: FormationTask | None = None
    task_options: Any = None
    """The scenario section of a registered task other than the built-ins (its
    [`envs.tasks.Task.section`][envs.tasks.base.Task.section]
    key in the schema; parsed, validated and written back by the task), None otherwise."""

    def __post_init__(self) -> None:
        where = f"scenario {self.name!r}"
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"scenario name must be a non-empty string, got {self.name!r}")
        for key in ("duration", "control_dt", "physics_dt", "torque_limit", "spacing", "omega_max"):
            if not as_number(f"{where}: {key}", getattr(self, key)) > 0:
                raise ValueError(f"{where}: {key} must be positive, got {getattr(self, key)}")
        steps = self.duration / self.control_dt
        if math.isfinite(steps) and round(steps) > MAX_STEPS:
            raise ValueError(f"{where}: duration {self.duration:g} s is {round(steps):,} control steps; at most "
                             f"{MAX_STEPS:,} are supported (checking its reference alone would allocate "
                             f"{round(steps) * 8 / 1024**3:.1f} GiB)")
        physics_steps = self.duration / self.physics_dt
        if not physics_steps <= MAX_PHYSICS_STEPS:
            raise ValueError(f"{where}: duration {self.duration:g} s at physics_dt {self.physics_dt:g} s is "
                             f"{physics_steps:.3g} RK4 steps; at most {MAX_PHYSICS_STEPS:,} are supported")
        ratio = self.control_dt / self.physics_dt
        if not math.isfinite(ratio) or abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1:
            raise ValueError(f"{where}: control_dt {self.control_dt} must be a whole multiple "
                             f"of physics_dt {self.physics_dt}")
        if not math.isfinite(steps) or abs(steps - round(steps)) > 1e-6 * steps or round(steps) < 1:
            raise ValueError(f"{where}: duration {self.duration} must be a whole number of "
                             f"control steps of {self.control_dt}")
        for key in ("followers", "measurement_delay", "seed"):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
                raise ValueError(f"{where}: {key} must be a non-negative integer, got {short_repr(value)}")
        if self.followers > MAX_FOLLOWERS:
            raise ValueError(f"{where}: followers {self.followers:,} is more than the {MAX_FOLLOWERS:,} supported")
        if self.measurement_delay >= self.num_steps:
            raise ValueError(f"{where}: measurement_delay {self.measurement_delay} steps is not shorter than the "
                             f"episode ({self.num_steps} control steps)")
        if self.measurement_delay > MAX_DELAY:
            raise ValueError(f"{where}: measurement_delay {self.measurement_delay:,} steps is more than the "
                             f"{MAX_DELAY:,} supported (the core keeps every robot's measurements that long)")
        if not as_number(f"{where}: sensor_noise", self.sensor_noise) >= 0:
            raise ValueError(f"{where}: sensor_noise must be >= 0, got {self.sensor_noise}")
        if not isinstance(self.params, PlantParams):
            raise ValueError(f"{where}: params must be PlantParams, got {type(self.params).__name__}")
        self._check_task(where)
        self._check_events(where)
        self._check_reference(where)

    def _check_task(self, where: str) -> None:
        """The task ([`envs.tasks`][]) validates its parts of the scenario and may set fields (its section)."""
        for key, value in get_task(self.task, where).check_scenario(self, where).items():
            object.__setattr__(self, key, value)

    def _check_events(self, where: str) -> None:
        if not isinstance(self.events, tuple):
            object.__setattr__(self, "events", tuple(self.events))
        names = agent_names(self.followers)
        for i, event in enumerate(self.events):
            if not isinstance(event, Event):
                raise ValueError(f"{where}: events[{i}] must be an Event, got {event!r}")
            if event.start >= self.duration:
                raise ValueError(f"{where}: events[{i}] starts at {event.start:g} s, after the episode ends "
                                 f"(duration {self.duration:g} s)")
            event.mask(names)

    def _check_reference(self, where: str) -> None:
        if not hasattr(self.reference, "curve"):
            raise ValueError(f"{where}: reference must be a reference kind of envs.reference_kinds, "
                             f"got {self.reference!r}")
        R, L = float(self.params.R), float(self.params.L)
        speed, when = min_speed(self.reference.curve(R, L), self.duration, self.control_dt)
        if not speed >= MIN_REFERENCE_SPEED:
            raise ValueError(f"{where}: the reference slows to {speed:.4g} m/s at t = {when:.3f} s; "
                             f"the wheel reference (docs/model.md §3) needs vd >= {MIN_REFERENCE_SPEED} m/s throughout")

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
    def from_dict(cls, spec: Any) -> Scenario:
        """Build from the schema; unknown keys (at any level) and wrong types raise ``ValueError`` naming them."""
        if not isinstance(spec, Mapping):
            raise ValueError(f"a scenario must be a mapping, got {type(spec).__name__}")
        sections = _task_sections()
        _refuse_unknown("scenario", spec, _SCENARIO_KEYS + sorted(sections))
        if "name" not in spec:
            raise ValueError("scenario: 'name' is required (a non-empty string naming the scenario in results)")
        kw: dict[str, Any] = {k: v for k, v in spec.items()
                              if k not in ("reference", "params", "events", "formation", *sections)}
        name = kw["name"]
        if not isinstance(name, str) or not name:
            raise ValueError(f"scenario name must be a non-empty string, got {name!r}")
        where = f"scenario {name!r}"
        for key in ("duration", "control_dt", "physics_dt", "torque_limit", "sensor_noise", "spacing", "omega_max"):
            if key in kw:
                kw[key] = as_number(f"{where}: {key}", kw[key])
        for key in ("followers", "measurement_delay", "seed"):
            if key in kw:
                kw[key] = _integer(f"{where}: {key}", kw[key])
        if not 0 <= kw.get("followers", 1) <= MAX_FOLLOWERS:  # before any list of agent names is built
            raise ValueError(f"{where}: followers must be an integer in [0, {MAX_FOLLOWERS:,}], "
                             f"got {short_repr(kw['followers'])}")
        if "reference" in spec:
            kw["reference"] = reference_from_mapping(spec["reference"], f"{where}: reference")
        params = _mapping(f"{where}: params", spec.get("params"))
        try:
            kw["params"] = PlantParams.from_mapping(params)
        except (TypeError, ValueError) as err:
            raise ValueError(f"{where}: params: {err}") from None
        events = spec.get("events") or []
        if not isinstance(events, Sequence) or isinstance(events, str):
            raise ValueError(f"{where}: events must be a list of mappings, got {events!r}")
        followers = kw.get("followers", 1)
        agents = agent_names(followers) if isinstance(followers, int) and followers >= 0 else []
        kw["events"] = tuple(Event.from_mapping(e, f"{where}: events[{i}]", followers, agents)
                             for i, e in enumerate(events))
        task = get_task(kw.get("task", "wheel_speed"), where)
        if spec.get("formation") is not None:
            if task.section != "formation":
                raise ValueError(f"{where}: a formation section needs task: formation")
            kw["formation"] = task.section_from_mapping(spec["formation"], followers, agents, f"{where}: formation")
        for key, owner in sections.items():
            if spec.get(key) is not None:
                if task.section != key:
                    raise ValueError(f"{where}: a {key} section needs task: {owner}")
                kw["task_options"] = task.section_from_mapping(spec[key], followers, agents, f"{where}: {key}")
        return cls(**kw)

    def as_dict(self) -> dict[str, Any]:
        """The schema form (round-trips through [`from_dict`][])."""
        return {
            "name": self.name, "duration": self.duration, "control_dt": self.control_dt,
            "physics_dt": self.physics_dt, "torque_limit": self.torque_limit, "followers": self.followers,
            "reference": self.reference.as_dict(), "params": self.params.as_dict(),
            "events": [e.as_dict(self.agents) for e in self.events], "sensor_noise": self.sensor_noise,
            "measurement_delay": self.measurement_delay, "seed": self.seed, "spacing": self.spacing,
            "omega_max": self.omega_max,
            # The wheel-speed task writes no task keys: its schema form (and so its hash) is the first round's.
            **get_task(self.task).section_as_dict(self),
        }

    def replace(self, **changes: Any) -> Scenario:
        """A copy with fields changed (validated again: an event past a shortened duration is refused)."""
        return dataclasses.replace(self, **changes)

    def truncate(self, duration: float, **changes: Any) -> Scenario:
        """The first ``duration`` seconds of this episode (other fields changed as [`replace`][]).

        Events not started by then are dropped; the others keep their windows, cut by the episode's end.
        """
        events = tuple(e for e in self.events if e.start < duration)
        return dataclasses.replace(self, duration=duration, events=events, **changes)


def _task_sections() -> dict[str, str]:
    """The scenario sections of the registered tasks other than ``formation`` (a field of its own): key -> task."""
    out = {}
    for name in task_names():
        section = get_task(name).section
        if section is not None and section != "formation":
            out[section] = name
    return out


def read_data_file(path: Path) -> Any:
    """The document in a ``.json``, ``.yaml`` or ``.yml`` file; ``ValueError`` naming the file if it is not valid.

    Files larger than [`MAX_FILE_BYTES`][common.safe_yaml.MAX_FILE_BYTES] (16 MiB), nested deeper than
    [`MAX_DEPTH`][common.safe_yaml.MAX_DEPTH] or repeating a key are refused before a scenario is built
    ([`common.safe_yaml`][]).
    """
    return load_file(path)


def load_scenario(source: str | Path) -> Scenario:
    """A built-in scenario by name (see [`builtin_scenarios`][]) or a ``.yaml``/``.yml``/``.json`` file."""
    path = Path(source)
    if path.suffix.lower() not in (".yaml", ".yml", ".json"):
        builtin = DATA_DIR / f"{source}.yaml"
        if not builtin.is_file():
            raise ValueError(f"unknown scenario {str(source)!r}: not a built-in ({', '.join(builtin_scenarios())}) "
                             f"and not a .yaml/.yml/.json file")
        path = builtin
    if not path.is_file():
        raise ValueError(f"scenario file {str(path)!r} does not exist")
    try:
        return Scenario.from_dict(read_data_file(path))
    except ValueError as err:
        message = str(err)
        raise ValueError(message if message.startswith(str(path)) else f"{path}: {message}") from None


def builtin_scenarios() -> list[str]:
    """Names of the scenarios shipped in ``envs/data``."""
    return sorted(p.stem for p in DATA_DIR.glob("*.yaml"))


def paper_scenario() -> Scenario:
    """The paper's scenario, docs/model.md §5 (from ``envs/data/paper.yaml``)."""
    return load_scenario("paper")
