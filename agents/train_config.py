"""The options of one training run, written once: [`TrainConfig`][].

``lf-train``'s flags are generated from these fields ([`agents.train_cli`][]): a field ``n_envs``
is the flag ``--n-envs``, its docstring is the flag's help, its default is the flag's default, and its
metadata ([`defining`][], [`setting`][]) gives the flag's choices, bounds and value name.  A
``bool`` field whose default is True is the switch ``--no-NAME`` (help: "do not " + its docstring).
[`DEFINING`][] (what a run's ``meta.json`` records and a resume never changes) is derived from the
same fields, so a new option is one field here.

Importing this module imports neither torch nor stable-baselines3 (``lf-train --help`` stays fast).
"""

from __future__ import annotations

import dataclasses
import math
import typing
from pathlib import Path
from typing import Any, Literal

from agents.algorithms import ALGORITHMS
from agents.residual import RESIDUAL_LEVELS
from envs.scenarios import TASKS

#: Who learns (``--agent``): the leader, every follower, or every robot with one shared policy.
AGENT_MODES = ("leader", "follower", "shared")
#: Who trains (``--trainer``): stable-baselines3, or the batched PPO trainer ([`agents.batched_trainer`][]).
TRAINERS = ("sb3", "batched")


def defining(default: Any, *, choices: tuple[str, ...] | None = None,
             bound: Literal["positive", "nonnegative"] | None = None, metavar: str | None = None) -> Any:
    """A field that defines the run (in [`DEFINING`][]), with its command-line reading.

    ``choices``: the values allowed (this project's constants); ``bound``: ``"positive"`` (> 0) or
    ``"nonnegative"`` (>= 0) for a number; ``metavar``: the value's name in ``--help``.  A ``dict``
    default is copied for every instance.
    """
    return _option(default, defining=True, choices=choices, bound=bound, metavar=metavar)


def setting(default: Any, *, metavar: str | None = None, flag: str | None = None, cli: bool = True) -> Any:
    """A field that does not define the run (where it goes, what it prints), with its command-line reading.

    ``flag``: the flag's spelling when it is not the field's name; ``cli=False``: not a flag at all.
    """
    return _option(default, defining=False, metavar=metavar, flag=flag, cli=cli)


def _option(default: Any, *, defining: bool, choices: tuple[str, ...] | None = None, bound: str | None = None,
            metavar: str | None = None, flag: str | None = None, cli: bool = True) -> Any:
    metadata = dict(defining=defining, choices=choices, bound=bound, metavar=metavar, flag=flag, cli=cli)
    if isinstance(default, dict):
        return dataclasses.field(default_factory=lambda: dict(default), metadata=metadata)
    return dataclasses.field(default=default, metadata=metadata)


