"""When an episode counts as a success, and what a failed one scores in the statistics.

An episode **succeeds** when it does not diverge *and* it tracks:

* wheel-speed task: after settling, the tracking error stays inside the band.  The band is
  [`WHEEL_TOLERANCE`][] (2 %) of the RMS of the leader's reference wheel speeds over the episode
  (``reference_rms`` in the record; 7.09 rad/s on the paper's scenario, so 0.142 rad/s); the error is
  the RMS over every [`SUCCESS_WINDOW`][evaluation.metrics.SUCCESS_WINDOW] (1 s) window, of every robot and wheel
  separately, leaving out [`SETTLING_ALLOWANCE`][evaluation.metrics.SETTLING_ALLOWANCE] (1 s) after the start and after
  each event's onset and end; the record's ``window_error`` is the worst such window [rad/s]
  ([`evaluation.metrics.worst_window_rms`][], computed at rollout by [`evaluation.scoring`][]).
  The rule is the settling-time convention of control (a step response has settled when it has entered
  the 2 % band and stays in it; Åström & Murray, *Feedback Systems*, §5.3), applied to every change of the
  episode (its start, each parameter change or disturbance switching on and off) rather than once, and to
  a 1 s RMS rather than the instantaneous error so that sensor noise and chattering, which average out
  over a window, do not fail a controller that follows the curve.  A whole-episode RMSE hides a steady
  offset: on the paper's scenario nominal FL (and ``smc``, identical there) has windows of 0.27 rad/s
  (1.9 bands) through the disturbance window and an episode RMSE of 0.64 bands, a success under the
  whole-episode rule; every other design's worst window there is at most 0.43 bands (``ppo`` seed 1).
  The two lengths are measured (``python experiments/settling_times.py``): after each change of the heldout
  suite the windowed error of the robust designs re-entered the band within 0.67 s (``dob``) and 0.53 s
  (``neurorobust-lp``), or not before 2.26 s (a slow drift, not settling), so 1 s of allowance covers the
  settling and not the drifts; a 1 s window is
  short against the paper reference's periods (15 and 30 s) and, with the allowance, fits the shortest
  event (2 s), so no event goes unjudged.  An episode with no such window (less than 1 s left after the
  allowances) is judged on its worst robot and wheel's whole-episode RMSE.
* formation task: no collision (two robots closer than ℓ = 2L) and the score (RMS slot error, m) at
  most [`FORMATION_TOLERANCE`][] (25 %) of the robot's width ℓ = 2L (0.049 m for Table 1's robot):
  a follower within a quarter of its own width of its slot holds the formation.  The score already
  leaves out a settling allowance (5 s after the start and after each formation change), and the
  windowed form does not carry over: the separation–bearing law corrects a wheel-level offset in its
  outer loop, so the wheel controllers' slot errors differ on 1 of the 54 grid episodes under a 1 s
  windowed rule, while the slow reconfiguration after a formation change made even the ground-truth
  oracle fail 1 more grid and 3 more held-out episodes.

The tolerance is a setting of the suite ([`evaluation.suites.Suite`][] ``success_tolerance``, the
fraction above; ``lf-evaluate --success-tolerance`` overrides it for a run), and success is decided
when the tables are made, from the records (``window_error``, ``score``, ``reference_rms``), so another
tolerance needs no new simulation.

**Failures in the statistics.**  A diverged episode has no score of its own; every statistic (IQM,
mean, CVaR, paired comparisons, profiles) counts it at the cap ([`capped_score`][]): the divergence
bound ω_max of its scenario (100 rad/s by default: worse than any episode that ran to its end tracks)
for the wheel task, [`FORMATION_CAP`][] for the formation task.  So a policy's numbers describe all
its episodes, not only those it survived.

Each task's numbers (tolerance, scale, constraint, cap) are its
[`evaluation.tasks.TaskScoring`][evaluation.tasks.base.TaskScoring]'s
([`evaluation.tasks.wheel_speed`][], [`evaluation.tasks.formation`][]); the functions here ask the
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
    """The largest success value (``window_error``, or the score for the formation task) that counts as tracking.

    In rad/s, or m for the formation task
    ([`evaluation.tasks.TaskScoring.success_value`][evaluation.tasks.base.TaskScoring.success_value]).
    """
    return get_scoring(record.get("task", "wheel_speed")).threshold(record, tolerance)


def succeeded(record: dict[str, Any], tolerance: float | None = None) -> bool:
    """Whether ``record``'s episode succeeded (module docstring); every record of an episode gives the same answer.

    For the formation task ``record["episode_collisions"]`` (collisions over the whole chain) decides the
    collision part ([`evaluation.tasks.TaskScoring.violates`][evaluation.tasks.base.TaskScoring.violates]).
    """
    if record["failed"] or not math.isfinite(record["score"]):
        return False
    scoring = get_scoring(record.get("task", "wheel_speed"))
    if scoring.violates(record):
        return False
    return bool(scoring.success_value(record) <= scoring.threshold(record, tolerance))


def capped_score(record: dict[str, Any]) -> float:
    """The score the statistics use: the episode's own, or the cap for a diverged one (module docstring)."""
    if not record["failed"] and math.isfinite(record["score"]):
        return float(record["score"])
    return get_scoring(record.get("task", "wheel_speed")).cap(record)


def cap_text(task: str) -> str:
    """How a diverged episode is counted, for the tables' notes."""
    return get_scoring(task).cap_text()
