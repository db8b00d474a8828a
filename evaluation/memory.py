"""What one evaluated episode costs in memory [bytes], so a batch is sized, or an episode refused, before it runs.

An episode of ``T`` control steps with ``R = followers + 1`` robots holds, while its batch runs and
is scored:

* the rollout's **log** (:mod:`evaluation.rollout`): float32 ``(T + 1, R, k)`` arrays, k =
  :data:`~evaluation.rollout.LOGGED_FLOATS_PER_ROBOT` (+ the task's
  :attr:`~evaluation.tasks.TaskScoring.log_fields`, 4 for the formation task);
* the **core's arrays** (:class:`envs.core.LeaderFollowerCore`): per robot the state, nominal and
  true parameters, filters, observations and ground truth; per event a row with one mask column per
  robot; the measurement-delay buffer ``(measurement_delay + 1, R, 2)`` (and ``(…, R, 3)`` poses for
  the formation sensor; a task's state counts :meth:`envs.tasks.Task.state_floats`);
* **scoring's scratch** (:mod:`evaluation.scoring`): float64 copies of the log while its metrics
  are computed, and for the formation task the distance of every pair of robots at every step,
  ``(T + 1, P, 2)`` differences with P = R (R − 1) / 2 pairs: the one term quadratic in the chain
  (a task's: :meth:`~evaluation.tasks.TaskScoring.scoring_bytes_per_entry`).

:func:`episode_bytes` adds the three (scoring's constants measured with ``tracemalloc``, rounded
up); the evaluation's batch budget (:data:`MEMORY_BUDGET`) sums it over a batch,
which overcounts the scratch (scored one episode at a time) and so stays on the safe side.  At the
default 60 s and 100 Hz a wheel-speed chain of 1 000 followers takes 1.3 GiB an episode; the
formation task reaches 2 GiB at about 107 followers (200 take 6.6 GiB, refused before simulating).
"""

from __future__ import annotations

from typing import Any

from envs import kernel
from envs.tasks import get_task
from evaluation.rollout import LOGGED_FLOATS_PER_ROBOT
from evaluation.tasks import get_scoring
from evaluation.tasks.formation import SCORING_BYTES_PER_PAIR

__all__ = ["SCORING_BYTES_PER_PAIR", "SCORING_BYTES_PER_ROBOT", "check_episode", "core_bytes", "episode_bytes",
           "log_bytes", "scoring_bytes"]

#: Memory one evaluation batch may take [bytes] (the batch is split to fit; an episode that alone exceeds it
#: is refused with its size).
MEMORY_BUDGET = 2 * 1024**3

#: Bytes of scoring's scratch per robot and logged entry (float64 copies of the log; measured about 150).
SCORING_BYTES_PER_ROBOT = 160

#: float64 values the core keeps per robot of an episode, besides events and the delay buffer: state,
#: base (5 each), filters (4), action (2), reward (1), truth, and float32 observations counted as half.
_CORE_FLOATS_PER_ROBOT = 5 + 5 + 4 + 2 + 1 + len(kernel.TRUTH_FIELDS) + len(kernel.OBS_FIELDS) // 2 + 1

#: The core's values per episode whatever its size: the reference curve (12), the configuration (5), the
#: noise key, step counts, status, the formation sensor's constants and bookkeeping, rounded up.
_CORE_FLOATS_PER_EPISODE = 32


def log_bytes(scenario: Any) -> int:
    """Bytes the rollout logs for one episode of ``scenario``: float32 ``(T + 1, R, k)`` (module docstring)."""
    floats = LOGGED_FLOATS_PER_ROBOT + get_scoring(scenario.task).log_fields
    return (scenario.num_steps + 1) * (scenario.followers + 1) * floats * 4


def core_bytes(scenario: Any) -> int:
    """Bytes of the batched core's arrays for one episode of ``scenario`` (its row of every array)."""
    robots, delay = scenario.followers + 1, scenario.measurement_delay + 1
    events = max(1, len(scenario.events))
    floats = _CORE_FLOATS_PER_EPISODE + robots * _CORE_FLOATS_PER_ROBOT + events * (kernel.EVENT_COLUMNS + robots) \
        + delay * robots * 2
    return 8 * (floats + get_task(scenario.task).state_floats(scenario))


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