@dataclasses.dataclass
class TrainConfig:
    """Options of one training run; ``lf-train``'s flags are generated from these fields (see the module)."""

    algo: str = defining("ppo", choices=ALGORITHMS)
    """The RL algorithm (the shipped models are PPO); its hyperparameters are agents/hyperparams/ALGO.yml."""
    agent: str = defining("shared", choices=AGENT_MODES)
    """Who learns: the leader, the followers (the other robots run ``driver``) or every robot (one shared policy)."""
    residual: str | None = defining(None, metavar="BASE")
    """Base controller of a residual policy (e.g. neurorobust: the policy learns a correction of its action);
    none: plain RL."""
    residual_scale: float = defining(0.05, bound="positive", metavar="BETA")
    """β: a residual's largest correction in normalized action units (actions lie in [-1, 1]; a command-level
    residual's 1 is (0.6 m/s, 3 rad/s))."""
    driver: str = defining("neurorobust", metavar="NAME")
    """Controller of the robots that do not learn (``agent`` leader or follower)."""
    scenario: str = defining("random", metavar="SCENARIO")
    """Training scenarios: random (domain randomization over the task's heldout family, other seeds), a built-in
    scenario name or a scenario file."""
    suite: str | None = defining(None, metavar="NAME")
    """Train on a suite's scenarios instead of ``scenario`` (never heldout)."""
    timesteps: int | None = defining(None, bound="positive", metavar="N")
    """Training length in transitions: one per learning robot of each episode per control step (10 ms in the
    built-in scenarios); default from the hyperparameter file."""
    seed: int = defining(0, bound="nonnegative")
    """Seeds the model, the environments and the randomized scenarios."""
    n_envs: int | None = defining(None, bound="positive", metavar="N")
    """Episodes simulated side by side (each gives one learning slot per learning robot); default from the
    hyperparameter file."""
    hyperparams: dict[str, Any] = defining({}, metavar="KEY=VALUE")
    """Overrides of agents/hyperparams/ALGO.yml, values in YAML (e.g. learning_rate=lin_3e-4 gamma=0.99)."""
    interface: dict[str, Any] = defining({}, metavar="KEY=VALUE")
    """What the policy observes, how its action becomes a torque and its reward (envs.interface; overrides the
    hyperparameter file's), e.g. observation=tracking action=accel reward=log."""
    out: Path = setting(Path("runs"), metavar="DIR")
    """Parent folder of the run folders."""
    name: str | None = setting(None)
    """Run folder name (default: POLICY_AGENT_SCENARIO_sSEED_YYYYmmdd-HHMMSS)."""
    eval_freq: int = defining(20000, bound="nonnegative", metavar="N")
    """Validate every N transitions (0: never)."""
    eval_episodes: int = defining(8, bound="nonnegative", metavar="N")
    """Validation episodes, one per seed of envs.randomize.VALIDATION_SEEDS (never the heldout ones; at least 1
    when validating, at most as many as those seeds)."""
    checkpoint_freq: int = defining(20000, bound="nonnegative", metavar="N")
    """Checkpoint every N transitions (0: never; a killed run resumes from its newest checkpoint)."""
    resume: Path | None = setting(None, metavar="RUN")
    """A run folder to continue from its newest checkpoint, with its recorded configuration (with ``--sweep``: a
    sweep folder to finish)."""
    progress_bar: bool = setting(True, flag="--no-progress")
    """Show SB3's progress bar."""
    tensorboard: bool = setting(True)
    """Write TensorBoard logs (RUN/tb)."""
    command: str = setting("", cli=False)
    """The command line that started the run (recorded in meta.json; the CLI sets it)."""
    task: str = defining("wheel_speed", choices=TASKS)
    """What the followers do: wheel_speed (the paper's: track the robot ahead's wheel speeds) or formation (keep
    slots in the plane); picks the randomized family and the validation scenarios."""
    residual_level: str = defining("torque", choices=RESIDUAL_LEVELS)
    """What a residual corrects: torque (the base's torques) or command (the follower velocity of a formation
    layer base, formation:NAME or velocity:NAME; agents.residual)."""
    print_validation: bool = setting(True)
    """Print each validation's score (and whether it is the best so far) as training goes."""
    trainer: str = defining("sb3", choices=TRAINERS)
    """Who trains: sb3 (stable-baselines3, every algorithm) or batched (PPO on thousands of slots at once,
    agents.batched_trainer; its hyperparameters are agents/hyperparams/batched_ppo.yml)."""


#: The fields that define a run: recorded in meta.json, taken from it on resume, never changed by it.
DEFINING = tuple(f.name for f in dataclasses.fields(TrainConfig) if f.metadata["defining"])


def flag(field: dataclasses.Field[Any]) -> str:
    """A field's flag: its own spelling, else ``--no-NAME`` for a switch (a bool, default True), else ``--NAME``."""
    name = field.name.replace("_", "-")
    return field.metadata.get("flag") or (f"--no-{name}" if field.default is True else f"--{name}")


def check_choices_and_bounds(config: TrainConfig) -> None:
    """``ValueError`` naming the flag of the first field (in field order) outside its choices or its bound.

    For a configuration built in code or from a file (a sweep's): the command line refuses these
    values as it reads them.  A number field that may be None (``timesteps``, ``n_envs``) may be None.
    """
    hints = typing.get_type_hints(TrainConfig)
    for field in dataclasses.fields(config):
        value, choices, bound = getattr(config, field.name), field.metadata["choices"], field.metadata["bound"]
        if choices is not None and value not in choices:
            raise ValueError(f"{flag(field)} must be one of {', '.join(choices)}, got {value!r}")
        if bound is None or (value is None and typing.get_origin(hints[field.name]) is not None):
            continue
        if hints[field.name] is float:
            if not (value > 0 and math.isfinite(value)):
                raise ValueError(f"{flag(field)} must be a positive number, got {value!r}")
        elif isinstance(value, bool) or not isinstance(value, int) or value < (1 if bound == "positive" else 0):
            what = "a positive integer" if bound == "positive" else "an integer >= 0"
            raise ValueError(f"{flag(field)} must be {what}, got {value!r}")
