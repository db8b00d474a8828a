"""The formation task's scoring: slot errors, collisions, the slot-error score and its success rule.

The rollout logs, per robot and step, the true separation error l − l_d [m], bearing error ψ − ψ_d
wrapped [rad] and slot error q_i − s_i (x, y) [m] (zeros for the leader); scoring adds the formation
metrics of [`evaluation.formation_metrics`][] and scores an episode by its followers' mean
``formation_rmse`` [m]; it succeeds with no collision and a score within [`FORMATION_TOLERANCE`][]
of the robot's width ℓ = 2L; a diverged one counts as [`FORMATION_CAP`][].
"""

from __future__ import annotations

from typing import Any

import numpy as np

from envs.fields import FORMATION_TRUTH
from envs.formation import wrap
from envs.scenarios import Scenario
from evaluation import formation_metrics as fm
from evaluation import metrics as m
from evaluation.tasks.base import TaskScoring
from evaluation.tasks.registry import register_scoring

#: The primary score of a formation-task episode (``task: formation``).
FORMATION_SCORE_TEXT = ("mean slot position error [m] over the followers (RMS of ‖q_i − s_i‖ after the first 5 s, "
                        "less the 5 s after each formation change); lower is better")

#: Default success tolerance of the formation task: the fraction of the robot's width ℓ = 2L.
FORMATION_TOLERANCE = 0.25

#: The score a diverged formation episode counts as [m] (far beyond any formation's size).
FORMATION_CAP = 10.0

#: float32 values logged per robot and step (separation, bearing and the slot error's x, y).
FORMATION_FLOATS_PER_ROBOT = 4

#: The units note under the formation task's full leaderboard.
FORMATION_UNITS = ("Scores, l RMSE (separation error) and min distance (closest two robots' axle centres) in m, "
                   "ψ RMSE (bearing error) in rad, over the followers and the scored samples of formation_rmse; "
                   "collisions: entries into contact (centres closer than ℓ = 2L) summed over the pairs of robots "
                   "and the episodes (per training seed for a learned policy); peak |e|: the followers' peak slot "
                   "error [m] over the scored samples; leader RMSE in rad/s; the other columns as in the wheel-speed "
                   "tables.  * the oracle reads ground truth.  A learned policy trained with several seeds is scored "
                   "by each episode's mean over its seeds.")

#: Bytes of the formation metrics' scratch per pair of robots and logged entry (the float64 pair
#: differences, their squares and the distances; measured about 54).
SCORING_BYTES_PER_PAIR = 56


def _pair(x: np.ndarray) -> list[float]:
    return [float(v) for v in np.asarray(x).ravel()]


def _nanmean(values: list[float]) -> float:
    arr = np.asarray(values, dtype=float)
    arr = arr[np.isfinite(arr)]
    return float(arr.mean()) if arr.size else float("nan")


