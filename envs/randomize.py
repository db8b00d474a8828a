"""Seeded generator of randomized scenarios, for domain randomization and held-out evaluation.

``sample_scenario(seed)`` is a pure function of its seed (and the spec): the scenario's own
``seed`` field records it, so a scenario is reproduced from its name alone.  Seeds in
[`HELDOUT_SEEDS`][] are reserved for held-out evaluation; [`RandomScenarios`][], the
sampler used for training, never draws them.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from envs.formation import SHAPES, Formation, FormationTask
from envs.params import PlantParams
from envs.reference import wheel_reference
from envs.reference_kinds import Reference, reference_from_mapping
from envs.scenarios import Event, Scenario, paper_scenario

#: Seeds reserved for the held-out suite; training samplers draw from [0, HELDOUT_SEEDS.start).
HELDOUT_SEEDS = range(1_000_000, 1_010_000)

#: Seeds for validation during training (model selection): neither training nor heldout use them.
VALIDATION_SEEDS = range(1_010_000, 1_011_000)

#: Slowest reference speed a randomized scenario may have [m/s] (well above the schema's floor).
MIN_SPEED = 0.05


@dataclasses.dataclass(frozen=True)
class RandomScenarioSpec:
    """Ranges of the randomized scenarios (uniform draws unless stated)."""

    base: Scenario = dataclasses.field(default_factory=lambda: paper_scenario().replace(events=()))
    """Template: sampling, duration, torque limit, chain length."""
    base_scale: tuple[float, float] = (0.8, 1.25)
    """Factor on the true M, d, J outside events (the plant is never exactly nominal)."""
    mass_scale: tuple[float, float] = (0.5, 3.0)
    """Factor on M during a parameter event."""
    d_scale: tuple[float, float] = (0.5, 2.0)
    """Factor on d during a parameter event."""
    J_scale: tuple[float, float] = (0.5, 5.0)
    """Factor on J during a parameter event."""
    param_events: tuple[int, int] = (0, 2)
    """Number of parameter events, inclusive range."""
    disturbance_events: tuple[int, int] = (0, 2)
    """Number of disturbance events, inclusive range."""
    disturbance: tuple[float, float] = (0.0, 15.0)
    """Amplitude [rad/s²]; the wheel (right, left or both) and the sign are drawn too."""
    window: tuple[float, float] = (2.0, 15.0)
    """Event duration [s]."""
    sensor_noise: tuple[float, float] = (0.0, 0.05)
    """Wheel-speed noise std [rad/s]."""
    max_wheel_speed: float = 15.0
    """References whose wheel speeds exceed this [rad/s] are redrawn."""
    measurement_delay: tuple[int, int] = (0, 0)
    """Measurement delay [control steps], inclusive range."""
    formation: bool = False
    """Draw formation-task scenarios (the shape, spacing, sensor noise and a formation change below)."""
    spacing: tuple[float, float] = (0.4, 0.8)
    """Formation separation [m]."""
    formation_change: float = 0.5
    """Probability of one formation change (another shape on a window of ``window``)."""
    relative_noise: tuple[float, float] = (0.0, 0.01)
    """Std of the measured separation [m]; the bearing's is this × 100 in degrees (0–1°)."""


def _reference(rng: np.random.Generator) -> Reference:
    kind = rng.choice(["lissajous", "lissajous", "circle"])
    if kind == "circle":
        radius = rng.uniform(0.4, 1.5)
        speed = rng.uniform(0.1, 0.3)
        return reference_from_mapping({"kind": "circle", "radius": radius,
                                       "angular_rate": float(rng.choice([-1, 1])) * speed / radius,
                                       "phase": rng.uniform(0, 2 * math.pi)})
    period = rng.uniform(20.0, 45.0)
    ratio = rng.choice([1.0, 2.0, 1.5, 3.0])
    fx = 2 * math.pi / period
    return reference_from_mapping({
        "kind": "lissajous", "amplitude": [rng.uniform(0.5, 1.5), rng.uniform(0.25, 1.0)],
        "frequency": [fx, fx * ratio], "phase": [0.0, rng.uniform(-0.5, 0.5)]})


def _acceptable(ref: Reference, base: Scenario, max_speed: float) -> bool:
    R, L = float(base.params.R), float(base.params.L)
    t = np.arange(0.0, base.duration + base.control_dt / 2, base.control_dt)
    with np.errstate(all="ignore"):
        wR, wL, _, _ = wheel_reference(t, ref.curve(R, L), R, L)
    return bool(np.all(np.isfinite(wR)) and np.all(np.isfinite(wL)) and np.max(np.abs(wR)) <= max_speed
                and np.max(np.abs(wL)) <= max_speed and np.min(R * (wR + wL) / 2) >= MIN_SPEED)


