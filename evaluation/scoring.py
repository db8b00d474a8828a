"""Per-episode metric records from a [`Trajectory`][evaluation.rollout.Trajectory].

The primary score of the benchmark (stated once here, in the README and in every table):
**mean tracking RMSE [rad/s] over every robot of the chain and both wheels, over the whole
episode, each robot against its own target** (the reference curve for the leader, the true
speeds of the robot ahead for a follower).  Lower is better.  A failed (diverged) episode
has no score (NaN); tables count it in the failure rate and rank by failure rate first.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from envs.scenarios import Scenario
from evaluation import metrics as m
from evaluation.metrics import RELEASE_WINDOW
from evaluation.rollout import Trajectory
from evaluation.tasks import PRIMARY_SCORE_TEXT, get_scoring
from evaluation.tasks.formation import FORMATION_SCORE_TEXT

__all__ = ["FORMATION_SCORE_TEXT", "PRIMARY_SCORE", "PRIMARY_SCORE_TEXT", "RELEASE_WINDOW", "episode_metrics"]

PRIMARY_SCORE = "score"


def _pair(x: np.ndarray) -> list[float]:
    return [float(v) for v in np.asarray(x).ravel()]


def _window_error(e: np.ndarray, time: np.ndarray, end: float, scenario: Scenario, rmse_all: np.ndarray) -> float:
    """The worst windowed RMS tracking error after settling [rad/s] ([`episode_metrics`][])."""
    changes = [t for ev in scenario.events for t in (ev.start, ev.end)]
    settled = m.settled_mask(time, end, changes)
    worst = m.worst_window_rms(e, settled, int(round(m.SUCCESS_WINDOW / scenario.control_dt)))
    # No settled window (an episode shorter than allowance + window, or changes closer than that): the
    # settling convention has nothing to judge, so the worst output's whole-episode RMSE stands in.
    return worst if np.isfinite(worst) else float(np.max(rmse_all))


def episode_metrics(traj: Trajectory, b: int) -> dict[str, Any]:
    """Every metric of episode b: ``failed``, ``reason``, ``score``, ``window_error``, ``reference_rms``, ``agents``...

    The keys: ``{"failed", "reason", "score", "window_error", "reference_rms", "collisions", "agents", "events"}``.
    ``window_error`` is the success rule's quantity ([`evaluation.success`][]) [rad/s]: the largest RMS
    tracking error over any [`SUCCESS_WINDOW`][evaluation.metrics.SUCCESS_WINDOW] (1 s) window of every robot and
    wheel, leaving out [`SETTLING_ALLOWANCE`][evaluation.metrics.SETTLING_ALLOWANCE] (1 s) after the start and after
    each
    event's onset and end ([`evaluation.metrics.worst_window_rms`][]); the worst robot and wheel's
    whole-episode RMSE when no such window exists; NaN for a failed episode.
    ``reference_rms`` is the RMS of the leader's reference wheel speeds over the episode [rad/s] (the
    scale of the success rule, [`evaluation.success`][]); ``collisions`` the entries into contact of
    the whole chain (formation task; 0 otherwise); ``agents`` maps each robot to its metrics and
    ``events`` lists each event's windowed metrics.  The scenario's task may replace the score and the
    string stability and add its metrics
    ([`evaluation.tasks.TaskScoring.episode_score`][evaluation.tasks.base.TaskScoring.episode_score]: the formation
    task's slot errors, [`evaluation.tasks.formation`][]).
    """
    scenario = traj.scenarios[b]
    dt = scenario.control_dt
    time = traj.time
    end = scenario.duration + 0.5 * dt  # entries 0 … num_steps
    whole = m.window_mask(time, 0.0, end)
    after_start = m.window_mask(time, m.PEAK_SKIP, end)
    e_all = (traj.omega[:, b] - traj.target[:, b]).astype(float)  # (T+1, N, 2)
    e_curve = (traj.omega[:, b] - traj.curve[:, b]).astype(float)
    tau = traj.tau[:, b].astype(float)
    est_err = (traj.estimate[:, b] - traj.lumped[:, b]).astype(float)
    failed = bool(traj.failed[b])
    agents: dict[str, Any] = {}
    rmse_all = m.rmse(e_all, whole)  # (N, 2)
    for i, name in enumerate(traj.agents):
        e = e_all[:, i]
        rec: dict[str, Any] = {
            "rmse": _pair(rmse_all[i]),
            "rmse_mean": float(np.mean(rmse_all[i])),
            "iae": _pair(m.iae(e, whole, dt)),
            "ise": _pair(m.ise(e, whole, dt)),
            "itae": _pair(m.itae(e, time, whole, dt)),
            "peak_error": _pair(m.peak_error(e, after_start)),
            "control_energy": float(m.control_energy(tau[:, i], whole, dt)),
            "torque_variation": _pair(m.torque_variation(tau[:, i], whole)),
            "peak_torque": float(np.nanmax(np.abs(tau[:, i]))) if np.isfinite(tau[:, i]).any() else float("nan"),
            "rmse_vs_reference": _pair(m.rmse(e_curve[:, i], whole)),
        }
        if np.isfinite(est_err[1:, i]).any():
            rec["estimate_rmse"] = _pair(m.rmse(est_err[:, i], whole & (time > 0)))
        agents[name] = rec
    norms = np.sqrt(np.nansum(e_all[whole] ** 2, axis=(0, 2)))
    events = []
    for j, ev in enumerate(scenario.events):
        onset = m.window_mask(time, ev.start, min(ev.end, end))
        nxt = min([e.start for e in scenario.events if e.start >= ev.end] + [ev.end + RELEASE_WINDOW, end])
        release = m.window_mask(time, ev.end, nxt)
        per_agent = {}
        for i, name in enumerate(traj.agents):
            e = e_all[:, i]
            per_agent[name] = {
                "rmse": _pair(m.rmse(e, onset)), "iae": _pair(m.iae(e, onset, dt)),
                "itae": _pair(m.itae(e, time, onset, dt)) if onset.any() else [float("nan")] * 2,
                "peak_error": _pair(m.peak_error(e, onset)),
                "recovery_time": _pair(m.recovery_time(e, time, ev.start, min(ev.end, end))),
                "release_recovery_time": _pair(m.recovery_time(e, time, ev.end, nxt)) if release.any()
                else [float("nan")] * 2,
            }
        events.append({"index": j, "start": ev.start, "end": ev.end, "agents": per_agent})
    score = float("nan") if failed else float(np.mean(rmse_all))
    window_error = float("nan") if failed else _window_error(e_all, time, end, scenario, rmse_all)
    stability = _pair(m.string_stability(norms))
    collisions = 0
    task_log = None if traj.task_log is None else traj.task_log[:, b]
    own = get_scoring(scenario.task).episode_score(scenario, time, task_log, traj.pose[:, b], traj.agents, agents,
                                                   events)
    if own is not None:
        score, stability, collisions = own
        score = float("nan") if failed else score
    return {
        "failed": failed,
        "reason": traj.reason[b],
        PRIMARY_SCORE: score,
        "string_stability": stability,
        "window_error": window_error,
        "reference_rms": float(np.sqrt(np.nanmean(traj.curve[:, b, 0][whole].astype(float) ** 2))),
        "collisions": int(collisions),
        "agents": agents,
        "events": events,
    }