class FormationScoring(TaskScoring):
    """The formation task's scoring (module docstring)."""

    name = "formation"
    unit = "m"
    score_text = FORMATION_SCORE_TEXT
    default_tolerance = FORMATION_TOLERANCE
    log_fields = FORMATION_FLOATS_PER_ROBOT
    units_text = FORMATION_UNITS

    def log(self, log: np.ndarray, k: int, live: np.ndarray, task_truth: np.ndarray | None) -> None:
        """Separation error, wrapped bearing error and slot error of entry k (module docstring)."""
        assert task_truth is not None
        f, F = task_truth[live], FORMATION_TRUTH
        log[k, live, ..., 0] = f[..., F.separation] - f[..., F.separation_ref]
        log[k, live, ..., 1] = wrap(f[..., F.bearing] - f[..., F.bearing_ref])
        log[k, live, ..., 2:4] = f[..., F.slot_error]

    def episode_score(self, scenario: Scenario, time: np.ndarray, log: np.ndarray | None, pose: np.ndarray,
                      agents: list[str], records: dict[str, Any],
                      events: list[dict[str, Any]]) -> tuple[float, list[float], int]:
        """Add the formation metrics to ``records`` and ``events``; the mean ``formation_rmse`` [m] of the followers.

        Also the string-stability ratios of the followers' slot-error norms along the chain, and the
        chain's entries into contact (each pair's counted once).
        """
        assert log is not None
        end = scenario.duration + 0.5 * scenario.control_dt
        err = log.astype(float)
        changes = [t for e in scenario.events if e.formation is not None for t in (e.start, e.end)]
        scored = fm.scored_mask(time, end, changes)
        slot = fm.slot_distance(err)
        pairs = fm.pair_distances(pose)
        n = len(agents)
        first, second = np.triu_indices(n, k=1)
        radius = float(scenario.params.L)
        for i, name in enumerate(agents):
            mine = (first == i) | (second == i)
            rec = records[name]
            rec["min_distance"] = (float(np.nanmin(pairs[:, mine])) if np.isfinite(pairs[:, mine]).any()
                                   else float("nan"))
            rec["collisions"] = fm.collisions(pairs[:, mine], radius)
            if i == 0:
                continue
            rec["formation_rmse"] = float(m.rmse(slot[:, i], scored))
            rec["separation_rmse"] = float(m.rmse(err[:, i, 0], scored))
            rec["bearing_rmse"] = float(m.rmse(err[:, i, 1], scored))
            rec["peak_slot_error"] = float(m.peak_error(slot[:, i], scored))
            rec["peak_separation_error"] = float(m.peak_error(err[:, i, 0], scored))
            rec["peak_bearing_error"] = float(m.peak_error(err[:, i, 1], scored))
        for ev, event in zip(events, scenario.events, strict=True):
            nxt = min([e.start for e in scenario.events if e.start >= event.end] + [event.end + m.RELEASE_WINDOW, end])
            start = fm.settling_time(err, time, event.start, min(event.end, end))
            release = fm.settling_time(err, time, event.end, nxt) if event.end < end else np.full(n, np.nan)
            for i, name in enumerate(agents[1:], start=1):
                ev["agents"][name]["formation_settling_time"] = float(start[i])
                ev["agents"][name]["formation_release_settling_time"] = float(release[i])
        per_follower = np.array([records[a]["formation_rmse"] for a in agents[1:]])
        norms = np.sqrt(np.nansum(slot[scored, 1:] ** 2, axis=0))
        collisions = sum(a["collisions"] for a in records.values()) // 2  # each pair's entries, counted once
        return float(np.mean(per_follower)), _pair(m.string_stability(norms)), int(collisions)

    def scale(self, record: dict[str, Any]) -> float:
        """The robot's width ℓ = 2L [m]."""
        return 2.0 * float(record["scenario_spec"]["params"]["L"])

    def violates(self, record: dict[str, Any]) -> bool:
        """A collision anywhere in the chain (``record["episode_collisions"]``)."""
        return bool(record.get("episode_collisions", 0) > 0)

    def rule_text(self, tolerance: float) -> str:
        """No collision, and the slot error within a fraction of the robot's width."""
        return f"no collision and a score of at most {100 * tolerance:g} % of the robot's width ℓ = 2L"

    def peak_error(self, metrics: dict[str, Any]) -> float | None:
        """A follower's peak slot error [m] (None for the leader, which has no slot)."""
        return metrics["peak_slot_error"] if "peak_slot_error" in metrics else None

    def table_columns(self, acc: dict[str, list[float]], members: int) -> dict[str, Any]:
        """Separation and bearing RMSE, the least distance, collisions per model; the follower wheel RMSE blanked."""
        distances = [d for d in acc["min_distance"] if np.isfinite(d)]
        return {"follower_rmse": "", "separation_rmse": _nanmean(acc["separation_rmse"]),
                "bearing_rmse": _nanmean(acc["bearing_rmse"]), "min_distance": min(distances, default=float("nan")),
                "collisions": sum(acc["collisions"]) / 2 / max(1, members)}

    def cap(self, record: dict[str, Any]) -> float:
        """[`FORMATION_CAP`][]."""
        return FORMATION_CAP

    def cap_text(self) -> str:
        """How a diverged formation episode is counted."""
        return f"a diverged episode counts as {FORMATION_CAP:g} m"

    def scoring_bytes_per_entry(self, robots: int) -> int:
        """The distance of every pair of robots (the one term quadratic in the chain)."""
        return SCORING_BYTES_PER_PAIR * (robots * (robots - 1) // 2)


FORMATION_SCORING = register_scoring(FormationScoring())