def sample_scenario(seed: int, spec: RandomScenarioSpec | None = None) -> Scenario:
    """The randomized scenario of ``seed`` (deterministic); named ``random-<seed>``.

    ``ValueError`` unless ``seed`` is a non-negative integer.
    """
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"sample_scenario: seed must be a non-negative integer, got {seed!r:.60}")
    spec = spec if spec is not None else RandomScenarioSpec()
    rng = np.random.default_rng(seed)
    base = spec.base
    for _ in range(100):
        ref = _reference(rng)
        if _acceptable(ref, base, spec.max_wheel_speed):
            break
    else:  # pragma: no cover - the ranges above make this practically impossible
        raise RuntimeError(f"no acceptable reference found for seed {seed}")
    nominal = base.params
    s = [rng.uniform(*spec.base_scale) for _ in range(3)]
    params = PlantParams(M=nominal.M * s[0], d=nominal.d * s[1], R=nominal.R, L=nominal.L, J=nominal.J * s[2])
    events: list[Event] = []
    agents = base.agents

    def window() -> tuple[float, float]:
        length = rng.uniform(*spec.window)
        start = rng.uniform(1.0, max(1.0, base.duration - length))
        return round(start, 2), round(min(base.duration, start + length), 2)

    def who() -> str | tuple[str, ...]:
        return "all" if rng.uniform() < 0.6 or len(agents) == 1 else (str(rng.choice(agents)),)

    for _ in range(int(rng.integers(spec.param_events[0], spec.param_events[1] + 1))):
        start, end = window()
        which = rng.choice(["M", "d", "J"])
        scale = {"M": spec.mass_scale, "d": spec.d_scale, "J": spec.J_scale}[str(which)]
        value = float(getattr(params, str(which))) * rng.uniform(*scale)
        events.append(Event(start, end, who(), ((str(which), value),)))
    for _ in range(int(rng.integers(spec.disturbance_events[0], spec.disturbance_events[1] + 1))):
        start, end = window()
        amp = rng.uniform(*spec.disturbance) * float(rng.choice([-1.0, 1.0]))
        wheel = rng.choice(["right", "left", "both"])
        dist = (amp if wheel != "left" else 0.0, amp if wheel != "right" else 0.0)
        events.append(Event(start, end, who(), (), dist))
    noise = float(rng.uniform(*spec.sensor_noise))
    delay = int(rng.integers(spec.measurement_delay[0], spec.measurement_delay[1] + 1))
    formation: dict[str, Any] = {}
    if spec.formation:
        formation, change = _formation(rng, spec, base)
        events += change
    events.sort(key=lambda e: e.start)
    return base.replace(name=f"random-{seed}", reference=ref, params=params, events=tuple(events),
                        sensor_noise=noise, measurement_delay=delay, seed=int(seed), **formation)


def _formation(rng: np.random.Generator, spec: RandomScenarioSpec,
               base: Scenario) -> tuple[dict[str, Any], list[Event]]:
    """The formation-task fields of a randomized scenario and its formation change (if any)."""
    shape = str(rng.choice(SHAPES))
    spacing = round(float(rng.uniform(*spec.spacing)), 3)
    std = float(rng.uniform(*spec.relative_noise))
    task = FormationTask(Formation.shape(shape, spacing, base.followers), noise=(std, 100.0 * std))
    events = []
    if rng.uniform() < spec.formation_change:
        other = str(rng.choice([s for s in SHAPES if s != shape]))
        length = rng.uniform(*spec.window)
        start = round(float(rng.uniform(5.0, max(5.0, base.duration - length))), 2)
        events.append(Event(start, round(min(base.duration, start + length), 2), "all",
                            formation=Formation.shape(other, spacing, base.followers)))
    return {"task": "formation", "formation": task}, events


#: The family of several-perturbations-at-once scenarios: the heldout suite draws it from
#: HELDOUT_SEEDS, training (domain randomization) and validation from their own seeds.
PERTURBATION_FAMILY = RandomScenarioSpec(param_events=(1, 2), disturbance_events=(1, 2), sensor_noise=(0.0, 0.05),
                                         measurement_delay=(0, 2))


#: The formation task's family: two followers, the perturbations of PERTURBATION_FAMILY, a random shape,
#: spacing, relative-measurement noise and (half the time) a formation change.
FORMATION_FAMILY = RandomScenarioSpec(base=paper_scenario().replace(events=(), followers=2), param_events=(0, 2),
                                      disturbance_events=(0, 2), sensor_noise=(0.0, 0.05), measurement_delay=(0, 2),
                                      formation=True)


class RandomScenarios:
    """A scenario sampler for [`LeaderFollowerCore`][envs.core.LeaderFollowerCore]: each reset draws a training seed.

    Seeds come from the episode's RNG in [0, HELDOUT_SEEDS.start), so training never sees a
    held-out scenario.
    """

    def __init__(self, spec: RandomScenarioSpec | None = None) -> None:
        self.spec = spec if spec is not None else RandomScenarioSpec()

    def __call__(self, rng: np.random.Generator) -> Scenario:
        """Draw one scenario."""
        return sample_scenario(int(rng.integers(0, HELDOUT_SEEDS.start)), self.spec)
