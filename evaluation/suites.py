"""Named, versioned suites of scenarios (a suite's version changes whenever its scenarios do).

``paper``       v1  the paper's scenario (docs/model.md §5).
``robustness``  v2  one perturbation dimension at a time, each swept over a grid, from the
                    paper's reference and plant with no other perturbation (``nominal``): a curve
                    per dimension for every policy.  Parameter changes act for the whole episode;
                    disturbances on the paper's window [30, 40) s.  v2 added the input-gain
                    mismatch (M and J ÷ r: A × r, b unchanged), reference speed and chain
                    length axes.
``heldout``     v1  100 randomized scenarios from seeds training never draws
                    ([`envs.randomize.HELDOUT_SEEDS`][]), each with one or two parameter events
                    and one or two disturbance events at once, noise, delay up to 2 steps, and
                    Lissajous or circle references other than the paper's.
``formation``   v2  the formation task (``task: formation``) on a grid: 3 shapes (column, wedge, line;
                    0.6 m) × 2 references (the paper's Lissajous, a 1 m circle at 0.2 m/s) × 3 event sets
                    (none; the paper's mass and disturbance events; a formation change on [25, 45) s,
                    to a column, or to a wedge from a column) × 1, 2 and 4 followers, less the 14
                    episodes of ``formation-stress``: 40 scenarios.  v1 held all 54.
``formation-heldout`` v2  40 randomized formation scenarios ([`envs.randomize.FORMATION_FAMILY`][])
                    from held-out seeds: two followers, random shape and spacing, parameter and
                    disturbance events, wheel and relative-measurement noise, delay up to 2 steps,
                    half of them with a formation change; the first 40 held-out seeds less
                    [`FORMATION_HELDOUT_STRESS`][].  v1 took the first 40, 6 of them in that set.
``formation-stress`` v1  the formation episodes beyond the separation–bearing law under its 20 rad/s
                    wheel cap ([`controllers.formation.DEFAULTS`][]), reported apart: the ground-truth
                    oracle (``formation:oracle``) fails every one of them, so they measure the law, not
                    the wheel controllers.  The 14 grid episodes of [`formation_stress_cell`][] (every
                    4-follower Lissajous, where an ideal follower exactly on its slot needs wheel speeds
                    of 27–58 rad/s; the 4-follower circle changes and the 2-follower line changes, on
                    whose way to the new slots the oracle collides in 4 of the 5 and ends 1.9–12 times
                    the band off) and the 9 held-out draws of [`FORMATION_HELDOUT_STRESS`][] (Lissajous
                    references all), under their ``formation`` and ``formation-heldout`` names.

Every episode of the suites other than ``formation-stress`` is one the ground-truth oracle succeeds on
(``tests/test_feasible_suites.py``, slow): a success rate then measures the policy, not the suite.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

from envs.formation import SHAPES, Formation, FormationTask
from envs.randomize import FORMATION_FAMILY, HELDOUT_SEEDS, PERTURBATION_FAMILY, sample_scenario
from envs.reference_kinds import Lissajous, reference_from_mapping
from envs.scenarios import Event, Scenario, load_scenario


@dataclasses.dataclass(frozen=True)
class SuiteEntry:
    """One scenario of a suite; ``dimension``/``value`` locate it on a robustness curve."""

    scenario: Scenario
    dimension: str | None = None
    value: float | None = None


@dataclasses.dataclass(frozen=True)
class Suite:
    """A named, versioned list of scenarios.

    Built, it has checked that every episode fits the evaluation's memory budget alone
    ([`evaluation.memory.MEMORY_BUDGET`][], sizes in [`evaluation.memory`][]): a chain too long
    for its pair distances is refused here, naming the scenario and its size, before anything runs.
    """

    name: str
    version: int
    description: str
    entries: tuple[SuiteEntry, ...]
    success_tolerance: float | None = None
    """The success rule's tolerance (a fraction: [`evaluation.success`][]); None: the task's default."""

    def __post_init__(self) -> None:
        from evaluation.memory import MEMORY_BUDGET, check_episode

        for entry in self.entries:
            check_episode(entry.scenario, MEMORY_BUDGET)

    @property
    def scenarios(self) -> list[Scenario]:
        """The scenarios, in order."""
        return [e.scenario for e in self.entries]


#: Robustness grid: dimension → (values, unit, how a value changes the base scenario).
ROBUSTNESS_GRID: dict[str, tuple[tuple[float, ...], str]] = {
    "mass_scale": ((0.5, 0.75, 1.0, 1.5, 2.0, 2.5, 3.0), "× M"),
    "d_scale": ((0.5, 0.75, 1.0, 1.5, 2.0), "× d"),
    "J_scale": ((0.5, 1.0, 2.0, 5.0), "× J"),
    "disturbance_right": ((0.0, 2.5, 5.0, 7.5, 10.0, 15.0, 20.0), "rad/s² on the right wheel, 30–40 s"),
    "disturbance_left": ((0.0, 2.5, 5.0, 7.5, 10.0, 15.0, 20.0), "rad/s² on the left wheel, 30–40 s"),
    "sensor_noise": ((0.0, 0.01, 0.02, 0.05, 0.1), "rad/s std"),
    "measurement_delay": ((0, 1, 2, 3, 4, 5), "control steps"),
    "torque_limit": ((0.004, 0.006, 0.008, 0.01, 0.02, 0.05), "N·m"),
    "input_gain": ((0.5, 0.75, 1.0, 1.5, 2.0, 3.0), "× A: true input gain over the nominal An (M and J ÷ r)"),
    "reference_speed": ((0.5, 0.75, 1.0, 1.5, 2.0), "× the reference's frequencies (and speed)"),
    "followers": ((0, 1, 2, 4), "robots behind the leader"),
}


def _perturb(base: Scenario, dimension: str, value: float) -> Scenario:
    p = base.params
    name = f"robustness/{dimension}={value:g}"
    if dimension == "mass_scale":
        return base.replace(name=name, params=dataclasses.replace(p, M=p.M * value))
    if dimension == "d_scale":
        return base.replace(name=name, params=dataclasses.replace(p, d=p.d * value))
    if dimension == "J_scale":
        return base.replace(name=name, params=dataclasses.replace(p, J=p.J * value))
    if dimension in ("disturbance_right", "disturbance_left"):
        dist = (value, 0.0) if dimension == "disturbance_right" else (0.0, value)
        return base.replace(name=name, events=(Event(30.0, 40.0, "all", (), dist),) if value else ())
    if dimension == "sensor_noise":
        return base.replace(name=name, sensor_noise=float(value))
    if dimension == "measurement_delay":
        return base.replace(name=name, measurement_delay=int(value))
    if dimension == "torque_limit":
        return base.replace(name=name, torque_limit=float(value))
    if dimension == "input_gain":
        # M and J scaled by 1/r scale m1, m2 and V by 1/r: A = [[m1, m2], [m2, m1]]⁻¹/R grows by r while
        # b = V(ωL − ωR)(m·ω)/Δ, with Δ = m1² − m2², is unchanged: a pure input-gain mismatch.
        return base.replace(name=name, params=dataclasses.replace(p, M=p.M / value, J=p.J / value))
    if dimension == "reference_speed":
        ref = base.reference
        if not isinstance(ref, Lissajous):
            raise ValueError(f"reference_speed scales a Lissajous reference's frequencies; {base.name!r} has none")
        fx, fy = ref.frequency
        return base.replace(name=name, reference=dataclasses.replace(ref, frequency=(fx * value, fy * value)))
    if dimension == "followers":
        return base.replace(name=name, followers=int(value))
    raise ValueError(f"unknown robustness dimension {dimension!r}")


def _paper() -> Suite:
    return Suite("paper", 1, "the paper's scenario (docs/model.md §5)", (SuiteEntry(load_scenario("paper")),))


def _robustness() -> Suite:
    base = load_scenario("nominal")
    entries = tuple(SuiteEntry(_perturb(base, dim, v), dim, float(v))
                    for dim, (values, _) in ROBUSTNESS_GRID.items() for v in values)
    return Suite("robustness", 2, "one perturbation dimension at a time over a grid", entries)


HELDOUT_SPEC = PERTURBATION_FAMILY
HELDOUT_SIZE = 100


def _heldout() -> Suite:
    entries = tuple(SuiteEntry(sample_scenario(s, HELDOUT_SPEC).replace(name=f"heldout-{s}"))
                    for s in HELDOUT_SEEDS[:HELDOUT_SIZE])
    return Suite("heldout", 1, f"{HELDOUT_SIZE} randomized scenarios from held-out seeds, several perturbations "
                               "at once", entries)


FORMATION_SPACING = 0.6
FORMATION_FOLLOWERS = (1, 2, 4)
FORMATION_HELDOUT_SIZE = 40

#: Held-out seeds of [`envs.randomize.FORMATION_FAMILY`][] whose formation episodes the ground-truth
#: oracle fails (measured at noise seed 0, the committed leaderboard's; Lissajous references all, the
#: no-change ones needing 36–57 rad/s of an ideal follower on its slot): in ``formation-stress``, and
#: ``formation-heldout`` draws the next held-out seeds instead.
FORMATION_HELDOUT_STRESS = frozenset({1_000_004, 1_000_012, 1_000_017, 1_000_018, 1_000_028, 1_000_036,
                                      1_000_040, 1_000_043, 1_000_045})


def formation_stress_cell(shape: str, reference: str, events: str, followers: int) -> bool:
    """Whether the formation grid's episode (shape, reference, events, followers) is in ``formation-stress``.

    Measured: the ground-truth oracle fails exactly these 14 of the 54 (module docstring).
    """
    if followers == 4:
        return reference == "lissajous" or events == "change"
    return followers == 2 and shape == "line" and events == "change"


def _formation_events(kind: str, shape: str, followers: int) -> tuple[Event, ...]:
    if kind == "none":
        return ()
    if kind == "paper":
        return load_scenario("paper").events
    other = "wedge" if shape == "column" else "column"
    return (Event(25.0, 45.0, "all", formation=Formation.shape(other, FORMATION_SPACING, followers)),)


def _formation_grid() -> list[tuple[bool, SuiteEntry]]:
    """Every episode of the formation grid, each with whether it is a stress episode."""
    paper = load_scenario("formation")
    references = {"lissajous": paper.reference,
                  "circle": reference_from_mapping({"kind": "circle", "radius": 1.0, "angular_rate": 0.2})}
    entries = []
    for followers in FORMATION_FOLLOWERS:
        for shape in SHAPES:
            task = FormationTask(Formation.shape(shape, FORMATION_SPACING, followers))
            for ref_name, ref in references.items():
                for events in ("none", "paper", "change"):
                    name = f"formation/{shape}-{ref_name}-{events}-{followers}f"
                    scenario = paper.replace(name=name, followers=followers, reference=ref, formation=task,
                                             events=_formation_events(events, shape, followers))
                    entries.append((formation_stress_cell(shape, ref_name, events, followers), SuiteEntry(scenario)))
    return entries


def _formation() -> Suite:
    entries = tuple(e for stress, e in _formation_grid() if not stress)
    return Suite("formation", 2, "the formation task: shapes × references × events × 1, 2, 4 followers, less "
                                 "formation-stress", entries)


def _formation_heldout_entry(seed: int) -> SuiteEntry:
    return SuiteEntry(sample_scenario(seed, FORMATION_FAMILY).replace(name=f"formation-heldout-{seed}"))


def _formation_heldout() -> Suite:
    seeds = [s for s in HELDOUT_SEEDS if s not in FORMATION_HELDOUT_STRESS][:FORMATION_HELDOUT_SIZE]
    return Suite("formation-heldout", 2, f"{FORMATION_HELDOUT_SIZE} randomized formation scenarios from held-out "
                                         "seeds", tuple(_formation_heldout_entry(s) for s in seeds))


def _formation_stress() -> Suite:
    grid = [e for stress, e in _formation_grid() if stress]
    drawn = [_formation_heldout_entry(s) for s in sorted(FORMATION_HELDOUT_STRESS)]
    return Suite("formation-stress", 1, "formation episodes beyond the l–ψ law under its wheel cap (the oracle "
                                        "fails them), reported apart", tuple(grid + drawn))


_SUITES: dict[str, Callable[[], Suite]] = {"paper": _paper, "robustness": _robustness, "heldout": _heldout,
                                           "formation": _formation, "formation-heldout": _formation_heldout,
                                           "formation-stress": _formation_stress}


def available_suites() -> list[str]:
    """Suite names."""
    return list(_SUITES)


def load_suite(name: str, followers: int | None = None) -> Suite:
    """Build suite ``name``; ``followers`` changes every scenario's chain length."""
    if name not in _SUITES:
        raise ValueError(f"unknown suite {name!r}; available: {', '.join(_SUITES)}")
    suite = _SUITES[name]()
    if followers is not None:
        suite = dataclasses.replace(suite, entries=tuple(dataclasses.replace(
            e, scenario=e.scenario.replace(followers=followers)) for e in suite.entries))
    return suite
