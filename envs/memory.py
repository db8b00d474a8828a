"""What the batched core's arrays cost [bytes], so a batch too large is refused before anything is allocated.

[`envs.core.LeaderFollowerCore`][] keeps, per episode, float64 rows of every array: per robot the state,
nominal and true parameters, filters, action, reward, ground truth and (float32) observations; per event a row
with one mask column per robot; the measurement-delay buffer ``(measurement_delay + 1, R, 2)``; and what the
task keeps ([`envs.tasks.Task.state_floats`][envs.tasks.base.Task.state_floats]).  [`core_bytes`][] counts them for one
episode and
[`check_batch`][] refuses a batch whose episodes would together need more than [`MEMORY_BUDGET`][], the
budget one evaluation batch may use ([`evaluation.memory`][] adds the log and scoring's scratch to the same
count).  ``gym.make_vec("LeaderFollower-v0", num_envs=10**9)`` is refused in a millisecond, naming the size,
instead of a Python loop over a billion episodes then an out-of-memory traceback.
"""

from __future__ import annotations

from typing import Any

from envs import kernel
from envs.tasks import get_task

__all__ = ["MEMORY_BUDGET", "check_batch", "core_bytes"]

#: Memory one batch may take [bytes] (an evaluation splits its batches to fit; a core larger is refused).
MEMORY_BUDGET = 2 * 1024**3

#: float64 values the core keeps per robot of an episode, besides events and the delay buffer: state,
#: base (5 each), filters (4), action (2), reward (1), truth, and float32 observations counted as half.
_CORE_FLOATS_PER_ROBOT = 5 + 5 + 4 + 2 + 1 + len(kernel.TRUTH_FIELDS) + len(kernel.OBS_FIELDS) // 2 + 1

#: The core's values per episode whatever its size: the reference curve (12), the configuration (5), the
#: noise key, step counts, status, the formation sensor's constants and bookkeeping, rounded up.
_CORE_FLOATS_PER_EPISODE = 32

#: Bytes of Python bookkeeping per episode (its entry in the scenario list and the RNG list).
_PYTHON_BYTES_PER_EPISODE = 16


def core_bytes(scenario: Any) -> int:
    """Bytes of the batched core's arrays for one episode of ``scenario`` (its row of every array)."""
    robots, delay = scenario.followers + 1, scenario.measurement_delay + 1
    events = max(1, len(scenario.events))
    floats = _CORE_FLOATS_PER_EPISODE + robots * _CORE_FLOATS_PER_ROBOT + events * (kernel.EVENT_COLUMNS + robots) \
        + delay * robots * 2
    return 8 * (floats + get_task(scenario.task).state_floats(scenario))


def check_batch(scenario: Any, num_envs: int, budget: int = MEMORY_BUDGET) -> None:
    """``ValueError`` naming the size if ``num_envs`` episodes like ``scenario`` need more than ``budget`` bytes."""
    size = num_envs * (core_bytes(scenario) + _PYTHON_BYTES_PER_EPISODE)
    if size > budget:
        most = budget // (core_bytes(scenario) + _PYTHON_BYTES_PER_EPISODE)
        raise ValueError(f"num_envs={num_envs:,}: the batched core's arrays would take {size / 1024**3:,.1f} GiB "
                         f"({core_bytes(scenario):,} bytes an episode of {scenario.name!r}), more than the "
                         f"{budget / 1024**3:.0f} GiB a batch may use; at most {most:,} such episodes at once")
