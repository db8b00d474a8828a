"""What one evaluated episode costs in memory [bytes], so a batch is sized, or an episode refused, before it runs.

An episode of ``T`` control steps with ``R = followers + 1`` robots holds, while its batch runs and
is scored:

* the rollout's **log** ([`evaluation.rollout`][]): float32 ``(T + 1, R, k)`` arrays, k =
  [`LOGGED_FLOATS_PER_ROBOT`][evaluation.rollout.LOGGED_FLOATS_PER_ROBOT] (+ the task's
  [`log_fields`][evaluation.tasks.base.TaskScoring.log_fields], 4 for the formation task);
* the **core's arrays** ([`envs.core.LeaderFollowerCore`][]): per robot the state, nominal and
  true parameters, filters, observations and ground truth; per event a row with one mask column per
  robot; the measurement-delay buffer ``(measurement_delay + 1, R, 2)`` (and ``(…, R, 3)`` poses for
  the formation sensor; a task's state counts [`envs.tasks.Task.state_floats`][envs.tasks.base.Task.state_floats]);
* **scoring's scratch** ([`evaluation.scoring`][]): float64 copies of the log while its metrics
  are computed, and for the formation task the distance of every pair of robots at every step,
  ``(T + 1, P, 2)`` differences with P = R (R − 1) / 2 pairs: the one term quadratic in the chain
  (a task's: [`scoring_bytes_per_entry`][evaluation.tasks.base.TaskScoring.scoring_bytes_per_entry]).

[`episode_bytes`][] adds the three (scoring's constants measured with ``tracemalloc``, rounded
up); the evaluation's batch budget ([`MEMORY_BUDGET`][]) sums it over a batch,
which overcounts the scratch (scored one episode at a time) and so stays on the safe side.  At the
default 60 s and 100 Hz a wheel-speed chain of 1 000 followers takes 1.3 GiB an episode; the
formation task reaches 2 GiB at about 107 followers (200 take 6.6 GiB, refused before simulating).
"""

from __future__ import annotations

from typing import Any

from envs import memory as env_memory
from envs.memory import core_bytes
from evaluation.rollout import LOGGED_FLOATS_PER_ROBOT
from evaluation.tasks import get_scoring
from evaluation.tasks.formation import SCORING_BYTES_PER_PAIR

__all__ = ["SCORING_BYTES_PER_PAIR", "SCORING_BYTES_PER_ROBOT", "check_episode", "core_bytes", "episode_bytes",
           "log_bytes", "scoring_bytes"]

#: Memory one evaluation batch may take [bytes] (the batch is split to fit; an episode that alone exceeds it
#: is refused with its size).  The core's own budget ([`envs.memory.MEMORY_BUDGET`][]): one number.
MEMORY_BUDGET = env_memory.MEMORY_BUDGET

#: Bytes of scoring's scratch per robot and logged entry (float64 copies of the log; measured about 150).
SCORING_BYTES_PER_ROBOT = 160


def log_bytes(scenario: Any) -> int:
    """Bytes the rollout logs for one episode of ``scenario``: float32 ``(T + 1, R, k)`` (module docstring)."""
    floats = LOGGED_FLOATS_PER_ROBOT + get_scoring(scenario.task).log_fields
    return (scenario.num_steps + 1) * (scenario.followers + 1) * floats * 4


def scoring_bytes(scenario: Any) -> int:
    """Bytes scoring one episode of ``scenario`` allocates at its peak (for the formation task: every pair)."""
    robots = scenario.followers + 1
    per_entry = SCORING_BYTES_PER_ROBOT * robots + get_scoring(scenario.task).scoring_bytes_per_entry(robots)
    return (scenario.num_steps + 1) * per_entry


def episode_bytes(scenario: Any) -> int:
    """Bytes one evaluated episode of ``scenario`` may hold at once: log + core arrays + scoring's scratch."""
    return log_bytes(scenario) + core_bytes(scenario) + scoring_bytes(scenario)


def check_episode(scenario: Any, budget: int) -> None:
    """``ValueError`` naming ``scenario`` and its size if one episode of it alone needs more than ``budget`` bytes."""
    size = episode_bytes(scenario)
    if size > budget:
        raise ValueError(f"scenario {scenario.name!r}: one episode takes {size / 1024**3:.1f} GiB "
                         f"({scenario.num_steps:,} steps × {scenario.followers + 1:,} robots: its log, the core's "
                         f"arrays and scoring's scratch), more than the {budget / 1024**3:.0f} GiB an evaluation "
                         f"batch may use; shorten its duration or use fewer followers")
