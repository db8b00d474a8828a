"""When an episode counts as a success, and what a failed one scores in the statistics.

An episode **succeeds** when it does not diverge *and* it tracks:

* wheel-speed task: its primary score (mean tracking RMSE over the robots and wheels, rad/s) is at
  most :data:`WHEEL_TOLERANCE` (2 %) of the RMS of the leader's reference wheel speeds over the
  episode (``reference_rms`` in the record; 7.09 rad/s on the paper's scenario, so 0.142 rad/s).
  Two per cent is the band of the settling-time convention, applied to the error relative to the
  speed being tracked: a controller inside it follows the curve (the paper's scenario is run at
  0.005-0.09 rad/s by every tracking design), one that oscillates or drifts (RMSE of several rad/s
  on the heldout suite) is far outside it, whatever the reference's speed.
* formation task: no collision (two robots closer than ℓ = 2L) and the score (RMS slot error, m) at
  most :data:`FORMATION_TOLERANCE` (25 %) of the robot's width ℓ = 2L (0.049 m for Table 1's robot):
  a follower within a quarter of its own width of its slot holds the formation.

The tolerance is a setting of the suite (:class:`evaluation.suites.Suite` ``success_tolerance``, the
fraction above; ``lf-evaluate --success-tolerance`` overrides it for a run), and success is decided
when the tables are made, from the records, so another tolerance needs no new simulation.

**Failures in the statistics.**  A diverged episode has no score of its own; every statistic (IQM,
mean, CVaR, paired comparisons, profiles) counts it at the cap (:func:`capped_score`): the divergence
bound ω_max of its scenario (100 rad/s by default: worse than any episode that ran to its end tracks)
for the wheel task, :data:`FORMATION_CAP` for the formation task.  So a policy's numbers describe all
its episodes, not only those it survived.

Each task's numbers (tolerance, scale, constraint, cap) are its :class:`evaluation.tasks.TaskScoring`'s
(:mod:`evaluation.tasks.wheel_speed`, :mod:`evaluation.tasks.formation`); the functions here ask the
record's task.
"""

from __future__ import annotations

import math
from typing import Any

from evaluation.tasks import get_scoring
from evaluation.tasks.formation import FORMATION_CAP, FORMATION_TOLERANCE
from evaluation.tasks.wheel_speed import WHEEL_TOLERANCE

__all__ = ["CVAR_FRACTION", "FORMATION_CAP", "FORMATION_TOLERANCE", "WHEEL_TOLERANCE", "cap_text", "capped_score",
           "default_tolerance", "succeeded", "threshold"]

#: The worst fraction of episodes CVaR averages (safe-control-gym's worst-case RMSE).
CVAR_FRACTION = 0.10


def default_tolerance(task: str) -> float:
    """The default success tolerance of ``task`` (a fraction: module docstring)."""
    return get_scoring(task).default_tolerance


def threshold(record: dict[str, Any], tolerance: float | None = None) -> float:
    """The largest score of ``record``'s episode that counts as tracking (rad/s, or m for the formation task)."""
    return get_scoring(record.get("task", "wheel_speed")).threshold(record, tolerance)


def succeeded(record: dict[str, Any], tolerance: float | None = None) -> bool:
    """Whether ``record``'s episode succeeded (module docstring); every record of an episode gives the same answer.

    For the formation task ``record["episode_collisions"]`` (collisions over the whole chain) decides the
    collision part (:meth:`evaluation.tasks.TaskScoring.violates`).
    """
    if record["failed"] or not math.isfinite(record["score"]):
        return False
    scoring = get_scoring(record.get("task", "wheel_speed"))
    if scoring.violates(record):
        return False
    return bool(record["score"] <= scoring.threshold(record, tolerance))


def capped_score(record: dict[str, Any]) -> float:
    """The score the statistics use: the episode's own, or the cap for a diverged one (module docstring)."""
    if not record["failed"] and math.isfinite(record["score"]):
        return float(record["score"])
    return get_scoring(record.get("task", "wheel_speed")).cap(record)


def cap_text(task: str) -> str:
    """How a diverged episode is counted, for the tables' notes."""
    return get_scoring(task).cap_text()
