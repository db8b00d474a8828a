"""What a task is: the part of an episode that is not the wheel-speed physics, asked through one object.

Every task runs over the same batched wheel core ([`envs.core.LeaderFollowerCore`][]): the same
robots, references, perturbations and kernel.  What differs is owned by one [`Task`][], registered
by name ([`envs.tasks.registry`][]) and named by a scenario's ``task`` key:

* its **scenario section** ([`Task.section`][], e.g. ``formation``): parsed, validated, resized for
  the chain and written back by the task;
* its **observation fields**, after the core's 8 wheel fields ([`Task.obs_fields`][]), and the extra
  features of the ``tracking`` interface ([`Task.tracking_features`][]);
* its **ground truth** per robot ([`Task.truth_fields`][], the info key [`Task.info_key`][]), what
  scoring logs;
* its **sensing, placement and reward**: [`Task.bind`][] gives a [`TaskState`][] bound to one core,
  which writes the task's rows into the core's arrays at pack time, places the robots at reset and
  senses (and rewards) after every step;
* its **log reward** term of the ``log`` interface reward ([`Task.log_reward`][]).

The wheel-speed task ([`envs.tasks.wheel_speed`][]) is the base class's defaults: no section, no
fields, no state (so the core keeps its fast path).  The scoring side of a task (its metrics, score,
success test, figures, memory) lives on the evaluation floor, registered under the same name
([`evaluation.tasks`][]).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol

import numpy as np

#: A scenario, [`envs.scenarios.Scenario`][] (named, not imported: the scenarios ask this package).
ScenarioT = Any
#: The batched core, [`envs.core.LeaderFollowerCore`][] (named, not imported: the core asks this package).
Core = Any


class TaskState(Protocol):
    """A task's arrays bound to one core of B episodes and N robots (what [`Task.bind`][] returns).

    ``obs`` (B, N, F) float32 the task's observation fields (F = ``len(task.obs_fields)``);
    ``truth`` (B, N, K) float64 its ground truth (K = ``len(task.truth_fields)``);
    ``observation`` (B, N, 8 + F) float32 the core's ``obs`` followed by ``obs``, kept current.
    """

    obs: np.ndarray
    truth: np.ndarray
    observation: np.ndarray

    def pack(self, b: int, scenario: ScenarioT) -> None:
        """Write the task's rows of scenario ``scenario`` into episode b (growing arrays if needed)."""

    def reset(self, rows: np.ndarray) -> None:
        """After the kernel reset episodes ``rows``: place their robots, then sense them (first observation)."""

    def sense(self, rows: np.ndarray) -> None:
        """After the kernel stepped episodes ``rows``: measure, record the truth and overwrite their reward."""


class Task:
    """One task of the benchmark: its name, scenario section, observation, truth, sensing and reward.

    Subclass it and override what the task changes; the defaults are the wheel-speed task's (nothing added).
    """

    name: str = ""
    """The scenario's ``task`` value."""
    summary: str = ""
    """One line: what the followers do."""
    section: str | None = None
    """The scenario key this task owns, or None: ``formation`` (the scenario's ``formation`` field, and its
    events'), or any other key, whose parsed value is the scenario's ``task_options``."""
    obs_fields: tuple[str, ...] = ()
    """The observation fields the task appends after the core's 8, per robot."""
    truth_fields: tuple[str, ...] = ()
    """The ground-truth fields the task keeps per robot (its [`info_key`][] info)."""
    info_key: str | None = None
    """The key of the task's truth row in every robot's info dict (None: no truth)."""
    tracking_fields: int = 0
    """Extra features the ``tracking`` interface adds after the task's fields ([`tracking_features`][])."""
    min_followers: int = 0
    """The fewest followers a scenario of this task may have."""

    def section_from_mapping(self, spec: Any, followers: int, agents: Sequence[str], where: str) -> Any:
        """The task's scenario section from its schema form (``ValueError`` naming ``where`` if it is not valid)."""
        raise ValueError(f"{where}: task {self.name} has no scenario section")

    def section_as_dict(self, scenario: ScenarioT) -> dict[str, Any]:
        """The scenario keys the task writes back into `Scenario.as_dict`: ``task`` and its section."""
        return {"task": self.name}

    def check_scenario(self, scenario: ScenarioT, where: str) -> dict[str, Any]:
        """Validate the task's parts of ``scenario``; returns the scenario fields to set (e.g. a resized section)."""
        if self.section != "formation" and (scenario.formation is not None
                                            or any(e.formation is not None for e in scenario.events)):
            raise ValueError(f"{where}: a formation section or formation event needs task: formation")
        if self.section in (None, "formation") and scenario.task_options is not None:
            raise ValueError(f"{where}: task {self.name} takes no task_options (it has no section of its own)")
        if scenario.followers < self.min_followers:
            raise ValueError(f"{where}: task {self.name} needs at least {self.min_followers} follower(s)")
        return {}

    def event_changes(self, scenario: ScenarioT) -> int:
        """How many of ``scenario``'s events change the task's own set points (memory and schedule rows)."""
        return 0

    def state_floats(self, scenario: ScenarioT) -> int:
        """float64 values the task's state ([`bind`][]) keeps for one episode of ``scenario`` (float32 count half).

        What [`evaluation.memory.core_bytes`][envs.memory.core_bytes] adds to the core's own arrays; 0 without a state.
        """
        return 0

    def control_offset(self, scenario: ScenarioT) -> float:
        """The reference-point offset d [m] a controller of this task is given (``ControlContext.formation_offset``)."""
        return 0.1

    def bind(self, core: Core) -> TaskState | None:
        """The task's arrays for ``core`` (None: the task adds nothing, the core's fast path)."""
        return None

    def tracking_features(self, task_obs: np.ndarray) -> list[np.ndarray]:
        """Extra ``tracking`` features ``(B, N, tracking_fields)`` of the task's observation fields (B, N, F)."""
        return []

    def log_reward(self, scaled: np.ndarray, task_truth: np.ndarray) -> None:
        """Put the task's term into the ``log`` reward's scaled squared error ``scaled`` (B, N), in place.

        ``task_truth`` is the state's ``truth`` (B, N, K).  The default leaves the wheel error.
        """
