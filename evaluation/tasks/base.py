"""What a task owns on the evaluation floor: its log, metrics, score, success test, cap and memory.

The environment side of a task (its observation, truth, sensing and reward) is an
[`envs.tasks.Task`][envs.tasks.base.Task]; its scoring side is a [`TaskScoring`][] registered under the same name
([`evaluation.tasks.registry`][]).  The rollout ([`evaluation.rollout`][]) asks it what to log of the
task's truth, scoring ([`evaluation.scoring`][]) for the episode's score and extra metrics, the success
rule ([`evaluation.success`][]) for the threshold, the constraint and the cap of a diverged episode,
the memory estimate ([`evaluation.memory`][]) for the bytes of its log and scratch, the tables for
the score's unit and text.  The defaults are the wheel-speed task's (nothing logged, the wheel score),
except what the success rule compares: the score here, the windowed error for the wheel-speed task.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from envs.scenarios import Scenario

#: The wheel-speed task's primary score ([`evaluation.scoring`][]).
PRIMARY_SCORE_TEXT = ("mean tracking RMSE [rad/s] over all robots and both wheels, each robot against its target "
                      "(reference for the leader, robot ahead for followers); lower is better")

#: The units note under the wheel-speed task's full leaderboard ([`evaluation.leaderboard`][]).
UNITS_TEXT = ("Scores and RMSE in rad/s, peak |e| in rad/s (after the first second), ∫τᵀτ dt in N²·m²·s, "
              "TV(τ) (total variation of the torque, chattering) in N·m, b̂ RMSE (estimate of the lumped "
              "uncertainty against the truth) in rad/s².  * the oracle reads ground truth: a bound, not a competitor.  "
              "A learned policy trained with several seeds is scored by each episode's mean over its seeds; its CIs "
              "resample the episodes and the seeds crossed.")


class TaskScoring:
    """The scoring side of one task (module docstring); subclass it and override what the task changes."""

    name: str = ""
    """The task's name (the scenario's ``task``, the records' ``task``)."""
    unit: str = "rad/s"
    """The unit of the primary score."""
    score_text: str = PRIMARY_SCORE_TEXT
    """What the primary score is, for tables and results.json."""
    default_tolerance: float = 0.02
    """The default success tolerance, a fraction of [`scale`][] ([`evaluation.success`][])."""
    log_fields: int = 0
    """float32 values the rollout logs per robot and control step of the task's truth ([`log`][])."""
    units_text: str = UNITS_TEXT
    """The units note under the task's full leaderboard."""

    def new_log(self, steps: int, num_envs: int, num_robots: int) -> np.ndarray | None:
        """The task's log ``(steps + 1, B, N, log_fields)`` float32 of NaN, or None when it logs nothing."""
        if not self.log_fields:
            return None
        return np.full((steps + 1, num_envs, num_robots, self.log_fields), np.nan, np.float32)

    def log(self, log: np.ndarray, k: int, live: np.ndarray, task_truth: np.ndarray | None) -> None:
        """Write entry k of the episodes ``live`` (a mask over B) from the core's ``task_truth`` (B, N, K)."""

    def episode_score(self, scenario: Scenario, time: np.ndarray, log: np.ndarray | None, pose: np.ndarray,
                      agents: list[str], records: dict[str, Any],
                      events: list[dict[str, Any]]) -> tuple[float, list[float], int] | None:
        """The task's (score, string-stability ratios, collisions) of one episode, or None for the wheel score.

        ``log`` is the episode's task log ``(T + 1, N, log_fields)``, ``pose`` ``(T + 1, N, 3)``; the task
        may add its metrics to ``records`` (per robot) and ``events`` (per event) in place.
        """
        return None

    def scale(self, record: dict[str, Any]) -> float:
        """What the tolerance is a fraction of: the RMS of the leader's reference wheel speeds [rad/s]."""
        return float(record["reference_rms"])

    def success_value(self, record: dict[str, Any]) -> float:
        """What the success rule compares with [`threshold`][] (in [`unit`][]): here the episode's score.

        The wheel-speed task overrides it with its windowed error ([`evaluation.tasks.wheel_speed`][]).
        """
        return float(record["score"])

    def threshold(self, record: dict[str, Any], tolerance: float | None = None) -> float:
        """The largest [`success_value`][] of ``record``'s episode that counts as a success (in [`unit`][])."""
        tol = self.default_tolerance if tolerance is None else tolerance
        return tol * self.scale(record)

    def violates(self, record: dict[str, Any]) -> bool:
        """Whether ``record``'s episode broke a constraint of the task (a collision), whatever its score."""
        return False

    def rule_text(self, tolerance: float) -> str:
        """The success rule in words, for the note under every table (``tolerance`` a fraction)."""
        return f"a score of at most {100 * tolerance:g} % of the RMS of the leader's reference wheel speeds"

    def peak_error(self, metrics: dict[str, Any]) -> float | None:
        """A robot's ``peak |e|`` of the leaderboard from its record's metrics (None: none to count)."""
        return float(max(metrics["peak_error"]))

    def table_columns(self, acc: dict[str, list[float]], members: int) -> dict[str, Any]:
        """Columns of a leaderboard row the task fills (or blanks) from ``acc``, its robots' metrics by key.

        ``members`` is the number of models of the policy (per training seed).  The default fills none.
        """
        return {}

    def cap(self, record: dict[str, Any]) -> float:
        """The score a diverged episode counts as: its scenario's divergence bound ω_max [rad/s]."""
        return float(record.get("scenario_spec", {}).get("omega_max", 100.0))

    def cap_text(self) -> str:
        """How a diverged episode is counted, for the tables' notes."""
        return "a diverged episode counts as its scenario's divergence bound ω_max (100 rad/s)"

    def scoring_bytes_per_entry(self, robots: int) -> int:
        """Bytes of scoring's scratch per logged entry beyond the wheel metrics' ([`evaluation.memory`][])."""
        return 0
